"""Dotted problem-file keys: the one mapping from a problem's inputs to the model's parameters.

Reading a key's value, changing it, converting it to the model's units and differentiating that
conversion all go through :data:`SCALAR_INPUTS` and :func:`~casadi_shock.problem.conversion.converted`.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import TYPE_CHECKING

import numpy as np

from casadi_shock.errors import ProblemError, did_you_mean
from casadi_shock.physics.parameters import SCALARS, coefficient_index, vector_size
from casadi_shock.problem import units
from casadi_shock.problem.conversion import converted, kind_of
from casadi_shock.problem.sections import Deployment, Inflation, Load, ModelConstants, Parachute, Reefing

if TYPE_CHECKING:
    from casadi_shock.problem.problem import Problem

#: Each scalar input, by dotted key, and the Parameters field it sets; ``{mass}`` and ``{air}`` are
#: put in by :func:`_words`.
SCALAR_INPUTS = (
    ("load.{mass}", "load_mass"),
    ("load.drag_area", "load_drag_area"),
    ("parachute.diameter", "diameter"),
    ("parachute.line_length", "line_length"),
    ("parachute.{mass}", "parachute_mass"),
    ("parachute.suspension_{mass}", "suspension_mass"),
    ("deployment.velocity", "velocity"),
    ("deployment.angle", "angle"),
    ("deployment.{air}", "density"),
    ("model.drag_coefficient", "drag_coefficient"),
    ("model.steady_area_ratio", "steady_area_ratio"),
    ("model.initial_drag_fraction", "initial_drag_fraction"),
    ("model.drag_only_until", "drag_only_until"),
)
#: The sections whose fields are numbers named by dotted keys, and their fields.
NUMBER_SECTIONS = {
    section: frozenset(f.name for f in dataclasses.fields(cls) if f.name != "tethered")
    for section, cls in (
        ("parachute", Parachute),
        ("load", Load),
        ("deployment", Deployment),
        ("model", ModelConstants),
    )
}


def scalar_inputs(problem: Problem) -> dict[str, str]:
    """The problem's scalar inputs, dotted key -> Parameters field."""
    return dict(_scalar_inputs(*_words(problem)))


def _words(problem: Problem) -> tuple[str, str]:
    """What ``{mass}`` and ``{air}`` of :data:`SCALAR_INPUTS` are in a problem: "weight" or
    "mass" by its units, "altitude" or "density", whichever it gives."""
    air = "altitude" if problem.deployment.altitude is not None else "density"
    return units.mass_word(problem.units), air


@functools.lru_cache(maxsize=None)
def _scalar_inputs(mass: str, air: str) -> tuple[tuple[str, str], ...]:
    """:data:`SCALAR_INPUTS` with ``{mass}`` and ``{air}`` put in, once per kind of problem."""
    return tuple((key.format(mass=mass, air=air), name) for key, name in SCALAR_INPUTS)


#: The inputs that take another's value where they are not set: L_s is D_o.
DEFAULTS_TO = {"parachute.line_length": "parachute.diameter"}


def following(problem: Problem, key: str) -> list[str]:
    """The inputs of a problem that are not set and take this one's value (:data:`DEFAULTS_TO`)."""
    return [
        unset
        for unset, source in DEFAULTS_TO.items()
        if source == key and getattr(getattr(problem, unset.split(".")[0]), unset.split(".")[1]) is None
    ]


#: The scalar keys of a reefing line, ``reefing.N.<name>`` (N from 1, in cutting order).
REEFING_SCALARS = ("line_length", "area_ratio", "cutter_time")


def input_keys(problem: Problem) -> list[str]:
    """Every scalar input of a problem and every coefficient of its polynomials, by dotted key
    (a reefed problem's lines too: ``reefing.N.cutter_time``, ``reefing.N.area.K``, ...)."""
    return list(_input_keys(*_kind_of_problem(problem)))


def input_key_set(problem: Problem) -> frozenset[str]:
    """:func:`input_keys` as a set, made once for a kind of problem."""
    return _input_key_set(*_kind_of_problem(problem))


def _kind_of_problem(problem: Problem) -> tuple:
    """What a problem's input keys depend on: its words, polynomial lengths and reefing lines."""
    lengths = tuple(len(c) for c in problem.inflation.polynomials())
    lines = tuple((len(line.area or ()), len(line.inflow or ())) for line in problem.reefing)
    return (*_words(problem), lengths, lines)


