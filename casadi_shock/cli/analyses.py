"""The analyses' commands: inflow extraction, sensitivities, the handbook comparison, calibration
and area fitting; each calls the package and returns what to print."""

from __future__ import annotations

import argparse

import numpy as np

from casadi_shock.cli import common as c
from casadi_shock.cli.output import Reply
from casadi_shock.errors import ProblemError, did_you_mean
from casadi_shock.problem import units as unit_systems


def extract(args: argparse.Namespace) -> Reply:
    from casadi_shock.analysis.extraction import extract_inflow

    problem, _ = c.problem_of(args.problem)
    extraction = extract_inflow(
        problem, args.filling_time, degree=args.degree, area_csv=args.area_csv, area_degree=args.area_degree
    )
    if args.plot:
        c.figure("extraction_figure", args.plot, extraction)
    if args.csv:
        speed = unit_systems.unit("speed", extraction.units)
        columns = {
            "T": extraction.T,
            "velocity": extraction.velocity,
            "inflow_velocity": extraction.inflow_velocity,
            "inflow_ratio": extraction.inflow_ratio,
            "fit": extraction.inflow(extraction.T),
        }
        units = {"T": "1", "velocity": speed, "inflow_velocity": speed, "inflow_ratio": "1", "fit": "1"}
        c.write(args.csv, lambda path: c.write_table(path, columns, units))
    inputs = {**c.inputs_of(problem), "filling_time": args.filling_time, "area_csv": args.area_csv}
    return Reply(extraction.describe(), extraction.to_dict(), inputs=inputs)


def sensitivity(args: argparse.Namespace) -> Reply:
    from casadi_shock.analysis.sensitivity import sensitivities

    problem, path = c.problem_of(args.problem)
    wrt = None if args.wrt is None else [key for text in args.wrt for key in text.split(",") if key]
    if wrt == []:
        raise ProblemError("--wrt: name an input, e.g. --wrt deployment.velocity")
    if wrt is not None and args.coefficients:
        raise ProblemError(
            "sensitivity: --coefficients adds to every input; with --wrt name the coefficients"
        )
    collocation = c.collocation_of(args)
    found = sensitivities(problem, wrt=wrt, collocation=collocation, coefficients=args.coefficients)
    if args.result not in found.derivatives:
        hint = did_you_mean(args.result, found.derivatives)
        raise ProblemError(
            f"--result {args.result!r}: not a result{hint} (results: {', '.join(found.derivatives)})"
        )
    if args.plot:
        c.figure("tornado_figure", args.plot, found, args.result)
    if args.csv:
        rows = found.rows()
        c.write(args.csv, lambda target: c.write_rows(target, rows, list(rows[0])))
    return Reply(
        found.describe,
        found.to_dict,
        then=lambda: c.compile_later(path, None, collocation),
        inputs=lambda: c.inputs_of(problem),
    )


def compare(args: argparse.Namespace) -> Reply:
    from casadi_shock.analysis.compare import compare, compare_report, describe_report

    if args.report == (args.problem is not None):
        raise ProblemError("compare: give a problem file or --report, not both")
    if args.report:
        found = compare_report(args.problems, args.canopy, args.exponent)
        if args.plot:
            c.figure("comparison_figure", args.plot, found)
        inputs = c.report_inputs(args.problems)
        text = describe_report(found)
    else:
        if args.plot:
            raise ProblemError("compare: --plot draws the report's cases; use it with --report")
        problem, path = c.problem_of(args.problem)
        found = {args.problem: compare(problem, args.canopy, args.exponent)}
        inputs = c.inputs_of(problem)
        text = found[args.problem].describe()
    if args.csv:
        rows = [
            {"case": case, "measured_max_force": comparison.measured_max_force, **method.__dict__}
            for case, comparison in found.items()
            for method in comparison.methods
        ]
        units = next(iter(found.values())).to_dict()["units"]
        c.write(args.csv, lambda target: c.write_rows(target, rows, list(rows[0]), units))
    if args.report:
        first = next(iter(found.values())).to_dict()
        body = {
            "cases": {case: comparison.to_dict() for case, comparison in found.items()},
            "units": first["units"],
        }
        return Reply(text, body, inputs=inputs)
    return Reply(text, found[args.problem].to_dict(), then=lambda: c.compile_later(path), inputs=inputs)


