"""The compiled cache: a library is found by its name (the package's digest, the Function's name
and identity) without building the Function, and loaded only when whole; corrupt and other
versions' libraries are refused; a compile that gives a library that does not agree with the
Function is refused; processes that compile at once leave one good library; and a problem's
solves with its compiled Functions give the plain solves' numbers, from several threads too,
with no symbolic work and no scipy.optimize in the process. A compile runs as many compilers as
it is asked for (CASADI_SHOCK_COMPILE_JOBS, where not told), says how far it is, and stops at
its first failure."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from casadi_shock.errors import ProblemError
from casadi_shock.numerics import compiled as cache
from casadi_shock.numerics import libraries as building
from tests.conftest import G12D_205 as G12D
from tests.conftest import ROOT

needs_compiler = pytest.mark.skipif(cache.compiler() is None, reason="no C compiler")


@pytest.fixture
def folder(tmp_path, monkeypatch):
    """An empty cache folder of this test's own, with nothing loaded or wanted yet."""
    monkeypatch.setenv(cache.FOLDER_VARIABLE, str(tmp_path))
    monkeypatch.setattr(cache, "_loaded", {})
    monkeypatch.setattr(cache, "_wanted", type(cache._wanted)())
    return tmp_path


def tiny(scale: float = 2.0) -> ca.Function:
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y")
    return ca.Function("tiny", [x, y], [ca.sin(x) * y + scale, ca.sqrt(x) - y], ["x", "y"], ["a", "b"])


def probe(function: ca.Function) -> list[np.ndarray]:
    return [np.asarray(out) for out in function(np.array([0.3, -1.0, 2.0]), 0.7)]  # sqrt(-1): a NaN


def unbuilt() -> ca.Function:
    raise AssertionError("the builder of a Function the cache holds was called")


def libraries(folder: Path) -> list[Path]:
    return sorted(folder.glob("*.so"))


def forget(monkeypatch) -> None:
    """As a new process would find the cache: nothing loaded yet."""
    monkeypatch.setattr(cache, "_loaded", {})


def test_nothing_is_compiled_until_asked_and_then_gives_the_same_numbers_unbuilt(folder, monkeypatch):
    plain = tiny()
    assert cache.compiled("tiny", lambda: plain, "test") is plain  # an empty cache: the Function built
    if cache.compiler() is None:
        with pytest.raises(RuntimeError, match="no C compiler"):
            cache.compile_wanted()
        return
    done = cache.compile_wanted()
    assert [key.split("-")[1] for key, _ in done] == ["tiny"] and len(libraries(folder)) == 1
    assert cache.compile_wanted() == []  # nothing left to compile
    forget(monkeypatch)
    loaded = cache.compiled("tiny", unbuilt, "test")  # found by its name: nothing is built
    assert loaded.class_name() == "External"
    for ours, theirs in zip(probe(plain), probe(loaded)):
        np.testing.assert_array_equal(ours, theirs)  # NaN where NaN, the rest bit for bit


@needs_compiler
def test_functions_built_together_are_built_once_and_not_at_all_once_compiled(folder, monkeypatch):
    calls = []

    def both():
        calls.append(1)
        return tiny(2.0), tiny(3.0)

    first = cache.compiled_together(("tiny", "other"), both, "test")
    assert len(calls) == 1 and [f.class_name() for f in first] == ["SXFunction"] * 2
    cache.compile_wanted()
    forget(monkeypatch)
    loaded = cache.compiled_together(("tiny", "other"), unbuilt, "test")
    assert [f.class_name() for f in loaded] == ["External"] * 2
    for plain, external in zip(first, loaded):
        for ours, theirs in zip(probe(plain), probe(external)):
            np.testing.assert_array_equal(ours, theirs)


