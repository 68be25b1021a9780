"""The commands of the command line: each parses nothing, calls the package and prints."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Callable

import numpy as np

from casadi_shock.errors import CasadiShockError, ProblemError, SolverError
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.problem.files import load_problem
from casadi_shock.problem.measurements import read_trace


def solve(args: argparse.Namespace) -> None:
    from casadi_shock.solver.single import solve

    problem = load_problem(args.problem)
    if args.combination is not None:
        problem = problem.with_combination(args.combination)
    collocation = Collocation(inflation_intervals=args.intervals, degree=args.degree, scheme=args.scheme)
    solution = solve(problem, collocation, verbose=args.verbose)
    if args.csv:
        write(args.csv, solution.write_csv)
    if args.plot:
        from casadi_shock.figures import plot_solution

        write(args.plot, lambda path: plot_solution(solution, path))
    print(json.dumps(solution.summary(), indent=2) if args.json else solution.describe())
    compile_later(args.problem, args.combination, collocation)


def compile_later(
    problem: str, combination: int | None = None, collocation: Collocation | None = None
) -> None:
    """After a command's output: compile in the background what it built and the cache lacks
    (:mod:`casadi_shock.cli.background`), saying so in one line where that starts."""
    from casadi_shock.cli import background

    if background.compile_later(problem, combination, collocation or Collocation()):
        print(
            "casadi-shock: compiling this problem's Functions in the background, once (a minute or"
            f" more); later runs load them ({background.VARIABLE}=off: never)",
            file=sys.stderr,
        )


def extract(args: argparse.Namespace) -> None:
    from casadi_shock.analysis.extraction import extract_inflow

    extraction = extract_inflow(
        load_problem(args.problem),
        args.filling_time,
        degree=args.degree,
        area_csv=args.area_csv,
        area_degree=args.area_degree,
    )
    if args.plot:
        from casadi_shock.figures import extraction_figure

        write(args.plot, lambda path: extraction_figure(path, extraction))
    print(json.dumps(extraction.summary(), indent=2) if args.json else extraction.describe())


def table1(args: argparse.Namespace) -> None:
    from casadi_shock.analysis.report import describe_bands, describe_table1, table1, table1_bands

    if args.bands:
        bands = table1_bands(args.problems)
        rows = [{**dataclasses.asdict(band), "inside": band.inside} for band in bands]
        print(json.dumps(rows, indent=2) if args.json else describe_bands(bands))
        return

    cells = table1(args.problems)
    if args.plot:
        from casadi_shock.figures import table1_figure

        write(args.plot, lambda path: table1_figure(path, cells))
    if args.json:
        print(json.dumps([dataclasses.asdict(cell) for cell in cells], indent=2))
    else:
        print(describe_table1(cells))


def table2(args: argparse.Namespace) -> None:
    from casadi_shock.analysis.report import describe_table2, table2

    rows = table2(args.problems)
    if args.json:
        print(json.dumps([dataclasses.asdict(row) for row in rows], indent=2))
    else:
        print(describe_table2(rows))


def sensitivity(args: argparse.Namespace) -> None:
    from casadi_shock.analysis.sensitivity import sensitivities

    found = sensitivities(load_problem(args.problem), wrt=args.wrt)
    if args.plot:
        from casadi_shock.figures import tornado_figure

        write(args.plot, lambda path: tornado_figure(path, found))
    print(json.dumps(found.summary(), indent=2) if args.json else found.describe())
    compile_later(args.problem)


def compare(args: argparse.Namespace) -> None:
    from casadi_shock.analysis.compare import compare, compare_report, describe_report

    if args.report == (args.problem is not None):
        raise ProblemError("compare: give a problem file or --report, not both")
    if args.report:
        found = compare_report(args.problems, args.canopy, args.exponent)
        if args.plot:
            from casadi_shock.figures import comparison_figure

            write(args.plot, lambda path: comparison_figure(path, found))
        summary = {case: comparison.summary() for case, comparison in found.items()}
        print(json.dumps(summary, indent=2) if args.json else describe_report(found))
        return
    if args.plot:
        raise ProblemError("compare: --plot draws the report's cases; use it with --report")
    comparison = compare(load_problem(args.problem), args.canopy, args.exponent)
    print(json.dumps(comparison.summary(), indent=2) if args.json else comparison.describe())
    compile_later(args.problem)


def fit(args: argparse.Namespace) -> None:
    from casadi_shock.analysis.fitting import fit_area
    from casadi_shock.problem.files import write_problem

    problem = load_problem(args.problem)
    result = fit_area(
        problem,
        trace_of(args, args.trace, problem),
        degree=args.degree,
        steady_end=not args.free_end,
        max_area=args.max_area,
        regularisation=args.regularisation,
        fit_inflow=args.fit_inflow or args.inflow_only,
        fit_area_polynomial=not args.inflow_only,
    )
    if args.plot:
        from casadi_shock.figures import fit_figure

        write(args.plot, lambda path: fit_figure(path, result))
    if args.write_problem:
        write(args.write_problem, lambda path: write_problem(result.problem, path))
    print(json.dumps(result.summary(), indent=2) if args.json else result.describe())


def calibrate(args: argparse.Namespace) -> None:
    from casadi_shock.analysis.calibration import calibrate

    hint = "--unknown {!r}: write KEY=LOW:HIGH, e.g. parachute.weight=0:20"
    pairs = [text.partition("=")[::2] for text in args.unknown]
    unknowns = once([(key, _bounds(spec, hint.format(f"{key}={spec}"))) for key, spec in pairs], "--unknown")
    origin = None
    if args.fit_origin is not None:
        hint = f"--fit-origin {args.fit_origin!r}: write LOW:HIGH, e.g. --fit-origin=-0.05:0.05"
        origin = _bounds(args.fit_origin, hint)
    problems = [load_problem(path) for path in args.problems]
    mass = {"load.weight", "load.mass"} & set(unknowns)
    if args.trace and args.acceleration_column and mass:
        raise ProblemError(
            f"--unknown {mass.pop()}: an accelerometer's trace becomes a force through the load's"
            " weight in the problem file, so it cannot measure it; give a load cell's force or"
            " [measured] values"
        )
    given = []
    for text in args.trace:
        number, _, path = text.partition("=")
        if not number.isdigit() or not 1 <= int(number) <= len(problems):
            raise ProblemError(f"--trace {text!r}: write N=CSV, N a test's place from 1 to {len(problems)}")
        given.append((int(number), path))
    traces = [None] * len(problems)
    for number, path in once(given, "--trace").items():
        traces[number - 1] = trace_of(args, path, problems[number - 1])
    found = calibrate(
        problems,
        unknowns,
        separate=tuple(args.separate),
        traces=traces,
        uncertainty=args.uncertainty,
        method=args.method,
        origin=origin,
    )
    print(json.dumps(found.summary(), indent=2) if args.json else found.describe())


def _bounds(spec: str, hint: str) -> tuple[float, float]:
    try:
        low, high = (float(v) for v in spec.split(":"))
    except ValueError:
        raise ProblemError(hint) from None
    return low, high


def once(pairs: list[tuple[str, object]], option: str) -> dict:
    """(key, value) pairs as a dict; ProblemError where a key is given twice."""
    out: dict = {}
    for key, value in pairs:
        if key in out:
            raise ProblemError(f"{option} {key} is given twice")
        out[key] = value
    return out


def grid(text: str) -> tuple[str, list[float]]:
    from casadi_shock.studies.runner import MOST_CASES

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
    if count == 1 and start != stop:
        raise ProblemError(f"--vary {text!r}: one value (COUNT 1) is START:START, not START:STOP")
    if not (math.isfinite(start) and math.isfinite(stop)):
        raise ProblemError(f"--vary {text!r}: START and STOP must be finite numbers")
    if count > MOST_CASES:  # before the values are made: 1e11 of them would fill the memory
        raise ProblemError(
            f"--vary {text!r}: {count:.3g} values are more than a batch takes ({MOST_CASES:.3g})"
        )
    return key, list(np.linspace(start, stop, count))


def batch_output(args: argparse.Namespace, table, plot, text: str) -> None:
    if args.csv:
        write(args.csv, table.write_csv)
    if args.plot:
        write(args.plot, plot)
    print(json.dumps(table.rows(), indent=2) if args.json else text)
    if not table.ok().any():  # said after the table, whose rows give each case's reason
        error = ProblemError if (table.status == "bad input").all() else SolverError
        raise error(f"none of the {len(table)} cases solved; the first: {table.status[0]}: {table.reason[0]}")


def sweep(args: argparse.Namespace) -> None:
    from casadi_shock.studies.runner import sweep

    vary = once([grid(text) for text in args.vary], "--vary")
    table = sweep(
        load_problem(args.problem), vary, client=args.scheduler, progress=False if args.quiet else None
    )
    text = "" if args.json else table.describe()
    batch_output(args, table, lambda path: figure("sweep_figure", path, table), text)
    compile_later(args.problem)


def monte_carlo(args: argparse.Namespace) -> None:
    from casadi_shock.studies.runner import monte_carlo

    vary = once([text.partition("=")[::2] for text in args.vary], "--vary")
    study = monte_carlo(
        load_problem(args.problem),
        vary,
        samples=args.samples,
        seed=args.seed,
        client=args.scheduler,
        progress=False if args.quiet else None,
    )
    text = "" if args.json else study.describe()
    batch_output(args, study.table, lambda path: figure("monte_carlo_figure", path, study), text)
    compile_later(args.problem)


def compile_solvers(args: argparse.Namespace) -> None:
    from casadi_shock.analysis.compiling import compile_solvers
    from casadi_shock.numerics.compiled import cache_folder

    if args.jobs is not None and args.jobs < 1:
        raise ProblemError(f"--jobs must be 1 or more, got {args.jobs}")
    problems = [load_problem(path) for path in args.problems]
    try:
        done = compile_solvers(problems, jobs=args.jobs)
    except CasadiShockError:  # a problem's solve failed: said as a solve says it
        raise
    except RuntimeError as error:  # no compiler or cache folder, or a compile failed
        raise ProblemError(f"compile: {error}") from None
    for key, seconds in done:
        _, name, variant = key.split("-")  # digest, the Function's name, its builder's arguments
        print(f"compiled {name:20s} ({variant[:6]}) {seconds:6.1f} s")
    print(f"{len(done)} Functions compiled into {cache_folder()} (the others were there)")


def figures(args: argparse.Namespace) -> None:
    from casadi_shock.figures import report_figures

    try:
        found = report_figures(args.out, args.problems)
    except OSError as error:
        raise ProblemError(f"--out {args.out}: cannot write ({error.strerror})") from None
    for path in found:
        print(path)


def figure(name: str, path: str, *what) -> object:
    """A figure of :mod:`casadi_shock.figures` written to ``path``, matplotlib imported only
    when one is asked for (it is 0.45 s of a cold command)."""
    from casadi_shock import figures

    return getattr(figures, name)(path, *what)


def write(path: str, writer: Callable[[str], object]) -> None:
    try:
        writer(path)
    except OSError as error:
        raise ProblemError(f"{path}: cannot write ({error.strerror})") from None


def trace_of(args: argparse.Namespace, path: str, problem) -> object:
    """A trace read with the command's column, unit, origin and window options."""
    origin = args.origin
    if origin not in (None, "snatch"):
        try:
            origin = float(origin)
        except ValueError:
            raise ProblemError(f"--origin {origin!r}: give a time in s or 'snatch'") from None
    window = None
    if args.window is not None:
        try:
            window = tuple(float(v) for v in args.window.split(":"))
        except ValueError:
            window = ()
        if len(window) != 2:
            raise ProblemError(f"--window {args.window!r}: write START:END in s")
    params = problem.parameters()
    return read_trace(
        path,
        args.time_column,
        args.force_column,
        acceleration=args.acceleration_column,
        weight=params.load_mass * params.gravity,
        origin=origin,
        window=window,
    )
