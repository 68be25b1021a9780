"""A command's Functions compiled in the background, once, where the compiled cache lacks them
(docs/how-to/compiled-cache.md): a detached, niced process after the command's output, its marker
file in the cache folder keeping other commands from starting it again.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import sys
from pathlib import Path

from casadi_shock.numerics import cache_contents, compiled
from casadi_shock.numerics.cache_contents import DONE, MARKER, RUNNING, STARTING, VARIABLE  # noqa: F401
from casadi_shock.numerics.mesh import Collocation

#: A mesh of more collocation points than this many times the default's is not compiled in
#: the background: so long a compile is left to ``casadi-shock compile``.
LARGEST = 2
#: How much the background process lowers its priority (os.nice's increment).
NICENESS = 10
#: Compilers at once in the background, where CASADI_SHOCK_COMPILE_JOBS does not say.
JOBS = 1
#: What a command says, in one line on stderr, where it has started a background compile.
STARTED = (
    "compiling this problem's Functions in the background, once, niced (a few minutes); later runs"
    f" load them; `casadi-shock cache` shows how far it is ({VARIABLE}=off: never)"
)


def compile_later(
    problem_path: str | os.PathLike,
    combination: int | None,
    collocation: Collocation,
    until: float | None = None,
) -> bool:
    """Start compiling, detached, what this process built for the problem file (with
    ``combination`` and ``until``, where given) on ``collocation`` and the cache lacks; True
    where it started."""
    if not _worth_compiling(collocation):
        return False
    folder, missing = compiled.cache_folder(), sorted(compiled.wanted())
    wanted = hashlib.sha256("\n".join(missing).encode()).hexdigest()[:16]
    marker = folder / f"{MARKER}{compiled.source_digest()}-{wanted}"
    try:
        if not cache_contents.claim(marker):
            return False
    except OSError:  # the folder cannot be written
        return False
    mesh = {"inflation_intervals": collocation.inflation_intervals, "degree": collocation.degree}
    arguments = [str(Path(problem_path).resolve()), json.dumps(combination), json.dumps(mesh)]
    cache_contents.spawn(marker, [*arguments, collocation.scheme, json.dumps(until)])
    return True


def compile_problems_later(problems: list, collocation: Collocation) -> bool:
    """:func:`compile_later` for problems in hand (a command of several files, or run on past
    full inflation), given to the detached process in a job file; True where it started."""
    if not _worth_compiling(collocation):
        return False
    from casadi_shock.analysis.compiling import compile_detached

    try:
        return compile_detached(problems, collocation, None)
    except RuntimeError:  # the folder cannot be written: the command runs as it is
        return False


def _worth_compiling(collocation: Collocation) -> bool:
    """Whether a background compile may start: compiles on, a mesh not too large for one, a cache
    folder and a C compiler, and Functions this process built that the cache lacks."""
    if cache_contents.turned_off() or _points(collocation) > LARGEST * _points(Collocation()):
        return False
    return compiled.cache_folder() is not None and compiled.compiler() is not None and bool(compiled.wanted())


def _points(collocation: Collocation) -> int:
    return sum(collocation.intervals) * (collocation.degree + 1)


def background_jobs() -> int:
    """Compilers at once in the background: CASADI_SHOCK_COMPILE_JOBS's number, else :data:`JOBS`
    (also for a bad value: nobody watches this process)."""
    from casadi_shock.numerics import libraries  # here: a command that starts no compile has no use for it

    try:
        return libraries.compile_jobs(None, default=JOBS)
    except RuntimeError:
        return JOBS


def lower_priority() -> None:
    """Lower this process's priority by :data:`NICENESS`, where the platform can (the compilers
    it starts inherit it)."""
    if hasattr(os, "nice"):
        try:
            os.nice(NICENESS)
        except OSError:  # not allowed here: the compile runs as it is
            pass


def _request(arguments: list[str]) -> tuple[list, Collocation | None, int | None]:
    """The problems, discretisation and compilers at once a detached process is given: a
    command's problem file, combination, mesh, scheme and until, or the file of a Python request
    (:func:`casadi_shock.numerics.cache_contents.job_file`)."""
    if len(arguments) == 1:
        job = Path(arguments[0])
        try:
            problems, collocation, jobs = pickle.loads(job.read_bytes())
        finally:
            job.unlink(missing_ok=True)
        return problems, collocation, jobs
    from casadi_shock.problem.files import load_problem

    problem_path, combination, mesh, scheme, until = arguments
    problem = load_problem(problem_path)
    if json.loads(combination) is not None:
        problem = problem.with_combination(json.loads(combination))
    if json.loads(until) is not None:
        problem = problem.with_until(json.loads(until))
    return [problem], Collocation(**json.loads(mesh), scheme=scheme), None


def main(argv: list[str]) -> int:
    """The detached process: compile as ``casadi-shock compile`` does, the marker saying RUNNING
    and the process's id (then how far it is), and at the end DONE or the error in one line."""
    marker = Path(argv[0])
    running = f"{RUNNING}{os.getpid()}\n"
    cache_contents.write(marker, running)
    from casadi_shock.analysis.compiling import compile_solvers

    def progress(done: int, total: int) -> None:
        cache_contents.write(marker, running + cache_contents.PROGRESS.format(done=done, total=total) + "\n")

    try:
        problems, collocation, jobs = _request(argv[1:])
        compile_solvers(problems, collocation, jobs=jobs or background_jobs(), progress=progress)
    except Exception as error:  # kept for whoever looks; nothing waits on this process
        cache_contents.write(marker, f"{type(error).__name__}: {error}\n")
        return 1
    cache_contents.write(marker, DONE)
    return 0


if __name__ == "__main__":
    lower_priority()
    sys.exit(main(sys.argv[1:]))
