"""The compiled cache folder's contents, its background compiles' markers, and clearing it.

A background compile (:mod:`casadi_shock.cli.background`) is claimed by a marker file made before
its process starts (:func:`claim`); it holds :data:`RUNNING` and :data:`PROGRESS` while the process
runs, then :data:`DONE` or the error (:func:`marker_state`). The docs' compiled-cache page says how
commands use it.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

from casadi_shock.numerics import compiled

#: Set to "off" (or 0, no, false) to never compile in the background.
VARIABLE = "CASADI_SHOCK_AUTOCOMPILE"
#: The module the detached process runs (``python -m``, its marker the first argument).
PROCESS = "casadi_shock.cli.background"
#: A marker's name: this, the source digest and the hash of what it compiles. :func:`clear_cache`
#: removes every file named so (or so after a dot): markers, their part files, :func:`job_file`.
MARKER = "autocompile-"
MARKER_NAME = re.compile(r"^autocompile-([0-9a-f]{16})-[0-9a-f]{16}$")
#: What a marker holds once its process has compiled everything.
DONE = "compiled\n"
#: A running marker's first line: this and the process's id; its second, once known, PROGRESS.
RUNNING = "running "
PROGRESS = "{done} of {total} Functions compiled"
#: A marker still empty this many seconds after it was made is abandoned (its process never began).
STARTING = 120.0


class CompileRunning(RuntimeError):
    """:func:`clear_cache` refuses: a background compile is running in the cache folder."""


def turned_off() -> bool:
    """Whether :data:`VARIABLE` turns background compiles off."""
    return os.environ.get(VARIABLE, "").strip().lower() in ("off", "0", "no", "false")


def claim(marker: Path) -> bool:
    """Whether this process may start ``marker``'s compile: it made the marker, where none was or
    an abandoned one was. Older versions' markers go first. OSError where the folder is read-only."""
    folder = marker.parent
    folder.mkdir(parents=True, exist_ok=True)
    for old in [*folder.glob(MARKER + "*"), *folder.glob(f".{MARKER}*")]:
        if not old.name.lstrip(".").startswith(MARKER + compiled.source_digest()):
            old.unlink(missing_ok=True)
    return _claimed(marker)  # started before, and not abandoned: not again


def spawn(marker: Path, arguments: list[str]) -> None:
    """Start ``marker``'s detached process on ``arguments`` (its own session, nothing waits on it)."""
    subprocess.Popen(
        [sys.executable, "-m", PROCESS, str(marker), *arguments],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )


def job_file(marker: Path) -> Path:
    """The file holding a Python request's problems beside its marker until its process reads it
    (a dot first: not a marker to a reader that globs)."""
    return marker.with_name(f".{marker.name}.job")


def _claimed(marker: Path) -> bool:
    """Whether this process made ``marker``, where none or an abandoned one was. Of processes that
    find the same abandoned marker, the one whose rename takes it makes the new one (O_EXCL)."""
    try:
        os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        return True
    except FileExistsError:
        if not abandoned(marker):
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


def abandoned(marker: Path) -> bool:
    """Whether ``marker``'s compile died unfinished (its process is gone, or it is still empty after
    STARTING seconds); a done or failed one is not (a failure would fail again)."""
    state = marker_state(marker)
    return state is not None and state["state"] == "abandoned"


def write(marker: Path, text: str) -> None:
    """Replace the marker's text in one step, where it is still there: one removed by
    ``cache --clear --force`` is not made again, so a later command starts afresh."""
    if not marker.exists():
        return
    # a dot first: not a marker to a reader that globs
    part = marker.with_name(f".{marker.name}.{os.getpid()}.part")
    try:
        part.write_text(text)
        os.replace(part, marker)
    except OSError:  # the folder went read-only, or away: nobody can read the marker either
        part.unlink(missing_ok=True)


def marker_state(path: Path) -> dict | None:
    """What a background compile's marker says, as a dict (None where it cannot be read): its
    ``marker`` (file name), ``current`` (of this package version), ``age`` (seconds since it
    changed), ``state`` and, by state:

    - "starting": made, its process not yet begun;
    - "running": ``pid``, ``progress`` (:data:`PROGRESS`'s line with ``done`` and ``total``; None
      while it solves to find what to compile);
    - "compiled";
    - "failed": ``reason``, the error in the process's words;
    - "abandoned": see :func:`abandoned` (``pid`` where it began).
    """
    try:
        text = path.read_text()
        age = max(0.0, time.time() - path.stat().st_mtime)
    except (OSError, UnicodeDecodeError):
        return None
    named = MARKER_NAME.match(path.name)
    state: dict = {"marker": path.name, "current": bool(named) and named.group(1) == compiled.source_digest()}
    state["age"] = round(age, 1)
    if not text:
        return {**state, "state": "abandoned" if age > STARTING else "starting"}
    if text == DONE:
        return {**state, "state": "compiled"}
    first, _, rest = text.partition("\n")
    if not first.startswith(RUNNING):
        return {**state, "state": "failed", "reason": text.strip()}
    try:
        pid = int(first[len(RUNNING) :])
    except ValueError:
        pid = 0
    if pid < 1:  # not a process's id: not this package's marker as it writes them
        return {**state, "state": "failed", "reason": text.strip()}
    line = rest.strip()
    counts = re.fullmatch(PROGRESS.format(done=r"(\d+)", total=r"(\d+)"), line)
    running = {"pid": pid, "progress": line or None}
    if counts:
        running |= {"done": int(counts.group(1)), "total": int(counts.group(2))}
    return {**state, "state": "running" if _runs(pid) else "abandoned", **running}


