"""The ``casadi-shock`` command.

Exit status: 0 on success, 2 for bad input (one line on stderr), 3 when the solver fails.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from collections.abc import Callable, Sequence

import numpy as np

from casadi_shock.collocation import SCHEMES, Collocation
from casadi_shock.errors import ProblemError, SolverError
from casadi_shock.problem_file import load_problem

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
        "--degree", type=int, default=defaults.degree, help=f"collocation degree (default {defaults.degree})"
    )
    solve_cmd.add_argument("--scheme", choices=SCHEMES, default=defaults.scheme)
    solve_cmd.add_argument("--verbose", action="store_true", help="show IPOPT's iterations")
    solve_cmd.set_defaults(run=_solve)

    extract = commands.add_parser("extract-inflow", help="inflow function from an area curve and t_f")
    extract.add_argument("problem", help="problem file (TOML): the system and, unless --area-csv, a(T)")
    extract.add_argument("--filling-time", type=float, required=True, metavar="S", help="measured t_f, s")
    extract.add_argument("--area-csv", metavar="FILE", help="measured points T, S_p/S_o to fit instead")
    extract.add_argument("--degree", type=int, default=10, help="degree of the inflow fit (default 10)")
    extract.add_argument("--area-degree", type=int, default=10, help="degree of the area fit (default 10)")
    extract.add_argument("--json", action="store_true", help="print one JSON object")
    extract.add_argument("--plot", metavar="FILE", help="write b(T), its fit and residuals as PNG")
    extract.set_defaults(run=_extract)

    for name, run, text in (
        ("table1", _table1, "the report's Table I beside the computed deviations"),
        ("table2", _table2, "the report's Table II filling times beside the computed ones"),
    ):
        table = commands.add_parser(name, help=text)
        table.add_argument("--problems", metavar="DIR", help="the report's problem files (default problems/)")
        table.add_argument("--json", action="store_true", help="print JSON")
        if name == "table1":
            table.add_argument("--plot", metavar="FILE", help="computed against the report's deviations, PNG")
        table.set_defaults(run=run)

    sensitivity = commands.add_parser("sensitivity", help="exact derivatives of the results")
    sensitivity.add_argument("problem", help="problem file (TOML)")
    sensitivity.add_argument("--wrt", nargs="+", metavar="NAME", help="inputs by dotted key (default: all)")
    sensitivity.add_argument("--json", action="store_true", help="print one JSON object")
    sensitivity.add_argument("--plot", metavar="FILE", help="tornado chart of d ln y / d ln x, PNG")
    sensitivity.set_defaults(run=_sensitivity)

    fit = commands.add_parser("fit-area", help="fit the area polynomial to a measured force trace")
    fit.add_argument("problem", help="problem file (TOML): the system and the starting polynomials")
    fit.add_argument("--trace", required=True, metavar="CSV", help="columns time (s from snatch) and force")
    fit.add_argument("--degree", type=int, default=8, help="degree of the area polynomial (default 8)")
    fit.add_argument("--free-end", action="store_true", help="do not require a(1) = model.steady_area_ratio")
    fit.add_argument("--max-area", type=float, metavar="A", help="upper bound on S_p/S_o over [T_0, 1]")
    fit.add_argument(
        "--regularisation", type=float, default=0.0, help="weight of the a'' penalty (default 0)"
    )
    fit.add_argument("--fit-inflow", action="store_true", help="fit the inflow polynomial too")
    fit.add_argument("--inflow-only", action="store_true", help="fit the inflow polynomial instead")
    fit.add_argument("--json", action="store_true", help="print one JSON object")
    fit.add_argument("--plot", metavar="FILE", help="trace, fit and residuals, PNG")
    fit.add_argument("--write-problem", metavar="FILE", help="write the problem with the fitted polynomials")
    fit.set_defaults(run=_fit)

    sweep = commands.add_parser("sweep", help="a full grid over inputs: F_max and t_f envelopes")
    sweep.add_argument("problem", help="problem file (TOML)")
    sweep.add_argument("--vary", nargs="+", required=True, metavar="KEY=START:STOP:COUNT")
    monte = commands.add_parser("monte-carlo", help="a Monte Carlo dispersion over inputs")
    monte.add_argument("problem", help="problem file (TOML)")
    monte.add_argument("--samples", type=int, required=True, metavar="N")
    monte.add_argument("--seed", type=int, required=True, metavar="S")
    monte.add_argument("--vary", nargs="+", required=True, metavar="KEY=DIST(...)")
    for batch, run in ((sweep, _sweep), (monte, _monte_carlo)):
        batch.add_argument("--csv", metavar="FILE", help="write the table of cases")
        batch.add_argument("--json", action="store_true", help="print one JSON object per case")
        batch.add_argument("--plot", metavar="FILE", help="PNG of the results")
        batch.add_argument("--quiet", action="store_true", help="no progress bar")
        batch.add_argument("--scheduler", metavar="ADDRESS", help="solve on a Dask cluster (tcp://host:port)")
        batch.set_defaults(run=run)

    figures = commands.add_parser("figures", help="the report's figures, recomputed, as PNG files")
    figures.add_argument("--out", default="figures", metavar="DIR", help="output folder (default figures/)")
    figures.add_argument("--problems", metavar="DIR", help="the report's problem files (default problems/)")
    figures.set_defaults(run=_figures)
    return parser


def _solve(args: argparse.Namespace) -> None:
    from casadi_shock.solver import solve

    problem = load_problem(args.problem)
    if args.combination is not None:
        problem = problem.with_combination(args.combination)
    collocation = Collocation(inflation_intervals=args.intervals, degree=args.degree, scheme=args.scheme)
    solution = solve(problem, collocation, verbose=args.verbose)
    if args.csv:
        _write(args.csv, solution.write_csv)
    if args.plot:
        from casadi_shock.figures import plot_solution

        _write(args.plot, lambda path: plot_solution(solution, path))
    print(json.dumps(solution.summary(), indent=2) if args.json else solution.describe())


def _extract(args: argparse.Namespace) -> None:
    from casadi_shock.extraction import extract_inflow

    extraction = extract_inflow(
        load_problem(args.problem),
        args.filling_time,
        degree=args.degree,
        area_csv=args.area_csv,
        area_degree=args.area_degree,
    )
    if args.plot:
        from casadi_shock.figures import extraction_figure

        _write(args.plot, lambda path: extraction_figure(path, extraction))
    if args.json:
        print(json.dumps(extraction.summary(), indent=2))
        return
    lines = [f"inflow function b(T) = v_in*/v, degree {extraction.inflow.degree}, ascending powers of T:"]
    lines += [f"  T^{n:<2d} {c: .10f}" for n, c in enumerate(extraction.inflow.coefficients)]
    lines.append(f"fit residual: rms {extraction.inflow.rms:.3g}, max {extraction.inflow.max_error:.3g}")
    if extraction.area_fit is not None:
        lines.append(
            f"area fit residual: rms {extraction.area_fit.rms:.3g} (degree {extraction.area_fit.degree})"
        )
    lines.append(
        f"round trip: Eq 27 with this inflow gives t_f = {extraction.roundtrip_filling_time:.5g} s"
        f" ({100 * extraction.roundtrip_error:+.3f}% of {extraction.filling_time:g} s)"
    )
    if abs(extraction.volume_mismatch) > 1e-3:
        lines.append(
            f"note: the area curve ends with V(1) {100 * extraction.volume_mismatch:+.1f}% of V_max"
            " (a(1) is not model.steady_area_ratio), so the round trip cannot return t_f exactly"
        )
    print("\n".join(lines))


def _table1(args: argparse.Namespace) -> None:
    from casadi_shock.report import table1, table1_summary

    cells = table1(args.problems)
    summary = table1_summary(cells)
    if args.plot:
        from casadi_shock.figures import table1_figure

        _write(args.plot, lambda path: table1_figure(path, cells))
    if args.json:
        print(json.dumps([dataclasses.asdict(cell) for cell in cells], indent=2))
        return
    print(
        f"{'comb':>4s}  {'case':26s} {'paper %':>8s} {'computed %':>10s} {'diff':>6s}"
        f" {'measured F_max':>14s} {'computed F_max':>14s} {'t_f [s]':>8s}"
    )
    for cell in cells:
        if cell.computed_deviation is None:
            print(f"{cell.combination:4d}  {cell.case:26s} {cell.paper_deviation:8d}  failed: {cell.status}")
            continue
        print(
            f"{cell.combination:4d}  {cell.case:26s} {cell.paper_deviation:8d}"
            f" {cell.computed_deviation:10.1f} {cell.difference:+6.1f}"
            f" {cell.measured_max_force:14.6g} {cell.computed_max_force:14.6g} {cell.filling_time:8.4g}"
        )
    print(
        f"{summary['within_10_points']} of {summary['cells']} cells agree within 10 points;"
        f" median difference {summary['median_difference']:+.1f} points"
        f" (median absolute {summary['median_absolute_difference']:.1f});"
        f" fits within 10% of the measured F_max: report {summary['paper_fits']},"
        f" computed {summary['computed_fits']}"
    )


def _table2(args: argparse.Namespace) -> None:
    from casadi_shock.report import table2

    rows = table2(args.problems)
    if args.json:
        print(json.dumps([dataclasses.asdict(row) for row in rows], indent=2))
        return
    print(
        f"{'comb':>4s}  {'case (series file)':24s} {'D_o':>4s} {'W':>6s} {'v_s':>5s}"
        f" {'Table II t_f':>12s} {'computed t_f':>12s} {'re-extracted b vs published':>28s}"
    )
    for row in rows:
        print(
            f"{row.combination:4d}  {row.case:24s} {row.diameter:4g} {row.weight:6g} {row.velocity:5g}"
            f" {row.paper_filling_time:12.4g} {row.computed_filling_time:12.4g}"
            f" {100 * row.inflow_difference:26.1f} %"
        )


def _sensitivity(args: argparse.Namespace) -> None:
    from casadi_shock.sensitivity import RESULTS, sensitivities

    found = sensitivities(load_problem(args.problem), wrt=args.wrt)
    if args.plot:
        from casadi_shock.figures import tornado_figure

        _write(args.plot, lambda path: tornado_figure(path, found))
    if args.json:
        print(json.dumps(found.summary(), indent=2))
        return
    for result in RESULTS:
        normal = found.normalised(result)
        print(f"{result} = {found.values[result]:.6g}")
        print(f"  {'input':26s} {'value':>14s} {'derivative':>14s} {'d ln y/d ln x':>14s}")
        for key, derivative in found.derivatives[result].items():
            print(f"  {key:26s} {found.inputs[key]:14.6g} {derivative:14.6g} {normal[key]:14.4f}")
    if found.peak_at_jump:
        print("F_max is the force just after the jump at T_0: its time moves only with t_f and T_0")


def _fit(args: argparse.Namespace) -> None:
    from casadi_shock.fitting import fit_area, write_problem

    result = fit_area(
        load_problem(args.problem),
        args.trace,
        degree=args.degree,
        steady_end=not args.free_end,
        max_area=args.max_area,
        regularisation=args.regularisation,
        fit_inflow=args.fit_inflow or args.inflow_only,
        fit_area_polynomial=not args.inflow_only,
    )
    if args.plot:
        from casadi_shock.figures import fit_figure

        _write(args.plot, lambda path: fit_figure(path, result))
    if args.write_problem:
        _write(args.write_problem, lambda path: write_problem(result.problem, path))
    if args.json:
        print(json.dumps(result.summary(), indent=2))
        return
    summary = result.summary()
    lines = [f"fitted {', '.join(result.fitted)} to {summary['samples']} samples of the trace"]
    for name in result.fitted:
        errors = summary["standard_errors"][name]
        lines.append(f"{name} polynomial, ascending powers of T (coefficient, standard error):")
        lines += [f"  T^{n:<2d} {c: .8g}  +- {e:.2g}" for n, (c, e) in enumerate(zip(summary[name], errors))]
    lines.append(f"filling time t_f = {result.filling_time:.5g} s +- {result.filling_time_error:.2g} s")
    lines.append(f"F_max = {result.solution.max_force:.6g} at t = {result.solution.time_of_max_force:.4g} s")
    lines.append(f"rms residual {result.rms_residual:.4g}")
    print("\n".join(lines))


def _grid(text: str) -> tuple[str, list[float]]:
    key, _, spec = text.partition("=")
    parts = spec.split(":")
    try:
        start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
    except (IndexError, ValueError):
        raise ProblemError(
            f"--vary {text!r}: write KEY=START:STOP:COUNT, e.g. deployment.velocity=150:260:12"
        ) from None
    if len(parts) != 3 or count < 1:
        raise ProblemError(f"--vary {text!r}: write KEY=START:STOP:COUNT with COUNT >= 1")
    return key, list(np.linspace(start, stop, count))


def _batch_output(args: argparse.Namespace, table, plot) -> None:
    if args.csv:
        _write(args.csv, table.write_csv)
    if args.plot:
        _write(args.plot, plot)
    if args.json:
        print(json.dumps(table.rows(), indent=2))


def _sweep(args: argparse.Namespace) -> None:
    from casadi_shock.studies import sweep

    vary = dict(_grid(text) for text in args.vary)
    table = sweep(
        load_problem(args.problem), vary, client=args.scheduler, progress=False if args.quiet else None
    )
    from casadi_shock.figures import sweep_figure

    _batch_output(args, table, lambda path: sweep_figure(path, table))
    if not args.json:
        keys = list(table.inputs)
        print(
            "  ".join(f"{k:>20s}" for k in keys)
            + f" {'t_f [s]':>10s} {'F_max':>12s} {'t(F_max)':>9s}  status"
        )
        for row in table.rows():
            values = "  ".join(f"{row[k]:20.6g}" for k in keys)
            if row["status"] == "ok":
                results = (
                    f"{row['filling_time']:10.4f} {row['max_force']:12.6g} {row['time_of_max_force']:9.4f}"
                )
                print(f"{values} {results}  ok")
            else:
                print(f"{values} {'':10s} {'':12s} {'':9s}  {row['status']}: {row['reason']}")


def _monte_carlo(args: argparse.Namespace) -> None:
    from casadi_shock.studies import monte_carlo

    vary = dict(text.partition("=")[::2] for text in args.vary)
    study = monte_carlo(
        load_problem(args.problem),
        vary,
        samples=args.samples,
        seed=args.seed,
        client=args.scheduler,
        progress=False if args.quiet else None,
    )
    from casadi_shock.figures import monte_carlo_figure

    _batch_output(args, study.table, lambda path: monte_carlo_figure(path, study))
    if args.json:
        return
    summary = study.summary()
    print(f"{summary['solved']} of {summary['samples']} cases solved (seed {args.seed})")
    for result in ("max_force", "filling_time"):
        entry = summary[result]
        print(f"{result}: mean {entry['mean']:.6g}, standard deviation {entry['std']:.4g}")
        for name, value in entry.items():
            if name.startswith("p"):
                low, high = value["interval"]
                print(f"  {name:>6s} {value['value']:12.6g}   95% interval [{low:.6g}, {high:.6g}]")
        if "linearised" in entry:
            lin = entry["linearised"]
            print(
                f"  first-order estimate from the sensitivities: mean {lin['mean']:.6g}, sd {lin['std']:.4g}"
            )
    failed = study.table.status != "ok"
    for status, reason in zip(study.table.status[failed][:5], study.table.reason[failed][:5]):
        print(f"  failed case: {status}: {reason}")


def _figures(args: argparse.Namespace) -> None:
    from casadi_shock.figures import report_figures

    for path in report_figures(args.out, args.problems):
        print(path)


def _write(path: str, writer: Callable[[str], object]) -> None:
    try:
        writer(path)
    except OSError as error:
        raise ProblemError(f"{path}: cannot write ({error.strerror})") from None


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
