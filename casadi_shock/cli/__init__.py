"""The ``casadi-shock`` command: dispatch, and each failure as one line on stderr and an exit
status (docs/reference/exit-status.md), under ``--json`` also a JSON error object on stdout.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

from casadi_shock.cli import output
from casadi_shock.cli.parser import BAD_INPUT, INTERNAL_ERROR, SOLVER_FAILED, parser
from casadi_shock.errors import ProblemError, SolverError, ValidityWarning

#: The options that name a file a command writes.
OUTPUTS = ("csv", "plot", "write_problem")


def check_outputs(args: argparse.Namespace) -> None:
    """Refuse, before any work, an output file that cannot be written (a missing or read-only
    folder, a folder, a figure of a kind matplotlib does not write)."""
    for option in OUTPUTS:
        name = getattr(args, option, None)
        if name is None:
            continue
        flag, path = "--" + option.replace("_", "-"), Path(name)
        kind = path.suffix.lower().lstrip(".")
        if not name.strip() or path.is_dir():
            raise ProblemError(f"{flag} {name!r}: give the name of a file to write")
        if not path.parent.is_dir() or not os.access(path.parent, os.W_OK):
            raise ProblemError(
                f"{flag} {name}: cannot write in the folder {path.parent} (missing or read-only)"
            )
        if option == "plot" and kind:
            from matplotlib.backend_bases import FigureCanvasBase  # a plot imports it anyway

            kinds = FigureCanvasBase.get_supported_filetypes()
            if kind not in kinds:
                raise ProblemError(f"{flag} {name}: a figure is written as one of {', '.join(sorted(kinds))}")
    out = getattr(args, "out", None)
    if out is not None and Path(out).exists() and not Path(out).is_dir():
        raise ProblemError(f"--out {out}: a file is there, not a folder")


#: The kind of each failure, and its exit status.
FAILURES = {ProblemError: ("bad input", BAD_INPUT), SolverError: ("solver failed", SOLVER_FAILED)}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    try:
        args = parser().parse_args(argv)
    except SystemExit as done:  # --help, --version, or a usage error already said in one line
        return done.code if isinstance(done.code, int) else BAD_INPUT
    as_json = getattr(args, "json", False)
    failure = reply = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ValidityWarning)
        try:
            check_outputs(args)
            reply = args.run(args)
        except BrokenPipeError:
            return _quietly()
        except KeyboardInterrupt:
            print("casadi-shock: interrupted", file=sys.stderr)
            return 130
        except Exception as error:
            failure = error
    said = _said(caught)  # out of the recording: other warnings are shown as Python shows them
    if failure is not None:
        return _failed(args, failure, as_json, said)
    try:
        for line in said:
            print(f"casadi-shock: warning: {line}", file=sys.stderr)
        if as_json:
            print(output.dumps(output.document(args.command, reply.document, reply.inputs, said)))
        else:
            text = reply.text() if callable(reply.text) else reply.text
            if text:
                print(text)
        sys.stdout.flush()
        if reply.error is not None:  # said after the output, whose rows give each case's reason
            return _failed(args, reply.error, False, [])
        if reply.then is not None:
            reply.then()
    except BrokenPipeError:  # the reader of stdout went away (e.g. `| head`): stop quietly
        return _quietly()
    except Exception as error:  # in the output or what follows it: still one line
        return _failed(args, error, False, [])
    return 0


def _said(caught: list) -> list[str]:
    """The validity warnings, once each; any other warning is shown as Python shows it."""
    said: list[str] = []
    for found in caught:
        if issubclass(found.category, ValidityWarning):
            if str(found.message) not in said:
                said.append(str(found.message))
        else:
            warnings.showwarning(found.message, found.category, found.filename, found.lineno)
    return said


def _failed(args: argparse.Namespace, error: Exception, as_json: bool, said: list[str]) -> int:
    """Say why a command failed, in one line on stderr (and as JSON under --json); its status."""
    kind, status = next(
        (found for cls, found in FAILURES.items() if isinstance(error, cls)),
        ("internal error", INTERNAL_ERROR),
    )
    if getattr(args, "debug", False):
        import traceback

        traceback.print_exception(error, file=sys.stderr)
    for line in said:
        print(f"casadi-shock: warning: {line}", file=sys.stderr)
    if kind == "internal error":  # a defect of the package's own: still one line
        first = str(error).strip().splitlines()[0] if str(error).strip() else ""
        message = f"{type(error).__name__}: {first}"
        print(f"casadi-shock: internal error ({message}); --debug shows where", file=sys.stderr)
    else:
        message = str(error)
        print(
            f"casadi-shock: {'error' if status == BAD_INPUT else 'solver failed'}: {message}", file=sys.stderr
        )
    if as_json:
        try:
            print(output.dumps(output.error_document(getattr(args, "command", None), kind, message, status)))
            sys.stdout.flush()
        except BrokenPipeError:  # the reader of stdout went away: the status still says why
            _quietly()
    return status


def _quietly() -> int:
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0
