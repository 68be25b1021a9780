"""Unit systems: a problem is imperial (ft, lbf, slug, s; weights) or SI (m, kg, N, s; masses)."""

from __future__ import annotations

#: Standard gravity by unit system, ft/s^2 and m/s^2.
GRAVITY = {"imperial": 32.174, "SI": 9.80665}
#: 1 ft in m, and 1 slug/ft^3 in kg/m^3 (14.59390294 kg / 0.3048^3 m^3).
FOOT = 0.3048
SLUG_PER_CUBIC_FOOT = 14.59390294 / FOOT**3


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
    """A time in seconds for text output: four decimals, or four significant digits below
    0.1 s, where four decimals said 0.0000 s of a filling time of 2e-5 s."""
    if value == 0 or abs(value) >= 0.1 or not abs(value) < float("inf"):
        return f"{value:{width}.4f}"
    return f"{value:#{width}.4g}"
