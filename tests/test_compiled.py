"""The compiled cache: a library is loaded only when whole and in agreement with the Function
built here; corrupt, stale and other versions' libraries are refused; processes that compile at
once leave one good library; and a problem's solves with its compiled Functions give the plain
solves' numbers, from several threads too."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from casadi_shock.numerics import compiled as cache

ROOT = Path(__file__).resolve().parent.parent
G12D = ROOT / "problems" / "g12d-64ft-205fps.toml"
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


def libraries(folder: Path) -> list[Path]:
    return sorted(folder.glob("*.so"))


def forget(monkeypatch) -> None:
    """As a new process would find the cache: nothing loaded yet."""
    monkeypatch.setattr(cache, "_loaded", {})


def test_nothing_is_compiled_until_asked_and_then_gives_the_same_numbers(folder, monkeypatch):
    plain = tiny()
    assert cache.compiled(plain, "test") is plain  # an empty cache: the Function itself
    if cache.compiler() is None:
        with pytest.raises(RuntimeError, match="no C compiler"):
            cache.compile_wanted()
        return
    done = cache.compile_wanted()
    assert [key.split("-")[1] for key, _ in done] == ["tiny"] and len(libraries(folder)) == 1
    assert cache.compile_wanted() == []  # nothing left to compile
    loaded = cache.compiled(plain, "test")
    assert loaded.class_name() == "External"
    for ours, theirs in zip(probe(plain), probe(loaded)):
        np.testing.assert_array_equal(ours, theirs)  # NaN where NaN, the rest bit for bit
    # another builder argument is another Function: not the library of the first
    assert cache.compiled(tiny(), "other") is not loaded


@needs_compiler
@pytest.mark.parametrize("damage", ["garbage", "cut short"])
def test_a_corrupt_library_is_deleted_never_loaded_and_built_again(folder, monkeypatch, damage):
    plain = tiny()
    cache.compiled(plain, "test")
    cache.compile_wanted()
    (library,) = libraries(folder)
    data = library.read_bytes()
    library.write_bytes(b"not a library" if damage == "garbage" else data[: len(data) // 2])
    forget(monkeypatch)
    assert cache.compiled(plain, "test") is plain
    assert libraries(folder) == []
    assert len(cache.compile_wanted()) == 1
    forget(monkeypatch)
    assert cache.compiled(plain, "test").class_name() == "External"


@needs_compiler
def test_a_stale_library_that_disagrees_with_the_function_built_here_is_refused(folder, monkeypatch):
    # a library built from another graph under the same name and builder arguments (as a change
    # the source digest did not see would leave): the probe finds them different
    cache.compiled(tiny(scale=3.0), "test")
    cache.compile_wanted()
    assert len(libraries(folder)) == 1
    forget(monkeypatch)
    plain = tiny()
    assert cache.compiled(plain, "test") is plain
    assert libraries(folder) == []


@needs_compiler
def test_libraries_of_another_package_version_are_not_loaded_and_are_pruned(folder, monkeypatch):
    plain = tiny()
    cache.compiled(plain, "test")
    cache.compile_wanted()
    monkeypatch.setattr(cache, "source_digest", lambda: "0" * 16)  # the package changed
    forget(monkeypatch)
    assert cache.compiled(plain, "test") is plain
    cache.compile_wanted()
    (library,) = libraries(folder)
    assert library.name.startswith("0" * 16 + "-")


@needs_compiler
def test_a_graph_of_another_size_is_another_function(folder):
    cache.compiled(tiny(), "test")
    cache.compile_wanted()
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y")
    longer = ca.Function("tiny", [x, y], [ca.sin(x) * y + 2.0, ca.sqrt(x) - y * y], ["x", "y"], ["a", "b"])
    assert cache.compiled(longer, "test") is longer  # not tiny's library
    assert len(libraries(folder)) == 1  # which stays


@needs_compiler
def test_bad_entries_in_a_cache_that_cannot_be_changed_fall_back_without_an_error(folder, monkeypatch):
    plain = tiny()
    cache.compiled(plain, "test")
    cache.compile_wanted()
    (library,) = libraries(folder)
    library.write_bytes(b"corrupt")
    forget(monkeypatch)

    def refused(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    with monkeypatch.context() as read_only:
        read_only.setattr(Path, "unlink", refused)
        assert cache.compiled(plain, "test") is plain  # a read-only cache: kept, not loaded
    assert libraries(folder) == [library]
    library.unlink()
    library.mkdir()  # a folder with a library's name
    forget(monkeypatch)
    assert cache.compiled(plain, "test") is plain


@needs_compiler
def test_compiling_leaves_other_files_of_the_folder_and_removes_old_scratch(folder):
    (folder / "libmine.so").write_bytes(b"the user's own")
    (folder / "notes.txt").write_text("kept")
    old = folder / (cache.SCRATCH + "killed")
    old.mkdir()
    os.utime(old, (0, 0))
    cache.compiled(tiny(), "test")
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
    cache.compiled(tiny(), "test")
    with pytest.raises(RuntimeError, match=message) as raised:
        cache.compile_wanted()
    assert "\n" not in str(raised.value)
    assert libraries(folder) == [] and not list(folder.glob(cache.SCRATCH + "*"))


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
    assert cache.compiled(plain, "test") is plain
    with pytest.raises(RuntimeError, match="off"):
        cache.compile_wanted()


def test_the_command_says_in_one_line_that_there_is_no_compiler(folder, monkeypatch, capsys):
    from casadi_shock.cli import main

    monkeypatch.setenv("CC", str(folder / "no-such-compiler"))
    assert main(["compile", str(G12D)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no C compiler" in err


RACE = """
import casadi as ca
from casadi_shock.numerics import compiled as cache
x = ca.SX.sym("x", 3)
f = ca.Function("race", [x], [ca.cumsum(ca.exp(x) * ({terms}))])
cache.compiled(f, "race")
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
    loaded = cache.compiled(plain, "race")
    assert loaded.class_name() == "External"
    x0 = [0.1, 0.2, 0.3]
    np.testing.assert_allclose(np.asarray(loaded(x0)), np.asarray(plain(x0)), rtol=1e-14)


