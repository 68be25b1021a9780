"""The ``casadi-shock`` command.

Exit status: 0 on success, 2 for bad input (one line on stderr), 3 when the solver fails.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from casadi_shock.collocation import SCHEMES, Collocation
from casadi_shock.errors import ProblemError, SolverError
from casadi_shock.problem_file import load_problem
from casadi_shock.solver import solve

BAD_INPUT = 2
SOLVER_FAILED = 3


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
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
        "--degree",
        type=int,
        default=defaults.degree,
        help=f"collocation polynomial degree (default {defaults.degree})",
    )
    solve_cmd.add_argument("--scheme", choices=SCHEMES, default=defaults.scheme)
    solve_cmd.add_argument("--verbose", action="store_true", help="show IPOPT's iterations")
    return parser


def _solve(args: argparse.Namespace) -> None:
    problem = load_problem(args.problem)
    if args.combination is not None:
        problem = problem.with_combination(args.combination)
    collocation = Collocation(
        drag_only_intervals=Collocation().drag_only_intervals,
        inflation_intervals=args.intervals,
        degree=args.degree,
        scheme=args.scheme,
    )
    solution = solve(problem, collocation, verbose=args.verbose)
    if args.csv:
        _write(args.csv, solution.write_csv)
    if args.plot:
        from casadi_shock.plotting import plot_solution

        _write(args.plot, lambda path: plot_solution(solution, path))
    if args.json:
        print(json.dumps(solution.summary(), indent=2))
    else:
        print(solution.describe())


def _write(path: str, writer) -> None:
    try:
        writer(path)
    except OSError as error:
        raise ProblemError(f"{path}: cannot write ({error.strerror})") from None


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
        _solve(args)
    except ProblemError as error:
        print(f"casadi-shock: error: {error}", file=sys.stderr)
        return BAD_INPUT
    except SolverError as error:
        print(f"casadi-shock: solver failed: {error}", file=sys.stderr)
        return SOLVER_FAILED
    return 0


if __name__ == "__main__":
    sys.exit(main())