@functools.lru_cache(maxsize=256)
def _input_key_set(mass: str, air: str, lengths: tuple[int, int], lines: tuple[tuple[int, int], ...]):
    return frozenset(_input_keys(mass, air, lengths, lines))


@functools.lru_cache(maxsize=256)
def _input_keys(mass: str, air: str, lengths: tuple[int, int], lines: tuple[tuple[int, int], ...]) -> tuple:
    """:func:`input_keys` of a kind of problem (:func:`_kind_of_problem`), made once."""
    keys = [key for key, _ in _scalar_inputs(mass, air)]
    keys += [f"inflation.area.{k}" for k in range(lengths[0])]
    keys += [f"inflation.inflow.{k}" for k in range(lengths[1])]
    for number, line in enumerate(lines, start=1):
        keys += [f"reefing.{number}.{name}" for name in REEFING_SCALARS]
        for which, length in zip(("area", "inflow"), line):
            keys += [f"reefing.{number}.{which}.{k}" for k in range(length)]
    return tuple(keys)


def _reefing_key(problem: Problem, key: str) -> tuple[int, str, int | None]:
    """A ``reefing.N.name[.K]`` key's line (from 0), name and coefficient; ProblemError if unknown."""
    _, number, rest = key.split(".", 2) if key.count(".") >= 2 else (None, "", "")
    name, _, index = rest.partition(".")
    lines = len(problem.reefing)
    if not number.isdigit() or not 1 <= int(number) <= lines:
        raise ProblemError(f"unknown input {key!r} (the problem has {lines} reefing lines)")
    if name in REEFING_SCALARS and not index:
        return int(number) - 1, name, None
    if name in ("area", "inflow") and index.isdigit():
        coefficients = getattr(problem.reefing[int(number) - 1], name) or ()
        if int(index) < len(coefficients):
            return int(number) - 1, name, int(index)
        raise ProblemError(f"{key}: no such coefficient (the polynomial has {len(coefficients)})")
    raise ProblemError(f"unknown input {key!r}")


def scalar_values(problem: Problem) -> dict[str, float]:
    """Every scalar input of a problem in the model's units, by the Parameters field it sets."""
    out = {}
    for key, section, name, field, kind in _plan(*_words(problem)):
        value = given(problem, key, section, name)
        out[field] = value if kind == "same" else converted(problem, key, value)[0]
    return out


@functools.lru_cache(maxsize=None)
def _plan(mass: str, air: str) -> tuple[tuple[str, str, str, str, str], ...]:
    """(key, section, name, Parameters field, kind) of each scalar input of a kind of problem."""
    return tuple((key, *key.split("."), field, kind_of(key)) for key, field in _scalar_inputs(mass, air))


def parameter_derivative(problem: Problem, key: str, n_coefficients: int) -> tuple[float, np.ndarray]:
    """An input's value and dp/dx, the parameter vector's derivative by it (a defaulted line length
    moves with the diameter)."""
    values, dp = parameter_derivatives(problem, [key], n_coefficients)
    return values[0], dp[:, 0]


def parameter_derivatives(
    problem: Problem, keys: list[str], n_coefficients: int
) -> tuple[list[float], np.ndarray]:
    """:func:`parameter_derivative` of several inputs: their values and the matrix whose
    columns are their dp/dx."""
    structure = problem.structure()
    dp = np.zeros((vector_size(n_coefficients) if structure is None else structure.size, len(keys)))
    fields = scalar_inputs(problem)
    values = []
    for column, key in zip(dp.T, keys):
        value = problem.value(key)
        values.append(value)
        if key.startswith("reefing."):
            line, name, index = _reefing_key(problem, key)
            column[structure.line_index(line, name, index or 0)] = 1.0
            continue
        row = vector_index(problem, key, n_coefficients)
        if key not in fields:  # a polynomial's coefficient, as given
            column[row] = 1.0
            continue
        column[row] = converted(problem, key, value, derivative=True)[1]
        for follower in following(problem, key):
            column[SCALARS.index(fields[follower])] = 1.0
    return values, dp