def calibrate(args: argparse.Namespace) -> Reply:
    from casadi_shock.analysis.calibration import calibrate

    hint = "--unknown {!r}: write KEY=LOW:HIGH, e.g. parachute.weight=0:20"
    pairs = [text.partition("=")[::2] for text in args.unknown]
    unknowns = c.once(
        [(key, _bounds(spec, hint.format(f"{key}={spec}"))) for key, spec in pairs], "--unknown"
    )
    origin = None
    if args.fit_origin is not None:
        hint = f"--fit-origin {args.fit_origin!r}: write LOW:HIGH, e.g. --fit-origin=-0.05:0.05"
        origin = _bounds(args.fit_origin, hint)
    problems = [c.problem_of(text)[0] for text in args.problems]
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
    paths = c.once(given, "--trace")
    own = {"window": _per_trace(args.trace_window, "--trace-window", paths), "origin": {}}
    own["origin"] = _per_trace(args.trace_origin, "--trace-origin", paths)
    for number, path in paths.items():
        changed = {name: values[number] for name, values in own.items() if number in values}
        traces[number - 1] = trace_of(
            argparse.Namespace(**{**vars(args), **changed}), path, problems[number - 1]
        )
    found = calibrate(
        problems,
        unknowns,
        separate=tuple(args.separate),
        traces=traces,
        uncertainty=args.uncertainty,
        method=args.method,
        origin=origin,
    )
    if args.plot:
        c.figure("calibration_figure", args.plot, found)
    if args.csv:
        rows = found.to_dict()["residuals"]
        c.write(args.csv, lambda target: c.write_rows(target, rows, list(rows[0])))
    inputs = {
        "problems": [c.inputs_of(problem) for problem in problems],
        "unknowns": {key: list(bounds) for key, bounds in unknowns.items()},
        "separate": list(args.separate),
        "traces": {number: path for number, path in given},
        "uncertainty": args.uncertainty,
    }
    # the tests' solves, a traced one's run on to its trace's end too
    cases = [*problems, *(p.with_until(float(t.time[-1])) for p, t in zip(problems, traces) if t is not None)]
    then = lambda: c.compile_problems_later(cases)  # noqa: E731
    return Reply(found.describe(), found.to_dict(), then=then, inputs=inputs)


def _per_trace(given: list[str], option: str, paths: dict[int, str]) -> dict[int, str]:
    """A repeated option's value for each trace, by its test's number (N=VALUE)."""
    pairs = []
    for text in given:
        number, _, value = text.partition("=")
        if not number.isdigit() or int(number) not in paths:
            raise ProblemError(
                f"{option} {text!r}: write N=VALUE, N a test given a --trace ({sorted(paths)})"
            )
        pairs.append((int(number), value))
    return c.once(pairs, option)


def optimise(args: argparse.Namespace) -> Reply:
    from casadi_shock.analysis.design import optimise
    from casadi_shock.problem.files import write_problem

    problem, path = c.problem_of(args.problem)
    hint = "--choose {!r}: write KEY=LOW:HIGH, e.g. parachute.diameter=40:90"
    pairs = [text.partition("=")[::2] for text in args.choose]
    choose = c.once([(key, _bounds(spec, hint.format(f"{key}={spec}"))) for key, spec in pairs], "--choose")
    hint = "--subject-to {!r}: write RESULT=LOW:HIGH, either side empty, e.g. descent_speed=:25"
    pairs = [text.partition("=")[::2] for text in args.subject_to]
    limits = c.once(
        [(name, _limit(spec, hint.format(f"{name}={spec}"))) for name, spec in pairs], "--subject-to"
    )
    design = optimise(problem, choose, minimise=args.minimise, maximise=args.maximise, subject_to=limits)
    if args.plot:
        c.figure("design_figure", args.plot, design)
    if args.write_problem:
        c.write(args.write_problem, lambda target: write_problem(design.problem, target))
    inputs = {**c.inputs_of(problem), "choose": args.choose, "subject_to": args.subject_to}
    return Reply(design.describe(), design.to_dict(), inputs=inputs)


