"""A command-line solve compiles what the cache lacks in the background, once: it starts one
detached process and says so in one line; it starts none where it has started one before, where
the cache holds everything, where it is turned off, or where there is no compiler; and what that
process compiles is everything a later solve of the same problem and mesh wants. The process is
niced (its compilers too), runs one compiler at a time unless CASADI_SHOCK_COMPILE_JOBS asks for
more, and its marker says how far it is; Python starts the same process with
compile_solvers(..., background=True)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from casadi_shock import FitOptions, load_problem, read_trace
from casadi_shock.cli import background, main
from casadi_shock.errors import ProblemError
from casadi_shock.numerics import cache_contents as contents
from casadi_shock.numerics import compiled as cache
from casadi_shock.numerics import libraries
from casadi_shock.numerics.mesh import Collocation
from tests.conftest import G12D_205 as G12D
from tests.conftest import ROOT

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
        contents.subprocess, "Popen", lambda command, **options: commands.append((command, options))
    )
    return commands


def test_a_solve_starts_one_detached_compile_and_says_so_in_one_line(started, tmp_path, capsys):
    assert main(["solve", str(G12D), *MESH]) == 0
    err = capsys.readouterr().err.strip()
    assert NOTICE in err and err.count("\n") == 0
    ((command, options),) = started
    assert command[:3] == [sys.executable, "-m", "casadi_shock.cli.background"]
    marker, problem, combination, mesh, scheme, until = command[3:]
    assert Path(marker).parent == tmp_path and Path(marker).is_file()
    assert (problem, json.loads(combination)) == (str(G12D), None)
    assert json.loads(mesh) == {"inflation_intervals": 6, "degree": 7} and scheme == "legendre"
    assert json.loads(until) is None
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


def test_a_fit_starts_one_for_its_solves_run_on_to_the_traces_end(started, capsys):
    """fit-area's starts and checks are solves of the file's opening on the fit's mesh, run on to
    the trace's last sample: the compile started is of those."""
    files = ROOT / "docs" / "how-to" / "files"
    command = [
        "fit-area",
        str(files / "accelerometer-start.toml"),
        "--trace",
        str(files / "accelerometer-200hz.csv"),
    ]
    options = ["--time-column", "clock_s", "--acceleration-column", "accel_g", "--origin", "snatch"]
    assert main([*command, *options, "--degree", "7", "--json"]) == 0
    ((started_command, _),) = started
    _, problem, combination, mesh, _, until = started_command[3:]
    assert problem == command[1] and json.loads(combination) is None
    assert json.loads(mesh)["inflation_intervals"] == FitOptions().collocation.inflation_intervals
    assert json.loads(until) == pytest.approx(until_of(files)) and NOTICE in capsys.readouterr().err


def until_of(files: Path) -> float:
    """The worked example's last sample, s after the snatch its reader finds."""
    problem = load_problem(files / "accelerometer-start.toml")
    trace = read_trace(
        files / "accelerometer-200hz.csv",
        time="clock_s",
        acceleration="accel_g",
        weight=problem.load.weight,
        origin="snatch",
    )
    return float(trace.time[-1])


def rule_out(why: str, monkeypatch) -> None:
    """Turn background compiles off, the cache off, or take the compiler away, as ``why`` says."""
    if why == "turned off":
        monkeypatch.setenv(background.VARIABLE, "off")
    elif why == "cache off":
        monkeypatch.setenv(cache.FOLDER_VARIABLE, "off")
    elif why == "no compiler":
        monkeypatch.setattr(cache, "compiler", lambda: None)