def vector_index(problem: Problem, key: str, n_coefficients: int) -> int:
    """Where the input a dotted key names lies in the parameter vector (polynomials of
    ``n_coefficients`` terms); ProblemError for any other key (a reefing line's lie in the
    staged vector) or a coefficient the polynomial lacks."""
    section, name = split(key)
    if section == "inflation":
        value(problem, key)  # a coefficient the polynomial has
        which, _, index = name.partition(".")
        return coefficient_index(which, int(index), n_coefficients)
    fields = scalar_inputs(problem)
    if key not in fields:
        raise ProblemError(f"unknown input {key!r}")
    return SCALARS.index(fields[key])


def split(key: str) -> tuple[str, str]:
    """A dotted key's section and name within it; ProblemError for an unknown key."""
    section, _, name = key.partition(".")
    if section == "inflation" and name.partition(".")[0] in ("area", "inflow"):
        return section, name
    if name not in NUMBER_SECTIONS.get(section, ()):
        known = (f"{s}.{n}" for s, names in NUMBER_SECTIONS.items() for n in names)
        raise ProblemError(f"unknown input {key!r}{did_you_mean(key, known)}")
    return section, name


def value(problem: Problem, key: str) -> float:
    """The input named by a dotted key; an unset weight or mass is 0, an unset line length D_o."""
    if not isinstance(key, str):
        raise ProblemError(f"an input is named by a dotted key such as 'deployment.velocity', got {key!r}")
    if key.startswith("reefing."):
        line, name, index = _reefing_key(problem, key)
        found = getattr(problem.reefing[line], name)
        return float(found if index is None else found[index])
    section, name = split(key)
    if section == "inflation":
        which, _, index = name.partition(".")
        coefficients = problem.inflation.polynomials()[which == "inflow"]
        if not index.isdigit() or int(index) >= len(coefficients):
            raise ProblemError(f"{key}: no such coefficient (the polynomial has {len(coefficients)})")
        return float(coefficients[int(index)])
    word = units.mass_word(problem.units)
    if name.endswith(("weight", "mass")) and not name.endswith(word):  # the other system's word
        given_as = {"mass": "masses", "weight": "weights"}[word]
        raise ProblemError(
            f"unknown input {key!r}: a problem with units = {problem.units!r} gives {given_as}"
        )
    return given(problem, key, section, name)


def given(problem: Problem, key: str, section: str, name: str) -> float:
    """A scalar input known to exist (:func:`value` checks the key): as set, or its default."""
    found = getattr(getattr(problem, section), name)
    if found is not None:
        return float(found)
    if key in DEFAULTS_TO:
        source = DEFAULTS_TO[key]
        return given(problem, source, *source.split("."))
    if name.endswith(("weight", "mass")):
        return 0.0
    raise ProblemError(f"{key} is not set in this problem")


def with_values(problem: Problem, changes: dict[str, float]) -> Problem:
    """The problem with inputs named by dotted keys changed, checked once for all."""
    sections: dict[str, dict] = {}
    area, inflow = (list(c) for c in problem.inflation.polynomials())
    lines = [dataclasses.asdict(line) for line in problem.reefing]
    for key, new in changes.items():
        if key.startswith("reefing."):
            line, name, index = _reefing_key(problem, key)
            if index is None:
                lines[line][name] = new
            else:
                lines[line][name] = tuple(new if k == index else c for k, c in enumerate(lines[line][name]))
            sections["reefing"] = {}
            continue
        section, name = split(key)
        if section == "inflation":
            value(problem, key)
            which, _, index = name.partition(".")
            (area if which == "area" else inflow)[int(index)] = new
            sections["inflation"] = {}
        else:
            sections.setdefault(section, {})[name] = new
    replaced = {
        section: dataclasses.replace(getattr(problem, section), **names)
        for section, names in sections.items()
        if section not in ("inflation", "reefing")
    }
    if "inflation" in sections:
        # a reefed problem's stages go on deriving their defaults from the changed functions
        combination = problem.inflation.combination if problem.reefing else None
        replaced["inflation"] = Inflation(combination=combination, area=tuple(area), inflow=tuple(inflow))
    if "reefing" in sections:
        replaced["reefing"] = tuple(Reefing(**line) for line in lines)
    return problem._with_sections(**replaced)