def _limit(spec: str, hint: str) -> tuple[float | None, float | None]:
    """LOW:HIGH with either side empty (None)."""
    low, colon, high = spec.partition(":")
    if not colon:
        raise ProblemError(hint)
    try:
        return tuple(float(v) if v.strip() else None for v in (low, high))
    except ValueError:
        raise ProblemError(hint) from None


def _bounds(spec: str, hint: str) -> tuple[float, float]:
    try:
        low, high = (float(v) for v in spec.split(":"))
    except ValueError:
        raise ProblemError(hint) from None
    return low, high


def fit(args: argparse.Namespace) -> Reply:
    from casadi_shock.analysis.fitting import FitOptions, fit_area
    from casadi_shock.problem.files import write_problem

    problem, path = c.problem_of(args.problem)
    trace = trace_of(args, args.trace, problem)
    result = fit_area(
        problem,
        trace,
        degree=args.degree,
        steady_end=not args.free_end,
        max_area=args.max_area,
        regularisation=args.regularisation,
        fit_inflow=args.fit_inflow or args.inflow_only,
        fit_area_polynomial=not args.inflow_only,
        fit_origin=args.origin == "snatch" if args.fit_origin is None else args.fit_origin,
    )
    if args.plot:
        c.figure("fit_figure", args.plot, result)
    if args.write_problem:
        c.write(args.write_problem, lambda path: write_problem(result.problem, path))
    if args.csv:
        fitted = np.full(len(result.trace.time), np.nan)
        fitted[result.used] = result.trace.force[result.used] + result.residuals
        columns = {
            "time": result.trace.time,
            "force": result.trace.force,
            "fitted_force": fitted,
            "residual": fitted - result.trace.force,
            "used": result.used.astype(bool),
        }
        force = result.solution.unit("max_force")
        units = {"time": "s", "force": force, "fitted_force": force, "residual": force}
        c.write(args.csv, lambda path: c.write_table(path, columns, units))
    inputs = {**c.inputs_of(problem), "trace": args.trace, "degree": args.degree}
    # the solves of the fit's starts and checks: the file's opening, run on to the trace's end
    until = float(trace.time[-1])
    then = lambda: c.compile_later(path, None, FitOptions().collocation, until)  # noqa: E731
    return Reply(result.describe(), result.to_dict(), then=then, inputs=inputs)


def trace_of(args: argparse.Namespace, path: str, problem) -> object:
    """A trace read with the command's column, unit, origin and window options."""
    from casadi_shock.problem.measurements import read_trace  # here: only a fit or calibration reads one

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
    axes = None if args.acceleration_column is None else tuple(args.acceleration_column.split(","))
    if axes is not None and len(axes) not in (1, 3):
        raise ProblemError(
            f"--acceleration-column {args.acceleration_column!r}: give one column, or three axes"
        )
    delimiter = "\t" if args.delimiter in ("tab", "\\t") else args.delimiter
    return read_trace(
        path,
        args.time_column,
        args.force_column,
        acceleration=axes[0] if axes is not None and len(axes) == 1 else axes,
        acceleration_unit=args.acceleration_unit,
        weight=params.load_mass * params.gravity,
        origin=origin,
        window=window,
        delimiter=delimiter,
        encoding=args.encoding,
        cfc=args.cfc,
    )
