"""A scalar input's value in the model's units (weights to masses, degrees to radians, an altitude
to the ISA density there): one value, or a batch's column of them."""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING

import numpy as np

from casadi_shock.errors import ProblemError
from casadi_shock.problem import units
from casadi_shock.problem.atmosphere import isa_densities, isa_density, isa_density_slope, isa_range

if TYPE_CHECKING:
    from casadi_shock.problem.problem import Problem


def converted(
    problem: Problem, key: str, value: float, derivative: bool = False
) -> tuple[float, float | None]:
    """A scalar input's value in the model's units, and (where asked) its derivative by the input
    (an altitude's through the hydrostatic density gradient)."""
    kind = kind_of(key)
    if kind == "altitude" and not _in_atmosphere(problem.units, value):
        low, high = _atmosphere(problem.units)
        unit = "ft" if problem.units == "imperial" else "m"
        raise ProblemError(
            f"deployment.altitude is outside the standard atmosphere ({low:.6g} to {high:.6g} {unit}),"
            f" got {value:g} {unit}"
        )
    model = _in_model_units(kind, problem.units, value, isa_density)
    if not derivative:
        return model, None
    if kind == "mass":
        return model, units.per_weight(problem.units)
    if kind == "angle":
        return model, RADIANS
    if kind == "altitude":
        slope = units.density_from_si(isa_density_slope(units.metres(value, problem.units)), problem.units)
        return model, slope * units.metres(1.0, problem.units)
    return model, 1.0


def converted_values(problem: Problem, key: str, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`converted` of many values of a scalar input at once (a batch's column of them),
    and which of them it takes: an altitude outside the standard atmosphere it refuses."""
    kind = kind_of(key)
    taken = _in_atmosphere(problem.units, values) if kind == "altitude" else np.isfinite(values)
    model = np.full(len(values), np.nan)
    if taken.any():
        model[taken] = _in_model_units(kind, problem.units, values[taken], isa_densities)
    return model, taken


#: Radians per degree: an angle in the model (as ``math.radians`` multiplies, for arrays too).
RADIANS = math.pi / 180


def _in_model_units(kind: str, system: str, value, density):
    """A value (or an array) of an input of a kind in the model's units; ``density``: the ISA
    density of altitudes in metres."""
    if kind == "mass":
        return value / units.GRAVITY["imperial"] if system == "imperial" else value
    if kind == "angle":
        return value * RADIANS
    if kind == "altitude":
        return units.density_from_si(density(units.metres(value, system)), system)
    return value


def _atmosphere(system: str) -> tuple[float, float]:
    """The altitudes the standard atmosphere covers, in a unit system's length unit."""
    return tuple(limit / units.metres(1.0, system) for limit in isa_range())


def _in_atmosphere(system: str, value):
    """Whether an altitude (or each of an array) is within the standard atmosphere."""
    low, high = _atmosphere(system)
    return (low <= value) & (value <= high)


@functools.lru_cache(maxsize=None)
def kind_of(key: str) -> str:
    """How a scalar input is converted (:func:`converted`): "mass", "angle", "altitude", or
    "same" (as given)."""
    section, name = key.split(".")
    if section in ("load", "parachute") and name.endswith(("weight", "mass")):
        return "mass"
    return {"deployment.angle": "angle", "deployment.altitude": "altitude"}.get(key, "same")
