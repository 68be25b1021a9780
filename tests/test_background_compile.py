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
    ],
    ids=["sensitivity", "sweep", "monte-carlo"],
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
