"""A command-line solve compiles what the cache lacks in the background, once: it starts one
detached process and says so in one line; it starts none where it has started one before, where
the cache holds everything, where it is turned off, or where there is no compiler; and what that
process compiles is everything a later solve of the same problem and mesh wants."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from casadi_shock.cli import background, main
from casadi_shock.numerics import compiled as cache

ROOT = Path(__file__).resolve().parent.parent
G12D = ROOT / "problems" / "g12d-64ft-205fps.toml"
MESH = ["--intervals", "6", "--degree", "7"]  # small (about 50 s to compile), and verified unrefined
NOTICE = "compiling this problem's Functions in the background"


@pytest.fixture
def started(tmp_path, monkeypatch):
    """The processes a solve would start (their command lines), none of them run; the cache an
    empty folder of this test's, lacking two Functions, and a compiler found."""
    monkeypatch.setenv(cache.FOLDER_VARIABLE, str(tmp_path))
    monkeypatch.delenv(background.VARIABLE, raising=False)
    monkeypatch.setattr(cache, "compiler", lambda: ["cc"])
    monkeypatch.setattr(cache, "wanted", lambda: ["b-key", "a-key"])
    commands = []
    monkeypatch.setattr(
        background.subprocess, "Popen", lambda command, **options: commands.append((command, options))
    )
    return commands


def test_a_solve_starts_one_detached_compile_and_says_so_in_one_line(started, tmp_path, capsys):
    assert main(["solve", str(G12D), *MESH]) == 0
    err = capsys.readouterr().err.strip()
    assert NOTICE in err and err.count("\n") == 0
    ((command, options),) = started
    assert command[:3] == [sys.executable, "-m", "casadi_shock.cli.background"]
    marker, problem, combination, mesh, scheme = command[3:]
    assert Path(marker).parent == tmp_path and Path(marker).is_file()
    assert (problem, json.loads(combination)) == (str(G12D), None)
    assert json.loads(mesh) == {"inflation_intervals": 6, "degree": 7} and scheme == "legendre"
    assert options["start_new_session"] and options["stdout"] == subprocess.DEVNULL

    assert main(["solve", str(G12D), *MESH]) == 0  # started once: not again
    assert len(started) == 1 and NOTICE not in capsys.readouterr().err


@pytest.mark.parametrize(
    "command",
    [
        ["sensitivity", str(G12D), "--wrt", "load.weight"],
        ["sweep", str(G12D), "--vary", "deployment.velocity=150:200:3", "--quiet"],
        [
            "monte-carlo",
            str(G12D),
            "--samples",
            "3",
            "--seed",
            "1",
            "--vary",
            "load.weight=uniform(1800,2600)",
        ],
        ["compare", str(G12D)],
    ],
    ids=["sensitivity", "sweep", "monte-carlo", "compare"],
)
def test_the_other_commands_of_a_problem_start_one_too(started, command, capsys):
    assert main([*command, "--json"]) == 0
    ((started_command, _),) = started
    assert started_command[4] == str(G12D) and NOTICE in capsys.readouterr().err


@pytest.mark.parametrize("why", ["turned off", "cache off", "no compiler", "nothing wanted", "a fine mesh"])
def test_no_compile_is_started_where_there_is_nothing_to_do_or_no_way_to_do_it(
    started, monkeypatch, why, capsys
):
    if why == "turned off":
        monkeypatch.setenv(background.VARIABLE, "off")
    elif why == "cache off":
        monkeypatch.setenv(cache.FOLDER_VARIABLE, "off")
    elif why == "no compiler":
        monkeypatch.setattr(cache, "compiler", lambda: None)
    elif why == "nothing wanted":
        monkeypatch.setattr(cache, "wanted", lambda: [])
    mesh = ["--intervals", "40"] if why == "a fine mesh" else MESH
    assert main(["solve", str(G12D), *mesh]) == 0
    assert started == [] and NOTICE not in capsys.readouterr().err


