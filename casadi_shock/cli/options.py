"""What the commands' parsers share: exit statuses, the parser class, and the options that mean
the same on every command (the mesh, ``--json``, ``--csv``, ``--plot``, a trace's columns)."""

from __future__ import annotations

import argparse
from typing import NoReturn

from casadi_shock.numerics.mesh import SCHEMES, Collocation

#: Exit statuses: bad input, a solve with no verified solution, a defect of the package's own.
BAD_INPUT = 2
SOLVER_FAILED = 3
INTERNAL_ERROR = 4
#: What PROBLEM may be, on every command that takes one.
PROBLEM = "a problem file (TOML), or the name of an installed example (casadi-shock examples)"


class Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr (and exit 2), as every other bad input."""

    def error(self, message: str) -> NoReturn:
        self.exit(BAD_INPUT, f"casadi-shock: error: {message} (see {self.prog} --help)\n")


class Version(argparse.Action):
    """``--version``: print the versions and exit (read from the package metadata only then)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(version())
        parser.exit(0)


def version() -> str:
    """What ``--version`` prints: this package's version and CasADi's."""
    from casadi_shock.cli.output import versions

    found = versions()
    return f"casadi-shock {found['casadi-shock']} (CasADi {found['casadi']})"


def debug(command: argparse.ArgumentParser) -> None:
    """A command's ``--debug``, which leaves the top-level option's value alone where it is not
    given after the command."""
    command.add_argument(
        "--debug", action="store_true", default=argparse.SUPPRESS, help="on an error, show the traceback too"
    )


def factory(commands):
    """A function that adds a command with its help, examples and the shared ``--debug``."""

    def new(name: str, text: str, run, uses: list[str]) -> argparse.ArgumentParser:
        command = commands.add_parser(
            name,
            help=text,
            description=text[0].upper() + text[1:] + ".",
            epilog=examples(*uses),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        debug(command)
        command.set_defaults(run=run)
        return command

    return new


def examples(*lines: str) -> str:
    return "examples:\n" + "\n".join(f"  {line}" for line in lines)


def mesh(command: argparse.ArgumentParser) -> None:
    """The discretisation to start from (refinement goes on from it where verification asks)."""
    defaults = Collocation()
    group = command.add_argument_group("mesh")
    group.add_argument(
        "--intervals",
        type=int,
        metavar="N",
        default=defaults.inflation_intervals,
        help=f"collocation intervals of the inflation phase (default {defaults.inflation_intervals})",
    )
    group.add_argument(
        "--degree",
        type=int,
        default=defaults.degree,
        metavar="N",
        help=f"collocation degree (default {defaults.degree})",
    )
    group.add_argument(
        "--scheme",
        choices=SCHEMES,
        default=defaults.scheme,
        help=f"collocation points (default {defaults.scheme})",
    )


def outputs(command: argparse.ArgumentParser, csv: str | None = None, plot: str | None = None) -> None:
    """``--json``, and where the command has them ``--csv FILE`` and ``--plot FILE``."""
    group = command.add_argument_group("output")
    group.add_argument("--json", action="store_true", help="print one JSON object (with units and versions)")
    if csv:
        group.add_argument("--csv", metavar="FILE", help=csv)
    if plot:
        group.add_argument("--plot", metavar="FILE", help=f"{plot} (PNG, SVG, PDF, ... by FILE's extension)")


def trace_options(command: argparse.ArgumentParser) -> None:
    """How to read a trace as a load cell or an accelerometer gives it (see ``read_trace``)."""
    group = command.add_argument_group("trace columns, units and window")
    group.add_argument("--time-column", default="time", metavar="NAME", help="time column, s (default time)")
    group.add_argument("--force-column", default="force", metavar="NAME", help="force column (default force)")
    group.add_argument(
        "--acceleration-column",
        metavar="NAME[,NAME,NAME]",
        help="an accelerometer on the load instead: its column, or three axes' (their magnitude)",
    )
    group.add_argument(
        "--acceleration-unit",
        choices=("g", "m/s^2"),
        help="the accelerometer's unit (default: the units row's, else g)",
    )
    group.add_argument("--delimiter", metavar="CHAR", help="the column separator (default: sniffed)")
    group.add_argument("--encoding", default="utf-8-sig", metavar="NAME", help="the file's text encoding")
    group.add_argument(
        "--cfc",
        type=float,
        metavar="CLASS",
        help="low-pass filter by SAE J211's channel frequency class (60, 180, ...)",
    )
    group.add_argument(
        "--origin", metavar="S|snatch", help="snatch on the trace's clock, or found ('snatch')"
    )
    group.add_argument(
        "--window",
        metavar="START:END",
        help="the samples kept, on the trace's clock (a negative START: --window=-0.1:2)",
    )
