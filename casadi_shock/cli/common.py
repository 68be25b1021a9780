"""What the commands share: the problem a command names, its mesh, its files, and the compile
it starts after its output."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

from casadi_shock.errors import ProblemError, did_you_mean
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.problem.files import load_problem
from casadi_shock.problem.units import write_table


def problem_of(text: str) -> tuple[object, Path]:
    """The problem a command names (a file, or an installed example by name) and its file."""
    path = Path(text)
    if not path.exists():  # an installed example's name (importlib.resources: only then)
        from casadi_shock.problem.examples import example_names, example_path

        if text.removesuffix(".toml") not in example_names():
            hint = did_you_mean(text.removesuffix(".toml"), example_names())
            raise ProblemError(f"{text}: no such problem file, nor an installed example of that name{hint}")
        path = example_path(text)
    return load_problem(path), path


def collocation_of(args: argparse.Namespace) -> Collocation:
    """The mesh the options ask for."""
    return Collocation(inflation_intervals=args.intervals, degree=args.degree, scheme=args.scheme)


def compile_later(
    problem: Path,
    combination: int | None = None,
    collocation: Collocation | None = None,
    until: float | None = None,
) -> None:
    """After a command's output: compile in the background what it built and the cache lacks
    (:mod:`casadi_shock.cli.background`), saying so in one line where that starts."""
    from casadi_shock.cli import background

    if background.compile_later(problem, combination, collocation or Collocation(), until):
        print(f"casadi-shock: {background.STARTED}", file=sys.stderr)


def compile_problems_later(problems: list, collocation: Collocation | None = None) -> None:
    """:func:`compile_later` for problems in hand (:func:`.background.compile_problems_later`)."""
    from casadi_shock.cli import background

    if background.compile_problems_later(problems, collocation or Collocation()):
        print(f"casadi-shock: {background.STARTED}", file=sys.stderr)


def report_inputs(directory: str | None) -> dict:
    from casadi_shock.analysis.report import problems_directory
    from casadi_shock.physics.published import TABLE_I_CASES

    return {"problems": str(problems_directory(directory)), "cases": list(TABLE_I_CASES)}


def once(pairs: list[tuple[str, object]], option: str) -> dict:
    """(key, value) pairs as a dict; ProblemError where a key is given twice."""
    out: dict = {}
    for key, value in pairs:
        if key in out:
            raise ProblemError(f"{option} {key} is given twice")
        out[key] = value
    return out


def figure(name: str, path: str, *what) -> None:
    """A figure of :mod:`casadi_shock.figures` written to ``path``, matplotlib imported only
    when one is asked for (a cold command that draws nothing has no use for it)."""
    from casadi_shock import figures

    write(path, lambda target: getattr(figures, name)(target, *what))


def write(path: str, writer: Callable[[str], object]) -> None:
    try:
        writer(path)
    except OSError as error:
        raise ProblemError(f"{path}: cannot write ({error.strerror})") from None


def write_rows(path: str, rows: list[dict], columns, units: dict[str, str] | None = None) -> None:
    """Rows of dicts as CSV, the given columns, each number's unit in the header."""
    write_table(path, {name: [row[name] for row in rows] for name in columns}, units or {})


def inputs_of(problem, keys=(), **numbers) -> dict:
    """What a command solved, for its JSON document: the problem as its file holds it, and the
    unit of each of its numbers and of the inputs ``keys`` by dotted key (a polynomial's
    coefficients are dimensionless); ``numbers``, dimensionless, beside them."""
    from casadi_shock.problem.catalogue import input_unit
    from casadi_shock.problem.files import problem_dict

    data = problem_dict(problem)
    units = {}
    for key in (*data.get("ranges", {}), *keys):
        units[key] = input_unit(key, problem.units)
    for section, values in data.items():
        tables = values if section == "reefing" else [values] if isinstance(values, dict) else []
        for number, table in enumerate(tables, start=1):
            for name, value in table.items():
                key = f"reefing.{number}.{name}" if section == "reefing" else f"{section}.{name}"
                if (
                    section != "ranges"
                    and isinstance(value, (int, float, list))
                    and not isinstance(value, bool)
                ):
                    try:
                        units[key] = input_unit(key, problem.units)
                    except KeyError:  # a choice (the combination), not a quantity
                        units[key] = "1"
    return {"problem": data, **numbers, "units": {**units, **dict.fromkeys(numbers, "1")}}