@pytest.fixture
def ended() -> int:
    """The id of a process that has ended (and been waited for)."""
    process = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True)
    return int(process.stdout)


@pytest.mark.parametrize(
    "left, again",
    [
        ("a process that ended", True),
        ("a process that runs", False),
        ("empty, made long ago", True),
        ("empty, just made", False),
        ("compiled", False),
        ("failed", False),
    ],
)
def test_a_compile_that_died_unfinished_is_started_again_once(ended, started, left, again, capsys):
    """A marker naming a process that no longer runs (killed, its machine shut down), or one
    left empty, is taken by the next command, which starts the compile again; a running, done
    or failed one is not."""
    assert main(["solve", str(G12D), *MESH]) == 0
    marker = Path(started[0][0][3])
    text = {
        "a process that ended": f"{background.RUNNING}{ended}\n",
        "a process that runs": f"{background.RUNNING}{os.getpid()}\n",
        "compiled": background.DONE,
        "failed": "ProblemError: no such file\n",
    }.get(left, "")
    marker.write_text(text)
    if left == "empty, made long ago":
        past = marker.stat().st_mtime - 2 * background.STARTING
        os.utime(marker, (past, past))
    capsys.readouterr()
    assert main(["solve", str(G12D), *MESH]) == 0
    assert len(started) == 1 + again and (NOTICE in capsys.readouterr().err) == again
    if again:  # the new marker is the new process's, and no other command takes it
        assert marker.read_text() == "" and [path.name for path in marker.parent.iterdir()] == [marker.name]
        assert main(["solve", str(G12D), *MESH]) == 0 and len(started) == 2


def test_the_background_process_names_itself_in_the_marker_while_it_compiles(tmp_path, monkeypatch):
    from casadi_shock.analysis import compiling

    marker, seen = tmp_path / "marker", []
    marker.touch()
    monkeypatch.setattr(compiling, "compile_solvers", lambda *arguments: seen.append(marker.read_text()))
    mesh = json.dumps({"inflation_intervals": 3, "degree": 3})
    assert background.main([str(marker), str(G12D), "null", mesh, "legendre"]) == 0
    assert seen == [f"{background.RUNNING}{os.getpid()}\n"] and marker.read_text() == background.DONE


def test_a_failed_background_compile_leaves_its_reason_in_the_marker(tmp_path):
    marker = tmp_path / "marker"
    marker.touch()
    mesh = json.dumps({"inflation_intervals": 3, "degree": 3})
    assert background.main([str(marker), str(tmp_path / "missing.toml"), "null", mesh, "legendre"]) == 1
    assert "ProblemError" in marker.read_text()


RECORD = """
import json, sys
from casadi_shock.cli import background, main
background.subprocess.Popen = lambda command, **options: print(json.dumps(command))
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.slow
@pytest.mark.skipif(cache.compiler() is None, reason="no C compiler")
def test_what_the_background_process_compiles_is_all_a_later_solve_wants(tmp_path):
    """A new process's solve starts a compile; that command line, run, compiles everything the
    same solve asks for: a later process loads it all (and so starts no compile) and prints the
    same results."""
    env = {key: value for key, value in os.environ.items() if key != background.VARIABLE}
    env[cache.FOLDER_VARIABLE] = str(tmp_path)
    run = {"cwd": ROOT, "capture_output": True, "text": True, "timeout": 600, "env": env}
    first = subprocess.run([sys.executable, "-c", RECORD, "solve", str(G12D), *MESH], **run)
    assert first.returncode == 0 and NOTICE in first.stderr, first.stderr
    *printed, command = first.stdout.strip().splitlines()
    compiling = subprocess.run(json.loads(command), **run)
    assert compiling.returncode == 0 and Path(json.loads(command)[3]).read_text() == background.DONE
    assert list(tmp_path.glob("*.so"))
    later = subprocess.run([sys.executable, "-m", "casadi_shock.cli", "solve", str(G12D), *MESH], **run)
    assert later.returncode == 0 and later.stderr == ""
    assert later.stdout.strip().splitlines() == printed