def describe_compile(state: dict) -> str:
    """A :func:`marker_state` in words, e.g. "running (process 812): 3 of 18 Functions compiled"."""
    kind = state["state"]
    if kind == "running":
        return f"running (process {state['pid']}): {state['progress'] or 'solving, to find what to compile'}"
    if kind == "failed":
        return f"failed: {state['reason'].splitlines()[0]}"
    if kind == "abandoned":
        gone = f"its process {state['pid']} is gone" if "pid" in state else "its process never began"
        return f"abandoned ({gone}): the next command that wants it starts it again"
    return kind


def _runs(pid: int) -> bool:
    """Whether a process of this id may still run (True where that cannot be told)."""
    if os.name == "nt":  # Windows' os.kill would end the process
        return True
    try:
        os.kill(pid, 0)  # signal 0: only whether the process exists
    except ProcessLookupError:
        return False
    except (OverflowError, OSError):  # one of another user's, or no process id at all
        return True
    return True


def markers(folder: Path) -> list[Path]:
    """The folder's markers (not the files being made in their place)."""
    return sorted(p for p in folder.glob(MARKER + "*") if MARKER_NAME.match(p.name) and p.is_file())


def cache_report() -> dict:
    """What the compiled cache holds: what ``casadi-shock cache`` prints.

    Returns
    -------
    dict
        ``folder`` (None: the cache is off), ``exists``, ``compiler`` (None: none found),
        ``version`` (the source digest), ``libraries`` and ``stale`` (this version's and others',
        each a ``count`` and a total ``size``), ``scratch`` (compiles' scratch folders),
        ``compiles`` (each background compile's :func:`marker_state`) and ``units``.
    """
    folder, cc = compiled.cache_folder(), compiled.compiler()
    report: dict = {
        "folder": None if folder is None else str(folder),
        "exists": False,
        "compiler": None if cc is None else shlex.join(cc),
        "version": compiled.source_digest(),
        "libraries": {"count": 0, "size": 0},
        "stale": {"count": 0, "size": 0},
        "scratch": 0,
        "compiles": [],
        "units": {
            "size": "B",
            "age": "s",
            "count": "1",
            "scratch": "1",
            "pid": "1",
            "jobs": "1",
            "niceness": "1",
        },
    }
    if folder is None or not folder.is_dir():
        return report
    report["exists"] = True
    for path in folder.iterdir():
        try:
            if compiled.LIBRARY.match(path.name) and path.is_file():
                held = report[
                    "libraries" if path.name.startswith(compiled.source_digest() + "-") else "stale"
                ]
                held["size"] += path.stat().st_size
                held["count"] += 1
            elif path.name.startswith(compiled.SCRATCH) and path.is_dir():
                report["scratch"] += 1
        except OSError:  # removed while it was read
            continue
    states = (marker_state(path) for path in markers(folder))
    report["compiles"] = [state for state in states if state is not None]
    return report


def clear_cache(force: bool = False) -> list[Path]:
    """Remove this package's files from the cache folder: libraries of every version, the
    :data:`MARKER` files and the compiles' scratch folders; any other file is kept.

    Parameters
    ----------
    force
        Clear even while a background compile runs: it goes on (what it finishes is kept) or
        fails; its marker is not made again, so a later command compiles what is missing.

    Returns
    -------
    list of Path
        What was removed (none where the cache is off or its folder does not exist).

    Raises
    ------
    CompileRunning
        Where a background compile is running (or starting), unless ``force``: nothing removed.
    RuntimeError
        Where a file cannot be removed (what was removed before it stays removed).
    """
    folder = compiled.cache_folder()
    if folder is None or not folder.is_dir():
        return []
    running = [s for p in markers(folder) if (s := marker_state(p)) and s["state"] in ("starting", "running")]
    if running and not force:
        state = running[0]
        doing = f"process {state['pid']}, {state['progress'] or 'solving'}" if "pid" in state else "starting"
        raise CompileRunning(f"a background compile is running in {folder} ({doing})")
    try:
        entries = sorted(folder.iterdir())
    except OSError as error:
        raise RuntimeError(f"cannot read {folder}: {error.strerror or error}") from None
    removed = []
    for path in entries:
        try:
            if path.name.startswith(compiled.SCRATCH) and path.is_dir() and not path.is_symlink():
                shutil.rmtree(path, ignore_errors=True)  # a file another process removed first is gone
                if path.exists():
                    raise PermissionError(13, "it is not all removed", str(path))
            elif (
                compiled.LIBRARY.match(path.name) or path.name.lstrip(".").startswith(MARKER)
            ) and not path.is_dir():
                path.unlink()
            else:
                continue
        except FileNotFoundError:  # another process removed it first
            continue
        except OSError as error:
            raise RuntimeError(
                f"cannot remove {path}: {error.strerror or error} ({len(removed)} removed before it)"
            ) from None
        removed.append(path)
    return removed
