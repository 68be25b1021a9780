"""``casadi-shock cache``: what the compiled cache holds, how far its background compiles are,
and clearing it (:mod:`casadi_shock.numerics.cache_contents`)."""

from __future__ import annotations

import argparse
import os

from casadi_shock.cli.options import debug
from casadi_shock.cli.output import Reply
from casadi_shock.errors import ProblemError

EPILOG = """\
examples:
  casadi-shock cache                  the folder, its libraries and background compiles
  casadi-shock cache --json           the same as one JSON object (sizes in bytes)
  casadi-shock cache --clear          remove this package's libraries, markers and scratch
  casadi-shock cache --clear --force  ... even while a background compile runs

environment:
  CASADI_SHOCK_CACHE=FOLDER|off       where the cache is, or no cache
  CASADI_SHOCK_AUTOCOMPILE=off        never compile in the background
  CASADI_SHOCK_COMPILE_JOBS=N         compilers at once (background default 1)
"""


def add_parser(commands) -> argparse.ArgumentParser:
    """Add the ``cache`` command to the command line's subparsers."""
    command = commands.add_parser(
        "cache",
        help="show the compiled cache and its background compiles, or clear it",
        description="Show where the compiled Functions are kept, what the folder holds and how far\n"
        "each background compile is; or clear the folder of this package's files.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    command.add_argument("--json", action="store_true", help="print one JSON object (sizes in bytes)")
    command.add_argument(
        "--clear",
        action="store_true",
        help="remove this package's libraries (of every version), compile markers and scratch folders;"
        " other files of the folder are kept",
    )
    command.add_argument(
        "--force",
        action="store_true",
        help="with --clear: clear even while a background compile runs (what it still finishes"
        " stays; a later command compiles the rest)",
    )
    debug(command)
    command.set_defaults(run=run)
    return command


def run(args: argparse.Namespace) -> Reply:
    from casadi_shock.numerics import cache_contents  # here: the parser imports this module

    if args.force and not args.clear:
        raise ProblemError("--force is for --clear: give both, or neither")
    if args.clear:
        return clear(args)
    report = {**cache_contents.cache_report(), "background": settings()}
    return Reply(describe(report), report)


def settings() -> dict:
    """How a command compiles in the background: whether it does, and how many compilers."""
    # imported here, not at the top: `python -m casadi_shock.cli.background` runs it as __main__
    from casadi_shock.cli import background
    from casadi_shock.numerics import cache_contents

    return {
        "on": not cache_contents.turned_off(),
        "jobs": background.background_jobs(),
        "niceness": background.NICENESS if hasattr(os, "nice") else 0,
    }


def describe(report: dict) -> str:
    """The report in lines, for a reader."""
    from casadi_shock.numerics import cache_contents, compiled  # here: the parser imports this module

    folder = report["folder"]
    if folder is None:
        folder = f"none (the cache is off: {compiled.FOLDER_VARIABLE}=off)"
    elif not report["exists"]:
        folder += " (not made yet)"
    lines = [
        f"cache folder:   {folder}",
        f"C compiler:     {report['compiler'] or 'none found (set CC, or install cc, gcc or clang)'}",
    ]
    if report["folder"] is None:
        return "\n".join(lines)
    lines.append(f"this version:   {_count(report['libraries'])} (source digest {report['version']})")
    lines.append(f"other versions: {_count(report['stale'])} (stale: the next compile removes them)")
    if report["scratch"]:
        lines.append(
            f"scratch:        {_plural(report['scratch'], 'folder')} of compiles under way or killed"
        )
    on = report["background"]
    if on["on"]:
        from casadi_shock.numerics import libraries  # here: every command imports this module

        compilers = f"{_plural(on['jobs'], 'compiler')} at once ({libraries.JOBS_VARIABLE})"
        niced = f"niced +{on['niceness']}" if on["niceness"] else "not niced (no os.nice here)"
        lines.append(f"background:     on, {niced}, {compilers}")
    else:
        lines.append(f"background:     off ({cache_contents.VARIABLE}=off)")
    if not report["compiles"]:
        lines.append("compiles:       none")
    for number, state in enumerate(report["compiles"]):
        version = "" if state["current"] else " (another version's)"
        label = "compiles:" if number == 0 else ""
        lines.append(f"{label:15s} {state['marker']}{version}: {cache_contents.describe_compile(state)}")
    return "\n".join(lines)


def clear(args: argparse.Namespace) -> Reply:
    """Clear the cache and say what was removed."""
    from casadi_shock.numerics import cache_contents, compiled  # here: the parser imports this module

    folder = compiled.cache_folder()
    if folder is None:
        message = f"the cache is off ({compiled.FOLDER_VARIABLE}=off): nothing to clear"
        return Reply(message, {"folder": None, "removed": [], "size": 0, "units": {"size": "B"}})
    report = cache_contents.cache_report()
    running = [s["pid"] for s in report["compiles"] if s["state"] == "running"]
    try:
        removed = cache_contents.clear_cache(force=args.force)
    except cache_contents.CompileRunning as error:
        raise ProblemError(f"{error}; wait for it to finish, or clear with --force") from None
    except RuntimeError as error:  # a file that cannot be removed
        raise ProblemError(f"cache --clear: {error}") from None
    size = report["libraries"]["size"] + report["stale"]["size"]  # as they were just before
    names = [path.name for path in removed]
    document = {"folder": str(folder), "removed": names, "size": size, "units": {"size": "B"}}
    libraries = sum(1 for path in removed if compiled.LIBRARY.match(path.name))
    markers = sum(1 for path in removed if path.name.lstrip(".").startswith(cache_contents.MARKER))
    scratch = len(removed) - libraries - markers
    lines = [
        f"removed from {folder}: {_plural(libraries, 'library', 'libraries')} ({_size(size)}),"
        f" {_plural(markers, 'compile marker')}, {_plural(scratch, 'scratch folder')}"
    ]
    for pid in running:
        lines.append(
            f"process {pid} was compiling: what it still finishes stays; a later command compiles the rest"
        )
    return Reply("\n".join(lines), document)


def _count(held: dict) -> str:
    return f"{_plural(held['count'], 'library', 'libraries')}, {_size(held['size'])}"


def _plural(count: int, one: str, many: str | None = None) -> str:
    return f"{count} {one if count == 1 else many or one + 's'}"


def _size(size: int) -> str:
    """Bytes for a reader: B, kB, MB or GB (powers of 1000)."""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if size >= scale:
            return f"{size / scale:.1f} {unit}"
    return f"{size} B"
