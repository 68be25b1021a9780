"""Unit systems: a problem is imperial (ft, lbf, slug, s; weights) or SI (m, kg, N, s; masses).

Every number that leaves the package is a kind of quantity (:data:`QUANTITIES`) with the unit of
its problem's system; a dimensionless number's unit is "1".
"""

from __future__ import annotations

import numbers

import numpy as np

#: Standard gravity by unit system, ft/s^2 and m/s^2.
GRAVITY = {"imperial": 32.174, "SI": 9.80665}
#: 1 ft in m, and 1 slug/ft^3 in kg/m^3 (14.59390294 kg / 0.3048^3 m^3).
FOOT = 0.3048
SLUG_PER_CUBIC_FOOT = 14.59390294 / FOOT**3


#: The unit of each kind of quantity: (imperial, SI).
QUANTITIES: dict[str, tuple[str, str]] = {
    "length": ("ft", "m"),
    "area": ("ft^2", "m^2"),
    "volume": ("ft^3", "m^3"),
    "time": ("s", "s"),
    "speed": ("ft/s", "m/s"),
    "acceleration": ("ft/s^2", "m/s^2"),
    "force": ("lbf", "N"),
    "mass": ("slug", "kg"),
    "density": ("slug/ft^3", "kg/m^3"),
    "angle": ("deg", "deg"),
    "number": ("1", "1"),
}
#: The scalar results of a solve (a reefed stage's too, as ``disreef.max_force``) and of its
#: verification, by kind of quantity.
RESULT_QUANTITIES: dict[str, str] = {
    "filling_time": "time",
    "max_force": "force",
    "time_of_max_force": "time",
    "final_velocity": "speed",
    "opening_shock_factor": "number",
    "descent_speed": "speed",
}
#: The columns of a solution's histories, by kind of quantity.
HISTORY_QUANTITIES: dict[str, str] = {
    "time": "time",
    "T": "number",
    "force": "force",
    "velocity": "speed",
    "angle": "angle",
    "included_mass": "mass",
    "apparent_mass": "mass",
    "volume": "volume",
    "inlet_diameter": "length",
    "filled_share": "number",
    "stage": "number",
}


def unit(quantity: str, system: str) -> str:
    """The unit of a kind of quantity (:data:`QUANTITIES`) in a unit system."""
    imperial, si = QUANTITIES[quantity]
    return imperial if system == "imperial" else si


def result_unit(result: str, system: str) -> str:
    """The unit of a scalar result by its name (a stage's ``disreef.max_force`` as ``max_force``)."""
    return unit(RESULT_QUANTITIES[result.rpartition(".")[2]], system)


def per(numerator: str, denominator: str) -> str:
    """The unit of a derivative: ``numerator`` per ``denominator`` ("lbf/(ft/s)", "s/lbf",
    "1/deg"; a dimensionless denominator leaves the numerator)."""
    if denominator == "1":
        return numerator
    if numerator == denominator:
        return "1"
    if any(sign in denominator for sign in "/* "):
        denominator = f"({denominator})"
    return f"{numerator}/{denominator}"


def mass_word(units: str) -> str:
    """What a problem file gives for a body: "weight" (imperial, lbf) or "mass" (SI, kg)."""
    return "weight" if units == "imperial" else "mass"


def per_weight(units: str) -> float:
    """Mass per unit of what the file gives (1/g for an imperial weight, 1 for an SI mass)."""
    return 1 / GRAVITY[units] if units == "imperial" else 1.0


def metres(length: float, units: str) -> float:
    """A length (an altitude) in the problem's unit, in metres."""
    return length * (FOOT if units == "imperial" else 1.0)


def density_from_si(rho: float, units: str) -> float:
    """A density in kg/m^3, in the problem's unit (slug/ft^3 or kg/m^3)."""
    return rho / SLUG_PER_CUBIC_FOOT if units == "imperial" else rho


def seconds(value: float, width: int = 0) -> str:
    """A time in seconds for text output: four decimals, or four significant digits below 0.1 s."""
    if value == 0 or abs(value) >= 0.1 or not abs(value) < float("inf"):
        return f"{value:{width}.4f}"
    return f"{value:#{width}.4g}"


def header(name: str, unit: str) -> str:
    """A CSV column's header: ``name [unit]``, or the name alone for a column of text."""
    return f"{name} [{unit}]" if unit else name


def write_table(path, columns: dict, units: dict[str, str]) -> None:
    """Write columns of equal length as CSV: a header of ``name [unit]`` (:func:`header`), then
    one row per entry, numbers to the last bit (``repr``) and text as it is."""
    import csv

    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow([header(name, units.get(name, "")) for name in columns])
        for row in zip(*columns.values()):
            writer.writerow([_cell(value) for value in row])


def _cell(value) -> str:
    if isinstance(value, (bool, str, np.bool_)) or value is None:
        return "" if value is None else str(value if isinstance(value, str) else bool(value))
    if isinstance(value, numbers.Integral):
        return str(int(value))
    try:
        return repr(float(value))
    except (TypeError, ValueError):
        return str(value)


def to_frame(columns: dict, units: dict[str, str]):
    """Columns as a pandas DataFrame with their units in ``frame.attrs["units"]``."""
    try:
        import pandas
    except ImportError:
        raise ImportError("to_pandas needs pandas: pip install pandas") from None
    frame = pandas.DataFrame(columns)
    frame.attrs["units"] = {name: units[name] for name in columns if name in units}
    return frame
