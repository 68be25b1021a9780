"""Problem files: TOML read with :mod:`tomllib` (every key checked), written with ``tomli-w``."""

from __future__ import annotations

import dataclasses
import os
import tomllib
from pathlib import Path
from typing import Any

from casadi_shock.errors import ProblemError, did_you_mean
from casadi_shock.problem.problem import SECTION_KINDS, Problem
from casadi_shock.problem.sections import Reefing

#: The sections of a problem file, each the class of a Problem's field of that name.
SECTIONS = SECTION_KINDS
REQUIRED_SECTIONS = ("parachute", "load", "deployment", "inflation")
TOP_LEVEL = ("name", "units")


def load_problem(path: str | Path) -> Problem:
    """Read and check a problem file.

    Raises
    ------
    ProblemError
        The file cannot be read, is not TOML, or holds a bad key or value; the message starts
        with the file's name.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise ProblemError(f"{path}: cannot read the problem file ({error.strerror})") from None
    except UnicodeDecodeError as error:
        raise ProblemError(f"{path}: not UTF-8 text (byte {error.start})") from None
    try:
        data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, ValueError) as error:  # ValueError: an integer of 4300+ digits
        raise ProblemError(f"{path}: not valid TOML: {error}") from None
    try:
        return problem_from_dict(data)
    except ProblemError as error:
        raise ProblemError(f"{path}: {error}") from None


def as_problem(problem: Problem | str | os.PathLike) -> Problem:
    """A Problem as given, or read from the problem file at a path; TypeError for anything else."""
    if isinstance(problem, Problem):
        return problem
    if isinstance(problem, (str, os.PathLike)):
        return load_problem(problem)
    raise TypeError(f"expected a Problem or the path of a problem file, got {type(problem).__name__}")


def problem_from_dict(data: dict[str, Any]) -> Problem:
    """A problem from the nested dict of a parsed problem file."""
    for key, value in data.items():
        if key in SECTIONS:
            if not isinstance(value, dict):
                raise ProblemError(f"{key} must be a table ([{key}]), got {value!r}")
        elif key not in (*TOP_LEVEL, "reefing", "ranges"):
            known = (*TOP_LEVEL, *SECTIONS, "reefing", "ranges")
            raise ProblemError(f"unknown key {key!r}{did_you_mean(key, known)}")
    for name, cls in SECTIONS.items():
        known = {f.name for f in dataclasses.fields(cls)}
        for key in data.get(name, {}):
            if key not in known:
                hint = did_you_mean(f"{name}.{key}", (f"{name}.{k}" for k in known))
                raise ProblemError(f"unknown key {name}.{key}{hint}")
    for name in REQUIRED_SECTIONS:
        if name not in data:
            raise ProblemError(f"missing section [{name}]")
    sections = {name: _section(name, cls, data.get(name, {})) for name, cls in SECTIONS.items()}
    top = {key: data[key] for key in TOP_LEVEL if key in data}
    return Problem(
        **sections, **top, reefing=_reefing(data.get("reefing", [])), ranges=_ranges(data.get("ranges", {}))
    )


def _ranges(table: Any) -> tuple[tuple[str, float, float], ...]:
    """``[ranges]``: "dotted.key" = [low, high] for each input the record does not give."""
    if not isinstance(table, dict):
        raise ProblemError('ranges must be a table ([ranges]) of "key" = [low, high]')
    out = []
    for key, bounds in table.items():
        if not (isinstance(bounds, list) and len(bounds) == 2):
            raise ProblemError(f"ranges.{key} must be [low, high], got {bounds!r}")
        out.append((key, bounds[0], bounds[1]))
    return tuple(out)


#: The keys of a ``[[reefing]]`` table.
REEFING_KEYS = tuple(f.name for f in dataclasses.fields(Reefing) if f.name != "number")


def _reefing(tables: Any) -> tuple[Reefing, ...]:
    """The ``[[reefing]]`` tables, one per line in the order they are cut."""
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise ProblemError("reefing must be a list of tables ([[reefing]])")
    lines = []
    for number, table in enumerate(tables, start=1):
        for key in table:
            if key not in REEFING_KEYS:
                hint = did_you_mean(
                    f"reefing.{number}.{key}", (f"reefing.{number}.{k}" for k in REEFING_KEYS)
                )
                raise ProblemError(f"unknown key reefing.{number}.{key}{hint}")
        for key in ("line_length", "area_ratio", "cutter_time"):
            if key not in table:
                raise ProblemError(f"missing key reefing.{number}.{key}")
        lines.append(Reefing(**table, number=number))
    return tuple(lines)


def _section(name: str, cls: type, values: dict[str, Any]) -> Any:
    for f in dataclasses.fields(cls):
        key = f.name
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        if required and key not in values:
            raise ProblemError(f"missing key {name}.{key}")
    return cls(**values)


def _fields(line: Reefing) -> dict[str, Any]:
    return {key: getattr(line, key) for key in REEFING_KEYS}


def problem_dict(problem: Problem) -> dict:
    """A problem as the nested dict of its problem file (what :func:`write_problem` writes and
    :func:`problem_from_dict` reads)."""
    if not isinstance(problem, Problem):
        raise TypeError(f"expected a Problem, got {type(problem).__name__}")
    data: dict = {"name": problem.name, "units": problem.units}
    for section in SECTIONS:
        values = {
            k: v
            for k, v in dataclasses.asdict(getattr(problem, section)).items()
            if v is not None and not (k == "tethered" and v is False)
        }
        values = {k: list(v) if isinstance(v, tuple) else v for k, v in values.items()}
        if values:
            data[section] = values
    if problem.ranges:
        data["ranges"] = {key: [low, high] for key, low, high in problem.ranges}
    if problem.reefing:
        data["reefing"] = [
            {k: list(v) if isinstance(v, tuple) else v for k, v in _fields(line).items() if v is not None}
            for line in problem.reefing
        ]
    return data


def write_problem(problem: Problem, path: str | Path) -> None:
    """Write a problem as a problem file (TOML) that :func:`load_problem` reads."""
    import tomli_w

    Path(path).write_text(tomli_w.dumps(problem_dict(problem)), encoding="utf-8")