SOLVES = """
import json, sys
from concurrent.futures import ThreadPoolExecutor
import numpy as np
import casadi_shock as cs
from casadi_shock.numerics import compiled as cache
from casadi_shock.solver import batch
problem = cs.load_problem(sys.argv[1])
cases = [problem.with_value("deployment.velocity", v) for v in (150.0, 190.0, 220.0, 250.0)]
with ThreadPoolExecutor(4) as pool:
    singles = list(pool.map(cs.solve, cases * 3))
batch.SINGLE_SOLVES_BELOW = 0
many = batch.solve_many(cases)
sens = cs.sensitivities(problem)
chosen = (sens.derivatives["filling_time"], sens.derivatives["max_force"])
print(json.dumps({
    "derivatives": [of[key] for of in chosen for key in sorted(of)],
    "loaded": sorted(key.split("-")[1] for (_, key), found in cache._loaded.items() if found is not None),
    "single": [[s.filling_time, s.max_force, s.time_of_max_force, s.solver.iterations] for s in singles],
    "batch": [[r.filling_time, r.max_force, r.time_of_max_force, r.solved_by] for r in many],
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
    expected = {"filling_time", "guess", "explicit_check", "peak_march", "node_forces", "case", "jacobians"}
    assert expected <= loaded  # IPOPT's library is named by its solver
    assert found["plain"]["loaded"] == []
    for key in ("single", "batch"):
        for ours, theirs in zip(found["compiled"][key], found["plain"][key]):
            np.testing.assert_allclose(ours[:3], theirs[:3], rtol=1e-12)
            assert ours[3] == theirs[3]  # the same iterations; solved by Newton in both
    assert {row[3] for row in found["compiled"]["batch"]} == {"Newton"}
    np.testing.assert_allclose(found["compiled"]["derivatives"], found["plain"]["derivatives"], rtol=1e-10)