@pytest.mark.parametrize("why", ["turned off", "cache off", "no compiler", "nothing wanted", "a fine mesh"])
def test_no_compile_is_started_where_there_is_nothing_to_do_or_no_way_to_do_it(
    started, monkeypatch, why, capsys
):
    rule_out(why, monkeypatch)
    if why == "nothing wanted":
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
    monkeypatch.setattr(
        compiling, "compile_solvers", lambda *arguments, **options: seen.append(marker.read_text())
    )
    mesh = json.dumps({"inflation_intervals": 3, "degree": 3})
    assert background.main([str(marker), str(G12D), "null", mesh, "legendre", "null"]) == 0
    assert seen == [f"{background.RUNNING}{os.getpid()}\n"] and marker.read_text() == background.DONE


def test_a_failed_background_compile_leaves_its_reason_in_the_marker(tmp_path):
    marker = tmp_path / "marker"
    marker.touch()
    mesh = json.dumps({"inflation_intervals": 3, "degree": 3})
    assert (
        background.main([str(marker), str(tmp_path / "missing.toml"), "null", mesh, "legendre", "null"]) == 1
    )
    assert "ProblemError" in marker.read_text()


RECORD = """
import json, sys
from casadi_shock.cli import main
from casadi_shock.numerics import cache_contents
cache_contents.subprocess.Popen = lambda command, **options: print(json.dumps(command))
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


@pytest.fixture
def recorded(tmp_path, monkeypatch):
    """What background.main passes compile_solvers (its arguments, and the marker as each call
    of its progress callback leaves it), none of it compiled; the marker made, as
    compile_later makes it."""
    from casadi_shock.analysis import compiling

    calls = []

    def record(problems, collocation=None, jobs=None, *, progress=None, background=False):
        seen = []
        for done in range(3):
            progress(done, 2)
            seen.append(marker.read_text())
        calls.append({"problems": problems, "collocation": collocation, "jobs": jobs, "seen": seen})
        return []

    monkeypatch.setattr(compiling, "compile_solvers", record)
    monkeypatch.delenv(libraries.JOBS_VARIABLE, raising=False)
    marker = tmp_path / f"{contents.MARKER}{cache.source_digest()}-{'0' * 16}"
    marker.touch()
    return marker, calls


MESH_ARGUMENTS = [str(G12D), "null", json.dumps({"inflation_intervals": 3, "degree": 3}), "legendre", "null"]


def test_the_marker_says_how_far_the_background_process_is(recorded):
    marker, calls = recorded
    assert background.main([str(marker), *MESH_ARGUMENTS]) == 0
    running = f"{background.RUNNING}{os.getpid()}\n"
    assert calls[0]["seen"] == [f"{running}{done} of 2 Functions compiled\n" for done in range(3)]
    assert marker.read_text() == background.DONE
    assert [path.name for path in marker.parent.iterdir()] == [marker.name]  # replaced in one step


@pytest.mark.parametrize("given, jobs", [(None, 1), ("3", 3), ("lots", 1), ("0", 1), ("-2", 1), ("", 1)])
def test_the_background_process_runs_one_compiler_unless_the_variable_asks_for_more(
    recorded, monkeypatch, given, jobs
):
    """A bad value is ignored: nobody watches this process, and it must not fail on it."""
    marker, calls = recorded
    if given is not None:
        monkeypatch.setenv(libraries.JOBS_VARIABLE, given)
    assert background.main([str(marker), *MESH_ARGUMENTS]) == 0
    assert calls[0]["jobs"] == jobs and marker.read_text() == background.DONE


def test_a_running_marker_with_its_progress_is_not_taken_for_abandoned(tmp_path, ended):
    marker = tmp_path / "marker"
    marker.write_text(f"{background.RUNNING}{os.getpid()}\n3 of 18 Functions compiled\n")
    assert not contents.abandoned(marker)
    marker.write_text(f"{background.RUNNING}{ended}\n3 of 18 Functions compiled\n")
    assert contents.abandoned(marker)


def run_detached(script: str, marker: Path, **env: str) -> subprocess.CompletedProcess:
    """``script``, then the detached process as it is run (the module as __main__), on the
    marker and a problem; CASADI_SHOCK_COMPILE_JOBS unset, ``env`` set."""
    environment = {key: value for key, value in os.environ.items() if key != libraries.JOBS_VARIABLE}
    run_as_main = 'sys.argv = ["background", *sys.argv[1:]]\n'
    run_as_main += 'runpy.run_module("casadi_shock.cli.background", run_name="__main__")\n'
    return subprocess.run(
        [sys.executable, "-c", script + run_as_main, str(marker), *MESH_ARGUMENTS],
        cwd=ROOT,
        env={**environment, **env},
        capture_output=True,
        text=True,
        timeout=300,
    )


NICED = """
import json, os, runpy, sys
from casadi_shock.analysis import compiling

