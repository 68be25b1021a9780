"""A command's Functions compiled in the background, once, where the compiled cache lacks them.

A ``casadi-shock solve`` (or ``sensitivity``, ``sweep``, ``monte-carlo``, ``compare`` of a
problem) whose process built Functions that the cache does not hold
(:func:`casadi_shock.numerics.compiled.wanted`) starts
``casadi-shock compile``'s work for the same problem and discretisation in a detached process,
after its output, and says so in one line on stderr: the command itself is not slowed, and
every later one loads what that process compiled (a cold command then takes about a third of
the time). Each set of wanted Functions is tried once per package version: a marker file in the
cache folder, made before the process starts, keeps a later command from starting another
while it runs, or after it has failed (``casadi-shock compile`` then says why). A process that
died before it finished (killed, or its machine shut down) leaves its marker naming a process
that no longer runs: the next command starts the compile again.
``CASADI_SHOCK_AUTOCOMPILE=off`` turns it off; so do ``CASADI_SHOCK_CACHE=off`` and the lack of
a C compiler.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from casadi_shock.numerics import compiled
from casadi_shock.numerics.mesh import Collocation

#: Set to "off" (or 0, no, false) to never compile in the background.
VARIABLE = "CASADI_SHOCK_AUTOCOMPILE"
#: The marker files' names begin so; the rest is the source digest and the wanted set's hash.
MARKER = "autocompile-"
#: A mesh of more collocation points than this many times the default's is not compiled in
#: the background (the default's Functions take about a minute here, a reefed problem's five).
LARGEST = 2
#: What a marker holds once its process has compiled everything.
DONE = "compiled\n"
#: What a marker holds while its process compiles: this, then the process's id.
RUNNING = "running "
#: A marker still empty this many seconds after it was made names no process (the process it
#: was made for never began): a later command starts the compile again.
STARTING = 120.0


def compile_later(problem_path: str | os.PathLike, combination: int | None, collocation: Collocation) -> bool:
    """Start compiling, in a detached process, what this process built and the cache lacks, for
    the problem file at ``problem_path`` (with the report's ``combination`` in place of its own
    functions, where given) on ``collocation``; True where it started one."""
    if os.environ.get(VARIABLE, "").strip().lower() in ("off", "0", "no", "false"):
        return False
    if _points(collocation) > LARGEST * _points(Collocation()):
        return False  # a mesh this fine would keep a compiler busy for long: `compile` is there
    folder = compiled.cache_folder()
    if folder is None or compiled.compiler() is None:
        return False
    missing = sorted(compiled.wanted())
    if not missing:
        return False
    digest = compiled.source_digest()
    wanted = hashlib.sha256("\n".join(missing).encode()).hexdigest()[:16]
    marker = folder / f"{MARKER}{digest}-{wanted}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        for old in folder.glob(MARKER + "*"):  # an older package's: its libraries are gone too
            if not old.name.startswith(MARKER + digest):
                old.unlink(missing_ok=True)
        if not _claimed(marker):  # started before, and not abandoned: not again
            return False
    except OSError:  # the folder cannot be written
        return False
    mesh = {"inflation_intervals": collocation.inflation_intervals, "degree": collocation.degree}
    arguments = [str(Path(problem_path).resolve()), json.dumps(combination), json.dumps(mesh)]
    subprocess.Popen(
        [sys.executable, "-m", __name__, str(marker), *arguments, collocation.scheme],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    return True


def _claimed(marker: Path) -> bool:
    """Whether this process made ``marker``, where none was, or in place of an abandoned one
    (:func:`_abandoned`). Of several processes that find the same abandoned marker, the one
    whose rename takes it makes the new one (O_EXCL: any other then finds it made)."""
    try:
        os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        return True
    except FileExistsError:
        if not _abandoned(marker):
            return False
    taken = marker.with_name(f"{marker.name}.{os.getpid()}")
    try:
        os.rename(marker, taken)
    except OSError:  # another process took it first
        return False
    taken.unlink(missing_ok=True)
    try:
        os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return False
    return True


def _abandoned(marker: Path) -> bool:
    """Whether ``marker``'s compile died unfinished: it names a process that no longer runs, or
    it is still empty STARTING seconds after it was made. A marker that says the compile is done
    or failed is not abandoned (a failure would fail again)."""
    try:
        text = marker.read_text()
        age = time.time() - marker.stat().st_mtime
    except OSError:
        return False
    if not text:
        return age > STARTING
    if not text.startswith(RUNNING) or os.name == "nt":  # Windows' os.kill would end the process
        return False
    try:
        os.kill(int(text[len(RUNNING) :]), 0)  # signal 0: only whether the process exists
    except ProcessLookupError:
        return True
    except (ValueError, OSError):  # not a process id, or one of another user's
        return False
    return False


def _points(collocation: Collocation) -> int:
    return sum(collocation.intervals) * (collocation.degree + 1)


def main(argv: list[str]) -> int:
    """The detached process: compile as ``casadi-shock compile`` does; the marker says what
    happens (RUNNING and this process's id while it runs, then "compiled", or the error in one
    line)."""
    marker, problem_path, combination, mesh, scheme = argv
    Path(marker).write_text(f"{RUNNING}{os.getpid()}\n")
    from casadi_shock.analysis.compiling import compile_solvers
    from casadi_shock.problem.files import load_problem

    try:
        problem = load_problem(problem_path)
        if json.loads(combination) is not None:
            problem = problem.with_combination(json.loads(combination))
        compile_solvers([problem], Collocation(**json.loads(mesh), scheme=scheme))
    except Exception as error:  # kept for whoever looks; nothing waits on this process
        Path(marker).write_text(f"{type(error).__name__}: {error}\n")
        return 1
    Path(marker).write_text(DONE)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
