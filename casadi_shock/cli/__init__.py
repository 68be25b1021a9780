"""The ``casadi-shock`` command.

Exit status: 0 on success, 2 for bad input (one line on stderr), 3 when the solver fails.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from casadi_shock.cli.parser import BAD_INPUT, SOLVER_FAILED, parser
from casadi_shock.errors import ProblemError, SolverError

#: The options that name a file a command writes.
OUTPUTS = ("csv", "plot", "write_problem")


def check_outputs(args: argparse.Namespace) -> None:
    """Refuse, before any work, an output file that cannot be written: one in a folder that
    does not exist or cannot be written, a folder, or a figure of a kind matplotlib does not
    write (a name without an extension is written as PNG)."""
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


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    try:
        args = parser().parse_args(argv)
    except SystemExit as done:  # --help, or a usage error already reported in one line
        return done.code if isinstance(done.code, int) else BAD_INPUT
    try:
        check_outputs(args)
        args.run(args)
    except BrokenPipeError:  # the reader of stdout went away (e.g. `| head`): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except ProblemError as error:
        print(f"casadi-shock: error: {error}", file=sys.stderr)
        return BAD_INPUT
    except SolverError as error:
        print(f"casadi-shock: solver failed: {error}", file=sys.stderr)
        return SOLVER_FAILED
    except Exception as error:  # a defect of the package's own: still one line, never a traceback
        first = str(error).strip().splitlines()[0] if str(error).strip() else ""
        print(f"casadi-shock: internal error ({type(error).__name__}): {first}", file=sys.stderr)
        return SOLVER_FAILED
    return 0