def record(problems, collocation=None, jobs=None, *, progress=None, background=False):
    print(json.dumps({"niceness": os.nice(0), "jobs": jobs}))
    return []

compiling.compile_solvers = record
"""


@pytest.mark.skipif(not hasattr(os, "nice"), reason="no os.nice here")
def test_the_detached_process_is_niced(tmp_path):
    """Run as the detached process is (as the module's __main__), it lowers its priority first;
    the in-process calls above do not (they would lower pytest's)."""
    marker = tmp_path / "marker"
    marker.touch()
    run = run_detached(NICED, marker)
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout) == {"niceness": min(19, os.nice(0) + background.NICENESS), "jobs": 1}
    assert marker.read_text() == background.DONE


def test_the_foreground_compile_is_not_niced(monkeypatch, capsys):
    from casadi_shock.analysis import compiling

    seen = []
    monkeypatch.setattr(compiling, "compile_solvers", lambda *a, **k: seen.append(os.nice(0)) or [])
    before = os.nice(0)
    assert main(["compile", str(G12D)]) == 0
    assert seen == [before] and os.nice(0) == before


SOLVES_TINY = """
import json, os, runpy, sys
import casadi as ca
from casadi_shock.analysis import compiling
from casadi_shock.numerics import compiled

def solve(problem, collocation=None):  # three small Functions in place of a problem's
    for scale in (1.0, 2.0, 3.0):
        x = ca.SX.sym("x", 3)
        compiled.compiled("tiny", lambda: ca.Function("tiny", [x], [ca.sin(x) * scale]), "test", scale)

class Batch:
    solve_many = staticmethod(lambda *arguments, **options: None)

class Sensitivities:
    force_history = None

compiling.solve, compiling.batch = solve, Batch
compiling.sensitivities = lambda *arguments, **options: Sensitivities()
"""

#: A compiler that records its niceness and when it ran, then runs the real one.
LOGGING_CC = """#!{python}
import os, subprocess, sys, time
began = time.time()
ran = subprocess.run([{real!r}, *sys.argv[1:]]).returncode
with open({log!r}, "a") as log:
    log.write(f"{{os.nice(0)}} {{began}} {{time.time()}}\\n")
sys.exit(ran)
"""


@pytest.mark.skipif(
    cache.compiler() is None or not hasattr(os, "nice"), reason="no C compiler, or no os.nice"
)
def test_the_background_compilers_are_niced_and_run_one_at_a_time(tmp_path):
    folder, log, fake = tmp_path / "cache", tmp_path / "compilers.log", tmp_path / "logging-cc"
    fake.write_text(LOGGING_CC.format(python=sys.executable, real=cache.compiler()[0], log=str(log)))
    fake.chmod(0o755)
    folder.mkdir()
    marker = folder / f"{contents.MARKER}{cache.source_digest()}-{'0' * 16}"
    marker.touch()
    run = run_detached(SOLVES_TINY, marker, **{cache.FOLDER_VARIABLE: str(folder), "CC": str(fake)})
    assert run.returncode == 0 and marker.read_text() == background.DONE, (run.stderr, marker.read_text())
    assert len(list(folder.glob("*.so"))) == 3
    compilers = sorted(tuple(float(word) for word in line.split()) for line in log.read_text().splitlines())
    assert len(compilers) == 3
    assert {int(niceness) for niceness, _, _ in compilers} == {min(19, os.nice(0) + background.NICENESS)}
    for (_, _, ended), (_, began, _) in zip(compilers, compilers[1:]):
        assert ended <= began  # one compiler at a time


def test_the_line_a_command_prints_says_how_to_follow_the_compile():
    assert NOTICE in background.STARTED and "`casadi-shock cache`" in background.STARTED
    assert "\n" not in background.STARTED


def test_python_starts_the_same_detached_compile_once_and_returns_at_once(started, tmp_path, monkeypatch):
    """compile_solvers(..., background=True) solves nothing here: it starts the detached process
    on the problems and mesh given (which that process reads from a file beside its marker), and
    not again while it runs or after it has compiled."""
    from casadi_shock import compile_solvers
    from casadi_shock.analysis import compiling

    def unsolved(*arguments, **options):
        raise AssertionError("a background compile solved in the calling process")

    monkeypatch.setattr(compiling, "solve", unsolved)
    mesh = Collocation(inflation_intervals=5, degree=4, drag_only_grading=2.0)
    assert compile_solvers([G12D, str(G12D)], mesh, background=True) == []
    ((command, options),) = started
    assert command[:3] == [sys.executable, "-m", "casadi_shock.cli.background"]
    marker, job = (Path(word) for word in command[3:])
    assert marker.parent == tmp_path and marker.read_text() == "" and job.is_file()
    assert options["start_new_session"] and options["stdout"] == subprocess.DEVNULL
    assert compile_solvers([G12D, str(G12D)], mesh, background=True) == [] and len(started) == 1

    calls = []
    monkeypatch.setattr(compiling, "compile_solvers", lambda *arguments, **options: calls.append(arguments))
    assert background.main(command[3:]) == 0
    ((problems, collocation),) = [call[:2] for call in calls]
    assert problems == [load_problem(G12D)] * 2 and collocation == mesh
    assert marker.read_text() == background.DONE and not job.exists()
    assert compile_solvers([G12D, str(G12D)], mesh, background=True) == [] and len(started) == 1
    assert compile_solvers(G12D, background=True) == [] and len(started) == 2  # another mesh


def test_python_asks_the_background_compile_for_more_compilers(started, monkeypatch):
    from casadi_shock import compile_solvers
    from casadi_shock.analysis import compiling

    compile_solvers(G12D, background=True, jobs=3)
    ((command, _),) = started
    calls = []
    monkeypatch.setattr(compiling, "compile_solvers", lambda *arguments, **options: calls.append(options))
    assert background.main(command[3:]) == 0 and calls[0]["jobs"] == 3


@pytest.mark.parametrize("why", ["turned off", "cache off", "no compiler", "bad jobs", "bad problem"])
def test_python_is_told_why_no_background_compile_starts(started, monkeypatch, tmp_path, why):
    from casadi_shock import compile_solvers

    problem, jobs, error, message = G12D, None, RuntimeError, why.split()[-1]
    rule_out(why, monkeypatch)
    if why == "bad jobs":
        jobs, error, message = 0, ProblemError, "jobs must be a positive whole number"
    elif why == "bad problem":
        problem, error, message = tmp_path / "missing.toml", ProblemError, "missing.toml"
    with pytest.raises(error, match=message):
        compile_solvers(problem, jobs=jobs, background=True)
    assert started == [] and not list(tmp_path.glob(contents.MARKER + "*"))


def test_a_marker_cleared_while_its_process_runs_is_not_made_again(tmp_path, monkeypatch):
    """`casadi-shock cache --clear --force` removed it: a later command may start afresh."""
    from casadi_shock.analysis import compiling

    marker = tmp_path / "marker"
    monkeypatch.setattr(compiling, "compile_solvers", lambda *arguments, progress, **options: progress(1, 2))
    assert background.main([str(marker), *MESH_ARGUMENTS]) == 0
    assert list(tmp_path.iterdir()) == []
