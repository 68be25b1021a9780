"""The ``casadi-shock`` command's parser: every command, its options and their help."""

from __future__ import annotations

import argparse
from typing import NoReturn

from casadi_shock.cli import cache
from casadi_shock.cli import commands as handlers
from casadi_shock.numerics.mesh import SCHEMES, Collocation

#: Exit statuses: bad input, and a solve with no verified solution.
BAD_INPUT = 2
SOLVER_FAILED = 3


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr (and exit 2), as every other bad input."""

    def error(self, message: str) -> NoReturn:
        self.exit(BAD_INPUT, f"casadi-shock: error: {message} (see {self.prog} --help)\n")


def parser() -> argparse.ArgumentParser:
    """The ``casadi-shock`` command's parser, with every command and option."""
    parser = _Parser(
        prog="casadi-shock",
        description="Parachute opening shock by the method of Heinrich, Noreen and Saari (1975).",
    )
    commands = parser.add_subparsers(dest="command", required=True)

    solve_cmd = commands.add_parser("solve", help="filling time, peak force and force history")
    solve_cmd.add_argument("problem", help="problem file (TOML)")
    solve_cmd.add_argument("--json", action="store_true", help="print one JSON object")
    solve_cmd.add_argument("--csv", metavar="FILE", help="write the histories as CSV")
    solve_cmd.add_argument("--plot", metavar="FILE", help="write force and velocity as PNG")
    solve_cmd.add_argument(
        "--combination", type=int, metavar="N", help="use the report's combination N instead"
    )
    defaults = Collocation()
    solve_cmd.add_argument(
        "--intervals",
        type=int,
        metavar="N",
        default=defaults.inflation_intervals,
        help=f"collocation intervals of the inflation phase (default {defaults.inflation_intervals})",
    )
    solve_cmd.add_argument(
        "--degree", type=int, default=defaults.degree, help=f"collocation degree (default {defaults.degree})"
    )
    solve_cmd.add_argument("--scheme", choices=SCHEMES, default=defaults.scheme)
    solve_cmd.add_argument("--verbose", action="store_true", help="show IPOPT's iterations")
    solve_cmd.set_defaults(run=handlers.solve)

    extract = commands.add_parser("extract-inflow", help="inflow function from an area curve and t_f")
    extract.add_argument("problem", help="problem file (TOML): the system and, unless --area-csv, a(T)")
    extract.add_argument("--filling-time", type=float, required=True, metavar="S", help="measured t_f, s")
    extract.add_argument("--area-csv", metavar="FILE", help="measured points T, S_p/S_o to fit instead")
    extract.add_argument("--degree", type=int, default=10, help="degree of the inflow fit (default 10)")
    extract.add_argument("--area-degree", type=int, default=10, help="degree of the area fit (default 10)")
    extract.add_argument("--json", action="store_true", help="print one JSON object")
    extract.add_argument("--plot", metavar="FILE", help="write b(T), its fit and residuals as PNG")
    extract.set_defaults(run=handlers.extract)

    for name, run, text in (
        ("table1", handlers.table1, "the report's Table I beside the computed deviations"),
        ("table2", handlers.table2, "the report's Table II filling times beside the computed ones"),
    ):
        table = commands.add_parser(name, help=text)
        table.add_argument("--problems", metavar="DIR", help="the report's problem files (default problems/)")
        table.add_argument("--json", action="store_true", help="print JSON")
        if name == "table1":
            table.add_argument("--plot", metavar="FILE", help="computed against the report's deviations, PNG")
            table.add_argument("--bands", action="store_true", help="each cell over its case's [ranges]")
        table.set_defaults(run=run)

    sensitivity = commands.add_parser("sensitivity", help="exact derivatives of the results")
    sensitivity.add_argument("problem", help="problem file (TOML)")
    sensitivity.add_argument(
        "--wrt", nargs="+", action="extend", metavar="NAME", help="inputs by dotted key (default: all)"
    )
    sensitivity.add_argument("--json", action="store_true", help="print one JSON object")
    sensitivity.add_argument("--plot", metavar="FILE", help="tornado chart of d ln y / d ln x, PNG")
    sensitivity.set_defaults(run=handlers.sensitivity)

    compare = commands.add_parser("compare", help="t_f and F_max beside the handbook methods and the tests")
    compare.add_argument("problem", nargs="?", help="problem file (TOML); or --report")
    compare.add_argument("--report", action="store_true", help="every test case of the report")
    compare.add_argument("--problems", metavar="DIR", help="the report's problem files (default problems/)")
    compare.add_argument("--canopy", default="flat circular", metavar="TYPE", help="handbook canopy type")
    compare.add_argument("--exponent", type=float, metavar="J", help="Pflanz's drag-area exponent j")
    compare.add_argument("--json", action="store_true", help="print JSON")
    compare.add_argument(
        "--plot", metavar="FILE", help="F_max of each method against measured, PNG (--report)"
    )
    compare.set_defaults(run=handlers.compare)

    calibrate = commands.add_parser("calibrate", help="estimate unknown inputs from the tests' measurements")
    calibrate.add_argument("problems", nargs="+", help="problem files (TOML) with [measured] values")
    calibrate.add_argument("--unknown", nargs="+", action="extend", required=True, metavar="KEY=LOW:HIGH")
    calibrate.add_argument(
        "--separate",
        nargs="+",
        action="extend",
        default=[],
        metavar="KEY",
        help="unknowns estimated per test",
    )
    calibrate.add_argument(
        "--trace", nargs="+", action="extend", default=[], metavar="N=CSV", help="test N's force trace"
    )
    calibrate.add_argument("--uncertainty", type=float, default=0.05, help="measurement sd, a share (0.05)")
    calibrate.add_argument(
        "--method",
        choices=("ipopt", "least-squares"),
        help="one IPOPT problem (default for unreefed tests) or least squares on the verified solves",
    )
    calibrate.add_argument(
        "--fit-origin",
        metavar="LOW:HIGH",
        help="fit each trace's snatch instant (s on the trace's clock, within LOW..HIGH)",
    )
    calibrate.add_argument("--json", action="store_true", help="print one JSON object")
    calibrate.set_defaults(run=handlers.calibrate)

    fit = commands.add_parser("fit-area", help="fit the area polynomial to a measured force trace")
    fit.add_argument("problem", help="problem file (TOML): the system and the starting polynomials")
    fit.add_argument("--trace", required=True, metavar="CSV", help="columns time (s) and force")
    fit.add_argument("--degree", type=int, default=8, help="degree of the area polynomial (default 8)")
    fit.add_argument("--free-end", action="store_true", help="do not require a(1) = model.steady_area_ratio")
    fit.add_argument("--max-area", type=float, metavar="A", help="upper bound on S_p/S_o over [T_0, 1]")
    fit.add_argument(
        "--regularisation", type=float, default=0.0, help="weight of the a'' penalty (default 0)"
    )
    inflow = fit.add_mutually_exclusive_group()
    inflow.add_argument("--fit-inflow", action="store_true", help="fit the inflow polynomial too")
    inflow.add_argument("--inflow-only", action="store_true", help="fit the inflow polynomial instead")
    fit.add_argument("--json", action="store_true", help="print one JSON object")
    fit.add_argument("--plot", metavar="FILE", help="trace, fit and residuals, PNG")
    fit.add_argument("--write-problem", metavar="FILE", help="write the problem with the fitted polynomials")
    fit.set_defaults(run=handlers.fit)
    for command in (calibrate, fit):
        _trace_options(command)

    sweep = commands.add_parser("sweep", help="a full grid over inputs: F_max and t_f envelopes")
    sweep.add_argument("problem", help="problem file (TOML)")
    sweep.add_argument("--vary", nargs="+", action="extend", required=True, metavar="KEY=START:STOP:COUNT")
    monte = commands.add_parser("monte-carlo", help="a Monte Carlo dispersion over inputs")
    monte.add_argument("problem", help="problem file (TOML)")
    monte.add_argument("--samples", type=int, required=True, metavar="N")
    monte.add_argument("--seed", type=int, required=True, metavar="S")
    monte.add_argument("--vary", nargs="+", action="extend", required=True, metavar="KEY=DIST(...)")
    for batch, run in ((sweep, handlers.sweep), (monte, handlers.monte_carlo)):
        batch.add_argument("--csv", metavar="FILE", help="write the table of cases")
        batch.add_argument("--json", action="store_true", help="print one JSON object per case")
        batch.add_argument("--plot", metavar="FILE", help="PNG of the results")
        batch.add_argument("--quiet", action="store_true", help="no progress bar")
        batch.add_argument("--scheduler", metavar="ADDRESS", help="solve on a Dask cluster (tcp://host:port)")
        batch.set_defaults(run=run)

    compile_cmd = commands.add_parser(
        "compile", help="compile the solves' hottest Functions as C, once, for every later run"
    )
    compile_cmd.add_argument("problems", nargs="+", metavar="PROBLEM", help="problem files (TOML)")
    compile_cmd.add_argument("--jobs", type=int, metavar="N", help="compilers at once (default: the CPUs)")
    compile_cmd.set_defaults(run=handlers.compile_solvers)
    cache.add_parser(commands)

    figures = commands.add_parser("figures", help="the report's figures, recomputed, as PNG files")
    figures.add_argument("--out", default="figures", metavar="DIR", help="output folder (default figures/)")
    figures.add_argument("--problems", metavar="DIR", help="the report's problem files (default problems/)")
    figures.set_defaults(run=handlers.figures)
    return parser


def _trace_options(command: argparse.ArgumentParser) -> None:
    """How to read a trace as a load cell or an accelerometer gives it (see ``read_trace``)."""
    group = command.add_argument_group("trace columns, units and window")
    group.add_argument("--time-column", default="time", metavar="NAME", help="time column, s (default time)")
    group.add_argument("--force-column", default="force", metavar="NAME", help="force column (default force)")
    group.add_argument("--acceleration-column", metavar="NAME", help="the load's deceleration in g instead")
    group.add_argument(
        "--origin", metavar="S|snatch", help="snatch on the trace's clock, or found ('snatch')"
    )
    group.add_argument(
        "--window",
        metavar="START:END",
        help="the samples kept, on the trace's clock (a negative START: --window=-0.1:2)",
    )
