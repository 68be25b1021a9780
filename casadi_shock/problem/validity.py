"""A :class:`~casadi_shock.errors.ValidityWarning` where a case lies beyond what the model
describes: Mach at snatch above :data:`MACH`, or a diameter or canopy loading more than
:data:`BEYOND` times outside the report's tests (docs/explanation/validity.md).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from casadi_shock.errors import ValidityWarning
from casadi_shock.physics.published import TESTED_DIAMETERS, TESTED_LOADINGS
from casadi_shock.problem import units
from casadi_shock.problem.atmosphere import isa_speed_of_sound

#: The Mach number at snatch above which compressibility matters.
MACH = 0.3
#: How many times outside a tested range a case must lie to be warned of.
BEYOND = 3.0
#: 1 lbf/ft^2 in Pa.
PASCALS_PER_PSF = 4.4482216152605 / units.FOOT**2


def _measures(velocity, density, load_mass, diameter, system: str):
    """The speed in m/s, density in kg/m^3, diameter in ft and canopy loading (the load's weight
    over S_o) in the system's unit and in lbf/ft^2, of cases in the model's units of ``system``."""
    imperial = system == "imperial"
    speed = velocity * (units.FOOT if imperial else 1.0)
    rho = density * (units.SLUG_PER_CUBIC_FOOT if imperial else 1.0)
    feet = diameter / (1.0 if imperial else units.FOOT)
    loading = load_mass * units.GRAVITY[system] / (math.pi * diameter**2 / 4)
    return speed, rho, feet, loading, loading if imperial else loading / PASCALS_PER_PSF


def _odd_diameter(feet):
    low, high = TESTED_DIAMETERS
    return (feet < low / BEYOND) | (feet > high * BEYOND)


def _odd_loading(psf, tethered: bool):
    low, high = TESTED_LOADINGS
    return ((psf < low / BEYOND) | (psf > high * BEYOND)) & (not tethered)


def concerns(velocity, density, load_mass, diameter, tethered, system: str) -> list[str]:
    """What lies beyond the model's validity, one line per kind, for cases given by columns (or
    single numbers) in the model's units of ``system``."""
    velocity, density, mass, diameter = np.broadcast_arrays(
        *(np.atleast_1d(np.asarray(v, dtype=float)) for v in (velocity, density, load_mass, diameter))
    )
    speed, rho, feet, loading, psf = _measures(velocity, density, mass, diameter, system)
    mach = speed / isa_speed_of_sound(rho)
    imperial = system == "imperial"
    out = []
    fast = mach > MACH
    if fast.any():
        unit = units.unit("speed", system)
        most = "up to " if fast.sum() > 1 else ""
        out.append(
            f"{_cases(fast)}Mach {most}{mach[fast].max():.3g} at snatch ({most}{velocity[fast].max():.6g}"
            f" {unit}): the model is incompressible, valid below about Mach {MACH:g}"
        )
    odd = _odd_diameter(feet)
    if odd.any():
        length, scale = units.unit("length", system), 1.0 if imperial else units.FOOT
        low, high = TESTED_DIAMETERS
        out.append(
            f"{_cases(odd)}parachute.diameter {_span(diameter[odd])} {length} lies far outside the"
            f" report's tests ({low * scale:g} to {high * scale:g} {length})"
        )
    heavy = _odd_loading(psf, tethered)
    if heavy.any():
        unit, scale = ("lbf/ft^2", 1.0) if imperial else ("Pa", PASCALS_PER_PSF)
        low, high = TESTED_LOADINGS
        out.append(
            f"{_cases(heavy)}the canopy loading W/S_o = {_span(loading[heavy])} {unit} lies far outside"
            f" the report's tests ({low * scale:.2g} to {high * scale:.2g} {unit})"
        )
    return out


def _cases(chosen: np.ndarray) -> str:
    return "" if len(chosen) == 1 else f"{int(chosen.sum())} of {len(chosen)} cases: "


def _span(values: np.ndarray) -> str:
    low, high = float(values.min()), float(values.max())
    return f"{low:.4g}" if low == high else f"{low:.4g} to {high:.4g}"


def warn(lines: list[str], stacklevel: int = 3) -> None:
    """Each line as a :class:`~casadi_shock.errors.ValidityWarning`."""
    for line in lines:
        warnings.warn(line, ValidityWarning, stacklevel=stacklevel)


def check(params, system: str, stacklevel: int = 4) -> None:
    """Warn of what lies beyond the model's validity in one case's Parameters (a solve calls it
    every time: a case clearly inside returns before the atmosphere's table is made)."""
    found = (params.velocity, params.density, params.load_mass, params.diameter)
    speed, rho, feet, _, psf = _measures(*found, system)
    if not (_odd_diameter(feet) or _odd_loading(psf, bool(params.tethered))) and (
        speed <= MACH * _SLOWEST_SOUND or speed <= MACH * float(isa_speed_of_sound(rho))
    ):
        return
    warn(concerns(*found, bool(params.tethered), system), stacklevel)


#: The slowest speed of sound of the standard atmosphere, m/s: a case slower than MACH times it
#: is below MACH wherever it is.
_SLOWEST_SOUND = 275.0


#: The Parameters fields the validity depends on.
_FIELDS = ("velocity", "density", "load_mass", "diameter")


def check_columns(problem, values: dict[str, np.ndarray], stacklevel: int = 4) -> None:
    """Warn of what lies beyond the model's validity in a batch's cases: ``problem`` with the
    inputs named by dotted keys set to each column's values in turn (the solved cases')."""
    if not values or not min(len(np.atleast_1d(column)) for column in values.values()):
        return
    from casadi_shock.problem.conversion import converted_values
    from casadi_shock.problem.keys import scalar_inputs

    params = problem.parameters()
    fields = scalar_inputs(problem)
    columns = {name: np.atleast_1d(float(getattr(params, name))) for name in _FIELDS}
    for key, column in values.items():
        if fields.get(key) in _FIELDS:
            model, taken = converted_values(problem, key, np.asarray(column, dtype=float))
            columns[fields[key]] = np.where(taken, model, np.nan)
    found = np.broadcast_arrays(*(columns[name] for name in _FIELDS))
    known = np.all([np.isfinite(column) for column in found], axis=0)
    if known.any():
        kept = [column[known] for column in found]
        warn(concerns(*kept, bool(params.tethered), problem.units), stacklevel)
