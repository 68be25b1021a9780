"""Where a case lies beyond what the model describes: it is solved and verified all the same, and
a :class:`~casadi_shock.errors.ValidityWarning` says so.

The model is incompressible, and its area and inflow functions are empirical: the report's tests
span canopies of 3 to 100 ft and canopy loadings W/S_o of 0.071 to 0.71 lb/ft^2
(:mod:`casadi_shock.physics.published`). A case is warned of where the Mach number at snatch
exceeds :data:`MACH`, or its diameter or canopy loading lies more than :data:`BEYOND` times
outside the tested range. The speed of sound is the standard atmosphere's where its density is
the case's.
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


def concerns(velocity, density, load_mass, diameter, tethered, system: str) -> list[str]:
    """What lies beyond the model's validity, for cases given by columns (or single numbers) in
    the model's units of ``system``: one line per kind, naming how many cases where there are
    several. The canopy loading is the load's weight at standard gravity over S_o."""
    velocity, density, mass, diameter = np.broadcast_arrays(
        *(np.atleast_1d(np.asarray(v, dtype=float)) for v in (velocity, density, load_mass, diameter))
    )
    imperial = system == "imperial"
    speed_si = velocity * (units.FOOT if imperial else 1.0)
    density_si = density * (units.SLUG_PER_CUBIC_FOOT if imperial else 1.0)
    mach = speed_si / isa_speed_of_sound(density_si)
    feet = diameter / (units.FOOT if not imperial else 1.0)
    area = math.pi * diameter**2 / 4
    loading = mass * units.GRAVITY[system] / area  # lbf/ft^2 or Pa
    loading_psf = loading if imperial else loading / PASCALS_PER_PSF
    out = []
    fast = mach > MACH
    if fast.any():
        speed = units.unit("speed", system)
        most = "up to " if fast.sum() > 1 else ""
        out.append(
            f"{_cases(fast)}Mach {most}{mach[fast].max():.2g} at snatch ({most}{velocity[fast].max():.6g}"
            f" {speed}): the model is incompressible, valid below about Mach {MACH:g}"
        )
    low, high = TESTED_DIAMETERS
    odd = (feet < low / BEYOND) | (feet > high * BEYOND)
    if odd.any():
        length = units.unit("length", system)
        scale = 1.0 if imperial else units.FOOT
        out.append(
            f"{_cases(odd)}parachute.diameter {_span(diameter[odd])} {length} lies far outside the"
            f" report's tests ({low * scale:g} to {high * scale:g} {length})"
        )
    low, high = TESTED_LOADINGS
    heavy = ((loading_psf < low / BEYOND) | (loading_psf > high * BEYOND)) & (not tethered)
    if heavy.any():
        unit, scale = ("lbf/ft^2", 1.0) if imperial else ("Pa", PASCALS_PER_PSF)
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
    """Warn of what lies beyond the model's validity in one case's Parameters (a few
    microseconds where nothing does: a warm solve takes about two milliseconds)."""
    imperial = system == "imperial"
    speed = params.velocity * (units.FOOT if imperial else 1.0)
    density = params.density * (units.SLUG_PER_CUBIC_FOOT if imperial else 1.0)
    feet = params.diameter / (1.0 if imperial else units.FOOT)
    loading = params.load_mass * units.GRAVITY[system] / (math.pi * params.diameter**2 / 4)
    psf = loading if imperial else loading / PASCALS_PER_PSF
    inside = TESTED_DIAMETERS[0] / BEYOND <= feet <= TESTED_DIAMETERS[1] * BEYOND and (
        params.tethered or TESTED_LOADINGS[0] / BEYOND <= psf <= TESTED_LOADINGS[1] * BEYOND
    )
    if inside and (speed <= MACH * _SLOWEST_SOUND or speed <= MACH * float(isa_speed_of_sound(density))):
        return
    found = (params.velocity, params.density, params.load_mass, params.diameter)
    warn(concerns(*found, bool(params.tethered), system), stacklevel)


#: The slowest speed of sound of the standard atmosphere, m/s: a case slower than MACH times it
#: is below MACH wherever it is.
_SLOWEST_SOUND = 275.0


#: The Parameters fields the validity depends on.
_FIELDS = ("velocity", "density", "load_mass", "diameter")


def check_columns(problem, values: dict[str, np.ndarray], stacklevel: int = 4) -> None:
    """Warn of what lies beyond the model's validity in a batch's solved cases: ``problem`` with
    the inputs named by dotted keys set to each column's values in turn."""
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