@needs_compiler
def test_another_identity_is_another_function(folder, monkeypatch):
    # a module constant the builder reads, changed at run time, is part of the identity
    cache.compiled("tiny", lambda: tiny(2.0), "test", 2.0)
    cache.compile_wanted()
    forget(monkeypatch)
    other = tiny(3.0)
    assert cache.compiled("tiny", lambda: other, "test", 3.0) is other  # not the first one's library
    assert cache.compiled("tiny", unbuilt, "test", 2.0).class_name() == "External"
    assert len(libraries(folder)) == 1  # which stays


@needs_compiler
@pytest.mark.parametrize("damage", ["garbage", "cut short"])
def test_a_corrupt_library_is_deleted_never_loaded_and_built_again(folder, monkeypatch, damage):
    plain = tiny()
    cache.compiled("tiny", lambda: plain, "test")
    cache.compile_wanted()
    (library,) = libraries(folder)
    data = library.read_bytes()
    library.write_bytes(b"not a library" if damage == "garbage" else data[: len(data) // 2])
    forget(monkeypatch)
    assert cache.compiled("tiny", lambda: plain, "test") is plain
    assert libraries(folder) == []
    assert len(cache.compile_wanted()) == 1
    forget(monkeypatch)
    assert cache.compiled("tiny", unbuilt, "test").class_name() == "External"


@needs_compiler
def test_a_library_that_does_not_load_is_deleted(folder, monkeypatch):
    # whole (its SHA-256 is its name's) but not a library CasADi can load
    cache.compiled("tiny", tiny, "test")
    cache.compile_wanted()
    (library,) = libraries(folder)
    data = b"not a library"
    key = library.name.rsplit("-", 1)[0]
    library.unlink()
    forged = folder / f"{key}-{__import__('hashlib').sha256(data).hexdigest()[:16]}.so"
    forged.write_bytes(data)
    forget(monkeypatch)
    plain = tiny()
    assert cache.compiled("tiny", lambda: plain, "test") is plain
    assert libraries(folder) == []


@pytest.mark.parametrize("library", [ca, np, pytest.importorskip("scipy")], ids=lambda m: m.__name__)
def test_another_version_of_casadi_numpy_or_scipy_is_another_digest(monkeypatch, library):
    before = cache.source_digest()
    monkeypatch.setattr(library, "__version__", "0.0.0")
    cache.source_digest.cache_clear()
    try:
        assert cache.source_digest() != before
    finally:
        monkeypatch.undo()
        cache.source_digest.cache_clear()
    assert cache.source_digest() == before


@needs_compiler
def test_libraries_of_another_package_version_are_not_loaded_and_are_pruned(folder, monkeypatch):
    plain = tiny()
    cache.compiled("tiny", lambda: plain, "test")
    cache.compile_wanted()
    monkeypatch.setattr(cache, "source_digest", lambda: "0" * 16)  # the package changed
    forget(monkeypatch)
    assert cache.compiled("tiny", lambda: plain, "test") is plain
    cache.compile_wanted()
    (library,) = libraries(folder)
    assert library.name.startswith("0" * 16 + "-")


@needs_compiler
def test_bad_entries_in_a_cache_that_cannot_be_changed_fall_back_without_an_error(folder, monkeypatch):
    plain = tiny()
    cache.compiled("tiny", lambda: plain, "test")
    cache.compile_wanted()
    (library,) = libraries(folder)
    library.write_bytes(b"corrupt")
    forget(monkeypatch)

    def refused(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    with monkeypatch.context() as read_only:
        read_only.setattr(Path, "unlink", refused)
        assert cache.compiled("tiny", lambda: plain, "test") is plain  # a read-only cache: kept, not loaded
    assert libraries(folder) == [library]
    library.unlink()
    library.mkdir()  # a folder with a library's name
    forget(monkeypatch)
    assert cache.compiled("tiny", lambda: plain, "test") is plain


@needs_compiler
def test_compiling_leaves_other_files_of_the_folder_and_removes_old_scratch(folder):
    (folder / "libmine.so").write_bytes(b"the user's own")
    (folder / "notes.txt").write_text("kept")
    old = folder / (cache.SCRATCH + "killed")
    old.mkdir()
    os.utime(old, (0, 0))
    cache.compiled("tiny", tiny, "test")
    cache.compile_wanted()
    names = sorted(path.name for path in folder.iterdir())
    assert "libmine.so" in names and "notes.txt" in names and old.name not in names
    assert not any(name.startswith(cache.SCRATCH) for name in names)


COMPILERS = {
    "writes nothing": ("#!/bin/sh\nexit 0\n", "wrote no library"),
    "fails quietly": ("#!/bin/sh\nexit 7\n", "exit status 7"),
    "fails": ("#!/bin/sh\necho 'fatal: out of memory' >&2\nexit 1\n", "fatal: out of memory"),
    "writes garbage": (
        '#!/bin/sh\nwhile [ "$1" != "-o" ]; do shift; done\necho junk > "$2"\n',
        "does not load or agree",
    ),
}


@pytest.mark.parametrize("kind", sorted(COMPILERS))
def test_a_compiler_that_fails_is_said_in_one_line_and_leaves_no_library(folder, monkeypatch, kind):
    script, message = COMPILERS[kind]
    fake = folder.parent / f"fake-cc-{kind.replace(' ', '-')}"
    fake.write_text(script)
    fake.chmod(0o755)
    monkeypatch.setenv("CC", f"{fake} --some-option")  # a command with options, as a shell splits it
    cache.compiled("tiny", tiny, "test")
    with pytest.raises(RuntimeError, match=message) as raised:
        cache.compile_wanted()
    assert "\n" not in str(raised.value)
    assert libraries(folder) == [] and not list(folder.glob(cache.SCRATCH + "*"))


@needs_compiler
def test_a_library_that_does_not_agree_with_its_function_is_refused_at_the_compile(folder, monkeypatch):
    # a compiler that miscompiles: the generated C's sines made cosines
    fake = folder.parent / "miscompiling-cc"
    fake.write_text(f"#!/bin/sh\nsed -i 's/sin(/cos(/g' function.c\nexec {cache.compiler()[0]} \"$@\"\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    cache.compiled("tiny", tiny, "test")
    with pytest.raises(RuntimeError, match="does not load or agree"):
        cache.compile_wanted()
    assert libraries(folder) == []


def test_a_cache_folder_that_cannot_be_written_is_one_line_at_the_command(tmp_path, monkeypatch, capsys):
    from casadi_shock.cli import main

    taken = tmp_path / "a file"
    taken.write_text("not a folder")
    monkeypatch.setenv(cache.FOLDER_VARIABLE, str(taken))
    monkeypatch.setattr(cache, "compiler", lambda: ["cc"])
    monkeypatch.setattr(cache, "_wanted", type(cache._wanted)())
    assert main(["compile", str(G12D)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "cannot write to" in err


def test_a_solve_that_fails_while_compiling_is_a_failed_solve(folder, monkeypatch, capsys):
    from casadi_shock.analysis import compiling
    from casadi_shock.cli import main
    from casadi_shock.errors import SolverError

    monkeypatch.setattr(cache, "compiler", lambda: ["cc"])

    def failing(*args, **kwargs):
        raise SolverError("IPOPT did not find a verified filling time")

    monkeypatch.setattr(compiling, "solve", failing)
    assert main(["compile", str(G12D)]) == 3
    assert "solver failed" in capsys.readouterr().err


def test_the_cache_can_be_turned_off(monkeypatch):
    monkeypatch.setenv(cache.FOLDER_VARIABLE, "off")
    plain = tiny()
    assert cache.compiled("tiny", lambda: plain, "test") is plain
    with pytest.raises(RuntimeError, match="off"):
        cache.compile_wanted()


def test_the_command_says_in_one_line_that_there_is_no_compiler(folder, monkeypatch, capsys):
    from casadi_shock.cli import main

    monkeypatch.setenv("CC", str(folder / "no-such-compiler"))
    assert main(["compile", str(G12D)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no C compiler" in err


@needs_compiler
def test_a_compile_says_how_far_it_is_in_the_calling_thread(folder):
    for scale in (1.0, 2.0, 3.0):
        cache.compiled("tiny", lambda: tiny(scale), "test", scale)
    calls = []
    done = cache.compile_wanted(1, lambda *counts: calls.append((counts, threading.get_ident())))
    assert [counts for counts, _ in calls] == [(0, 3), (1, 3), (2, 3), (3, 3)] and len(done) == 3
    assert {thread for _, thread in calls} == {threading.get_ident()}
    calls.clear()
    assert cache.compile_wanted(1, lambda *counts: calls.append(counts)) == [] and calls == []


def test_a_failed_compile_stops_the_compiles_not_begun(folder, monkeypatch):
    """One compiler at a time: the failure is said at once, not after every other compile."""
    log = folder.parent / "compilers.log"
    fake = folder.parent / "failing-cc"
    fake.write_text(f"#!/bin/sh\necho ran >> {log}\necho 'fatal: no' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    for scale in range(6):
        cache.compiled("tiny", lambda: tiny(scale), "test", scale)
    calls = []
    with pytest.raises(RuntimeError, match="fatal: no"):
        cache.compile_wanted(1, lambda *counts: calls.append(counts))
    # the failed one, and at most the one its compiler's thread took up as it ended
    assert log.read_text().splitlines() in (["ran"], ["ran", "ran"]) and calls == [(0, 6)]
    assert libraries(folder) == [] and not list(folder.glob(cache.SCRATCH + "*"))


@pytest.mark.parametrize(
    "given, jobs, variable, expected",
    [
        (None, None, None, "cpus"),
        (None, None, "3", 3),
        (None, None, " 2 ", 2),
        (None, 4, None, 4),
        (5, None, "3", 5),  # asked for: the variable does not override it
        (5, 1, "lots", 5),
    ],
)
def test_a_compile_runs_the_compilers_asked_for(monkeypatch, given, jobs, variable, expected):
    monkeypatch.delenv(building.JOBS_VARIABLE, raising=False)
    if variable is not None:
        monkeypatch.setenv(building.JOBS_VARIABLE, variable)
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert building.compile_jobs(given, default=jobs) == (cpus if expected == "cpus" else expected)


@pytest.mark.parametrize("variable", ["0", "-1", "two", "1.5", "\u00b2", "3 4"])
def test_a_bad_number_of_compilers_in_the_variable_is_refused(monkeypatch, variable):
    monkeypatch.setenv(building.JOBS_VARIABLE, variable)
    with pytest.raises(RuntimeError, match=building.JOBS_VARIABLE):
        building.compile_jobs()


@pytest.mark.parametrize("jobs", [0, -2, 1.5, True, "2"])
def test_a_bad_number_of_compilers_asked_for_is_refused(jobs):
    with pytest.raises(ProblemError, match="jobs must be a positive whole number"):
        building.compile_jobs(jobs)


def test_the_compile_command_refuses_a_bad_variable_in_one_line_before_any_solve(folder, monkeypatch, capsys):
    from casadi_shock.analysis import compiling
    from casadi_shock.cli import main

    def unsolved(*arguments, **options):
        raise AssertionError("solved before the variable was checked")

    monkeypatch.setattr(cache, "compiler", lambda: ["cc"])
    monkeypatch.setattr(compiling, "solve", unsolved)
    monkeypatch.setenv(building.JOBS_VARIABLE, "lots")
    assert main(["compile", str(G12D)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"{building.JOBS_VARIABLE} must be a positive whole number" in err


RACE = """
import casadi as ca
from casadi_shock.errors import ProblemError
from casadi_shock.numerics import compiled as cache
x = ca.SX.sym("x", 3)
f = ca.Function("race", [x], [ca.cumsum(ca.exp(x) * ({terms}))])
cache.compiled("race", lambda: f, "race")
cache.compile_wanted()
"""


@needs_compiler
def test_processes_that_compile_at_once_leave_one_whole_library(folder):
    terms = " + ".join(f"x * {k}" for k in range(400))  # long enough to compile side by side
    script = RACE.format(terms=terms)
    env = {**os.environ, cache.FOLDER_VARIABLE: str(folder)}
    racers = [subprocess.Popen([sys.executable, "-c", script], env=env, cwd=ROOT) for _ in range(3)]
    assert [racer.wait(timeout=120) for racer in racers] == [0, 0, 0]
    (library,) = libraries(folder)  # the compiler's output does not vary: one name, one library
    x = ca.SX.sym("x", 3)
    plain = ca.Function("race", [x], [ca.cumsum(ca.exp(x) * eval(terms))])
    loaded = cache.compiled("race", unbuilt, "race")
    assert loaded.class_name() == "External"
    x0 = [0.1, 0.2, 0.3]
    np.testing.assert_allclose(np.asarray(loaded(x0)), np.asarray(plain(x0)), rtol=1e-14)


SOLVES = """
import json, sys
from concurrent.futures import ThreadPoolExecutor
import numpy as np
import casadi_shock as cs
from casadi_shock.errors import ProblemError
from casadi_shock.numerics import compiled as cache
from casadi_shock.solver import batch
problem = cs.load_problem(sys.argv[1])
cases = [problem.with_value("deployment.velocity", v) for v in (150.0, 190.0, 220.0, 250.0)]
with ThreadPoolExecutor(4) as pool:
    singles = list(pool.map(cs.solve, cases * 3))
many = batch.solve_many(cases, options=cs.SolveOptions(batch=cs.BatchOptions(single_solves_below=0)))
sens = cs.sensitivities(problem)
chosen = (sens.derivatives["filling_time"], sens.derivatives["max_force"])
print(json.dumps({
    "derivatives": [of[key] for of in chosen for key in sorted(of)],
    "loaded": sorted(key.split("-")[1] for (_, key), found in cache._loaded.items() if found is not None),
    "single": [[s.filling_time, s.max_force, s.time_of_max_force, s.solver.iterations] for s in singles],
    "batch": [[r.filling_time, r.max_force, r.time_of_max_force, r.solved_by] for r in many],
}))
"""


COLD = """
import json, sys
import casadi_shock as cs
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.numerics.transcription import transcription
problem = cs.load_problem(sys.argv[1])
solution = cs.solve(problem)
tr = transcription(Collocation(), problem.parameters().n_coefficients(), False)
print(json.dumps({
    "built": tr.equations_built,
    "scipy": sorted(name for name in ("scipy.optimize", "scipy.integrate") if name in sys.modules),
    "solution": [solution.filling_time, solution.max_force, solution.time_of_max_force],
}))
"""


@needs_compiler
@pytest.mark.slow
def test_a_problems_compiled_solves_give_the_plain_solves_numbers_from_several_threads(tmp_path):
    """`casadi-shock compile`, then single solves in four threads, a batch and the sensitivities
    in new processes: the same t_f, F_max, its time and derivatives as with the cache off, each
    library of the solve loaded."""
    run = {"cwd": ROOT, "capture_output": True, "text": True, "timeout": 600}
    compiled_env = {**os.environ, cache.FOLDER_VARIABLE: str(tmp_path)}
    command = [sys.executable, "-m", "casadi_shock.cli", "compile", str(G12D)]
    made = subprocess.run(command, env=compiled_env, **run)
    assert made.returncode == 0, made.stderr
    assert "Functions compiled into" in made.stdout
    found = {}
    for label, env in (("compiled", compiled_env), ("plain", {**os.environ, cache.FOLDER_VARIABLE: "off"})):
        solved = subprocess.run([sys.executable, "-c", SOLVES, str(G12D)], env=env, **run)
        assert solved.returncode == 0, solved.stderr
        found[label] = json.loads(solved.stdout)
    loaded = set(found["compiled"]["loaded"])
    expected = {"filling_time", "guess", "explicit_check", "peak_step", "node_forces", "jacobians"}
    expected |= {"per_case", "residual", "forces"}  # the batch's chord steps
    assert expected <= loaded  # IPOPT's library is named by its solver
    assert found["plain"]["loaded"] == []
    for key in ("single", "batch"):
        for ours, theirs in zip(found["compiled"][key], found["plain"][key]):
            np.testing.assert_allclose(ours[:3], theirs[:3], rtol=1e-12)
            assert ours[3] == theirs[3]  # the same iterations; solved by Newton in both
    assert {row[3] for row in found["compiled"]["batch"]} == {"Newton"}
    np.testing.assert_allclose(found["compiled"]["derivatives"], found["plain"]["derivatives"], rtol=1e-10)
    # a new process's solve: every Function from the cache, no symbolic work, no scipy.optimize
    cold = {}
    for label, env in (("compiled", compiled_env), ("plain", {**os.environ, cache.FOLDER_VARIABLE: "off"})):
        solved = subprocess.run([sys.executable, "-c", COLD, str(G12D)], env=env, **run)
        assert solved.returncode == 0, solved.stderr
        cold[label] = json.loads(solved.stdout)
    assert cold["compiled"]["built"] is False and cold["compiled"]["scipy"] == []
    assert cold["plain"]["built"] is True
    np.testing.assert_allclose(cold["compiled"]["solution"], cold["plain"]["solution"], rtol=1e-12)


STAGED = """
import json, sys
import numpy as np
import casadi_shock as cs
from casadi_shock.numerics import compiled
from casadi_shock.numerics.transcription import chain_transcription
from casadi_shock.solver.options import IpoptOptions
from casadi_shock.solver.ipopt import ipopt_solver
from casadi_shock.numerics.guess import marched_guess
problem = cs.load_problem(sys.argv[1])
p = problem.staged_vector()
mesh = cs.Collocation(  # compiled in seconds
    drag_only_intervals=1, free_intervals=1, taut_intervals=2, hold_intervals=1,
    inflation_intervals=2, degree=3,
)
tr = chain_transcription(problem.structure(), mesh)
start, _ = marched_guess(tr, p)
w = np.asarray(ipopt_solver(tr, IpoptOptions())(x0=start, p=p, lbg=0, ubg=0)["x"]).ravel()
forces = np.asarray(tr.node_forces(w, p)).ravel()
if sys.argv[2:] == ["compile"]:
    compiled.compile_wanted()
print(json.dumps({
    "built": tr.equations_built,
    "loaded": sorted(key.split("-")[1] for (_, key), found in compiled._loaded.items() if found is not None),
    "w": w.tolist(),
    "forces": forces.tolist(),
}))
"""


@needs_compiler
@pytest.mark.slow
def test_a_reefed_solves_compiled_nlp_and_node_forces_load_without_its_equations_being_built(
    tmp_path, reefed_path
):
    """A staged transcription builds its equations only where the cache lacks its NLP: a new
    process with the cache loads IPOPT's Functions and the node forces, builds no equations, and
    gets the plain process's numbers."""
    run = {"cwd": ROOT, "capture_output": True, "text": True, "timeout": 600}
    reefed = str(reefed_path)
    compiled_env = {**os.environ, cache.FOLDER_VARIABLE: str(tmp_path)}
    made = subprocess.run([sys.executable, "-c", STAGED, reefed, "compile"], env=compiled_env, **run)
    assert made.returncode == 0, made.stderr
    found = {}
    for label, env in (("compiled", compiled_env), ("plain", {**os.environ, cache.FOLDER_VARIABLE: "off"})):
        solved = subprocess.run([sys.executable, "-c", STAGED, reefed], env=env, **run)
        assert solved.returncode == 0, solved.stderr
        found[label] = json.loads(solved.stdout)
    assert found["compiled"]["loaded"] == ["filling_time", "node_forces"]
    assert found["compiled"]["built"] is False
    assert found["plain"]["loaded"] == [] and found["plain"]["built"] is True
    for key in ("w", "forces"):
        np.testing.assert_allclose(found["compiled"][key], found["plain"][key], rtol=1e-12, atol=1e-12)
