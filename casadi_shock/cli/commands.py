"""The commands: each calls the package and returns what to print
(:class:`~casadi_shock.cli.output.Reply`); the analyses' are in :mod:`.analyses`."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from casadi_shock.cli.common import (
    collocation_of,
    compile_later,
    figure,
    inputs_of,
    once,
    problem_of,
    report_inputs,
    write,
    write_rows,
)
from casadi_shock.cli.output import Reply
from casadi_shock.errors import CasadiShockError, ProblemError, SolverError
from casadi_shock.problem.files import load_problem


def solve(args: argparse.Namespace) -> Reply:
    from casadi_shock.solver.single import solve

    problem, path = problem_of(args.problem)
    if args.combination is not None:
        problem = problem.with_combination(args.combination)
    collocation = collocation_of(args)
    trace, until = None, args.until
    if args.trace is not None:
        from casadi_shock.cli.analyses import trace_of

        trace = trace_of(args, args.trace, problem)
        if until is None and trace.time[-1] > solve(problem, collocation).filling_time:
            until = float(trace.time[-1])  # the model beside the whole record
    solution = solve(problem, collocation, verbose=args.verbose, until=until)
    if args.csv:
        write(args.csv, solution.write_csv)
    if args.plot:
        figure("plot_solution", args.plot, solution, trace)
    text, body = solution.describe(), solution.to_dict()
    if trace is not None:
        peak = float(np.max(trace.force))
        at = float(trace.time[int(np.argmax(trace.force))])
        deviation = 100 * (solution.max_force / peak - 1)
        text += (
            f"\nrecord: {len(trace.time)} samples to {trace.time[-1]:.4g} s, peak {peak:.6g}"
            f" {solution.unit('max_force')} at {at:.4g} s (calculated F_max {deviation:+.1f}%)"
        )
        body["record"] = {"samples": len(trace.time), "end": float(trace.time[-1]), "max_force": peak}
        body["record"]["time_of_max_force"] = at
        body["units"].update({"record.end": "s", "record.max_force": solution.unit("max_force")})
        body["units"]["record.time_of_max_force"] = "s"
    return Reply(
        text,
        body,
        then=lambda: compile_later(path, args.combination, collocation, until),
        inputs=lambda: inputs_of(problem),  # made for --json only
    )


def keys(args: argparse.Namespace) -> Reply:
    from casadi_shock.problem import catalogue

    problem = problem_of(args.problem)[0] if args.problem else None
    if problem is not None and args.units not in (None, problem.units):
        raise ProblemError(f"--units {args.units}: {args.problem} is a problem in {problem.units} units")
    system = args.units or (problem.units if problem is not None else None)
    rows = catalogue.rows(system)
    if problem is not None:
        for row in rows:
            row["value"] = catalogue.given(problem, row["key"])
    columns = ("key", "unit", "default", "values", *(("value",) if problem is not None else ()), "meaning")
    if args.csv:
        write(args.csv, lambda path: write_rows(path, rows, columns))
    widths = {name: max(len(name), *(len(row[name]) for row in rows)) for name in columns[:-1]}
    lines = ["  ".join(f"{name:{widths.get(name, 0)}s}" for name in columns)]
    lines += ["  ".join(f"{row[name]:{widths.get(name, 0)}s}" for name in columns) for row in rows]
    lines.append("[[reefing]] keys are given per line, in a table of their own: reefing.N.<name> as inputs")
    inputs = None if problem is None else (lambda: inputs_of(problem))
    return Reply("\n".join(lines), {"keys": rows, "unit_system": system, "units": {}}, inputs=inputs)


def init(args: argparse.Namespace) -> Reply:
    from casadi_shock.problem.template import template

    path = Path(args.file)
    if path.exists() and not args.force:
        raise ProblemError(f"{path}: the file exists; give --force to overwrite it")
    write(str(path), lambda name: Path(name).write_text(template(args.units), encoding="utf-8"))
    load_problem(path)  # the template is a valid problem
    article = "an imperial" if args.units == "imperial" else "an SI"
    text = f"wrote {path}: {article} problem file; edit it, then: casadi-shock solve {path}"
    return Reply(text, {"written": str(path), "unit_system": args.units, "units": {}}, inputs=None)


def examples(args: argparse.Namespace) -> Reply:
    import tomllib

    from casadi_shock.problem.examples import example_names, example_path, examples_folder

    found = []
    for name in example_names():
        path = example_path(name)
        title = tomllib.loads(path.read_text(encoding="utf-8")).get("name", "")
        found.append({"name": name, "title": title, "path": str(path)})
    if args.names:
        text = "\n".join(entry["name"] for entry in found)
    else:
        width = max(len(entry["name"]) for entry in found)
        text = "\n".join(f"{entry['name']:{width}s}  {entry['title']}" for entry in found)
        text += f"\n(in {examples_folder()}; solve one by name: casadi-shock solve {found[0]['name']})"
    return Reply(text, {"examples": found, "folder": str(examples_folder()), "units": {}}, inputs=None)


def table1(args: argparse.Namespace) -> Reply:
    from casadi_shock.analysis.report import UNITS, describe_bands, describe_table1, table1, table1_bands
    from casadi_shock.analysis.report import table1_summary as summary_of

    inputs = report_inputs(args.problems)
    if args.bands:
        bands = table1_bands(args.problems)
        rows = [{**_fields(band), "inside": band.inside} for band in bands]
        if args.csv:
            write(args.csv, lambda path: write_rows(path, rows, list(rows[0]), UNITS))
        return Reply(describe_bands(bands), {"bands": rows, "units": UNITS}, inputs=inputs)
    cells = table1(args.problems)
    if args.plot:
        figure("table1_figure", args.plot, cells)
    rows = [_fields(cell) for cell in cells]
    if args.csv:
        write(args.csv, lambda path: write_rows(path, rows, list(rows[0]), UNITS))
    body = {"cells": rows, "summary": summary_of(cells), "units": UNITS}
    return Reply(describe_table1(cells), body, inputs=inputs)


def table2(args: argparse.Namespace) -> Reply:
    from casadi_shock.analysis.report import UNITS, describe_table2, table2

    rows = table2(args.problems)
    found = [_fields(row) for row in rows]
    if args.csv:
        columns = [name for name in found[0] if name != "extracted_inflow"]
        write(args.csv, lambda path: write_rows(path, found, columns, UNITS))
    return Reply(describe_table2(rows), {"rows": found, "units": UNITS}, inputs=report_inputs(args.problems))


def _fields(row) -> dict:
    import dataclasses

    return {key: list(v) if isinstance(v, tuple) else v for key, v in dataclasses.asdict(row).items()}


def sweep(args: argparse.Namespace) -> Reply:
    from casadi_shock.studies.runner import sweep

    problem, path = problem_of(args.problem)
    vary = once([grid(text) for text in args.vary], "--vary")
    collocation = collocation_of(args)
    progress = False if args.quiet else None
    table = sweep(problem, vary, client=args.scheduler, progress=progress, collocation=collocation)
    inputs = {**inputs_of(problem, vary), "vary": {key: list(map(float, v)) for key, v in vary.items()}}
    made = (table.to_dict, table.describe)
    return _study(args, table, made, "sweep_figure", table, (path, collocation), inputs)


def monte_carlo(args: argparse.Namespace) -> Reply:
    from casadi_shock.studies.runner import monte_carlo

    problem, path = problem_of(args.problem)
    vary = once([text.partition("=")[::2] for text in args.vary], "--vary")
    collocation = collocation_of(args)
    study = monte_carlo(
        problem,
        vary,
        samples=args.samples,
        seed=args.seed,
        client=args.scheduler,
        progress=False if args.quiet else None,
        collocation=collocation,
    )
    inputs = {**inputs_of(problem, vary, samples=args.samples, seed=args.seed), "vary": vary}
    made = (study.to_dict, study.describe)
    return _study(args, study.table, made, "monte_carlo_figure", study, (path, collocation), inputs)


def _study(args, table, made: tuple, plot: str, shown, compiled: tuple, inputs: dict) -> Reply:
    """A study's reply: ``made`` the functions that make its document and text, its files
    written, the error where no case solved, and the compile of ``compiled`` (path, mesh) after it."""
    if args.csv:
        write(args.csv, table.write_csv)
    if args.plot:
        figure(plot, args.plot, shown)
    error = None
    if not table.ok().any():  # said after the table, whose rows give each case's reason
        kind = ProblemError if (table.status == "bad input").all() else SolverError
        error = kind(
            f"none of the {len(table)} cases solved; the first: {table.status[0]}: {table.reason[0]}"
        )
    body, text = made
    path, collocation = compiled
    return Reply(text, body, then=lambda: compile_later(path, None, collocation), error=error, inputs=inputs)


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


def compile_solvers(args: argparse.Namespace) -> Reply:
    from casadi_shock.analysis.compiling import compile_solvers
    from casadi_shock.numerics.compiled import cache_folder

    if args.jobs is not None and args.jobs < 1:
        raise ProblemError(f"--jobs must be 1 or more, got {args.jobs}")
    problems = [problem_of(text)[0] for text in args.problems]
    try:
        done = compile_solvers(problems, collocation_of(args), jobs=args.jobs)
    except CasadiShockError:  # a problem's solve failed: said as a solve says it
        raise
    except RuntimeError as error:  # no compiler or cache folder, or a compile failed
        raise ProblemError(f"compile: {error}") from None
    lines = []
    for key, seconds in done:
        _, name, variant = key.split("-")  # digest, the Function's name, its builder's arguments
        lines.append(f"compiled {name:20s} ({variant[:6]}) {seconds:6.1f} s")
    lines.append(f"{len(done)} Functions compiled into {cache_folder()} (the others were there)")
    body = {
        "compiled": [{"function": key, "seconds": seconds} for key, seconds in done],
        "folder": str(cache_folder()),
        "units": {"seconds": "s"},
    }
    return Reply("\n".join(lines), body, inputs=[inputs_of(problem) for problem in problems])


def figures(args: argparse.Namespace) -> Reply:
    from casadi_shock.figures import report_figures

    try:
        found = report_figures(args.out, args.problems)
    except OSError as error:
        raise ProblemError(f"--out {args.out}: cannot write ({error.strerror})") from None
    paths = [str(path) for path in found]
    return Reply("\n".join(paths), {"figures": paths, "units": {}}, inputs=report_inputs(args.problems))
