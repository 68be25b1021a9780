"""The handbook methods of opening force, to hold beside this package's solve.

* **Pflanz's force-reduction factor.** A load of mass m without gravity behind a drag area that
  grows from zero as (C_D S)(t) = (C_D S) (t / t_f)^j over the filling time t_f decelerates as
  v_s / v = 1 + tau^(j+1) / (A (j + 1)), tau = t / t_f, with the ballistic parameter
  A = 2 m / (rho (C_D S) v_s t_f). The drag over the steady drag at snatch speed is then
  x(tau) = tau^j / (1 + tau^(j+1) / (A (j + 1)))^2, whose maximum over the filling is X_1: at
  tau*^(j+1) = A j (j + 1) / (j + 2), X_1 = ((j + 2) / (2 (j + 1)))^2 tau*^j, where tau* <= 1;
  at the end of the filling, X_1 = x(1), where the maximum would fall later. The handbooks print
  Pflanz's curves for j = 1/2, 1 and 2 (Knacke, *Parachute Recovery Systems Design Manual*,
  NWC TP 6575, 1991, Section 5.7: j = 2 for solid cloth, 1 for ribbon and ringslot, 1/2 for a
  reefed extended skirt).
* **Knacke's opening force** F = (C_D S) q C_x X_1: the infinite-mass opening-force coefficient
  C_x of the canopy type times Pflanz's X_1 for the finite mass.
* **The fill constant** t_f = n D_o / v_s, n by canopy type.

:data:`CANOPIES`: per canopy type, C_D0's range and C_x (Knacke 1991, Table 5-1) and the unreefed
n (Table 5-6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from casadi_shock.errors import ProblemError

#: Where :data:`CANOPIES` comes from; a row's n is None where Table 5-6 gives none.
SOURCE = "Knacke, Parachute Recovery Systems Design Manual, NWC TP 6575 (1991), Tables 5-1 and 5-6"


@dataclass(frozen=True)
class Canopy:
    """A canopy type as the handbook tabulates it.

    Attributes
    ----------
    name
        The type.
    drag_coefficient
        (low, high): the range of C_D0 on the nominal area S_o.
    opening_force_coefficient
        C_x, the peak force over the steady drag at constant speed (infinite mass).
    fill_constant
        n of t_f = n D_o / v_s; None where the handbook gives none.
    exponent
        j of Pflanz's drag-area growth (t / t_f)^j for the type.
    source
        Where the numbers are printed.
    """

    name: str
    drag_coefficient: tuple[float, float]
    opening_force_coefficient: float
    fill_constant: float | None
    exponent: float
    source: str = SOURCE


CANOPIES = {
    canopy.name: canopy
    for canopy in (
        Canopy("flat circular", (0.75, 0.80), 1.7, 8.0, 2.0),
        Canopy("conical", (0.75, 0.90), 1.8, None, 2.0),
        Canopy("extended skirt 10% flat", (0.78, 0.87), 1.4, 10.0, 2.0),
        Canopy("extended skirt 14.3% full", (0.75, 0.90), 1.4, 12.0, 2.0),
        Canopy("hemispherical", (0.62, 0.77), 1.6, None, 2.0),
        Canopy("flat ribbon", (0.45, 0.50), 1.05, 14.0, 1.0),
        Canopy("conical ribbon", (0.50, 0.55), 1.05, 14.0, 1.0),
        Canopy("ringslot", (0.56, 0.65), 1.05, 14.0, 1.0),
        Canopy("ringsail", (0.75, 0.85), 1.10, 7.0, 1.0),
    )
}


def canopy(name: str) -> Canopy:
    """A canopy type of :data:`CANOPIES` by name; ProblemError naming the known ones."""
    if name not in CANOPIES:
        raise ProblemError(f"unknown canopy type {name!r}; known: {', '.join(CANOPIES)}")
    return CANOPIES[name]


def _positive(name: str, value: float) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not math.isfinite(value)
        or value <= 0
    ):
        raise ProblemError(f"{name} must be a positive number, got {value!r}")
    return float(value)


def ballistic_parameter(
    mass: float, density: float, drag_area: float, velocity: float, filling_time: float
) -> float:
    """A = 2 m / (rho (C_D S) v_s t_f), Pflanz's ballistic parameter (consistent units)."""
    for name, value in (
        ("mass", mass),
        ("density", density),
        ("drag area", drag_area),
        ("velocity", velocity),
        ("filling time", filling_time),
    ):
        _positive(name, value)
    return 2 * mass / (density * drag_area * velocity * filling_time)


def pflanz_force_reduction(ballistic_parameter: float, exponent: float) -> float:
    """X_1, the maximum over the filling of the drag over the steady drag at snatch speed, for
    a drag area growing from zero as (t / t_f)^j without gravity (see the module's docstring)."""
    A = _positive("ballistic parameter", ballistic_parameter)
    j = _positive("exponent", exponent)
    peak = (A * j * (j + 1) / (j + 2)) ** (1 / (j + 1))  # tau* where dx/dtau = 0
    if peak <= 1:
        return ((j + 2) / (2 * (j + 1))) ** 2 * peak**j
    return 1 / (1 + 1 / (A * (j + 1))) ** 2


def pflanz_time_of_peak(ballistic_parameter: float, exponent: float) -> float:
    """tau* = t / t_f of Pflanz's maximum: (A j (j+1) / (j+2))^(1/(j+1)), or 1 where it would
    fall after the filling."""
    A = _positive("ballistic parameter", ballistic_parameter)
    j = _positive("exponent", exponent)
    return min(1.0, (A * j * (j + 1) / (j + 2)) ** (1 / (j + 1)))


def knacke_force(
    drag_area: float, dynamic_pressure: float, opening_force_coefficient: float, force_reduction_factor: float
) -> float:
    """F = (C_D S) q C_x X_1: Knacke's opening force."""
    for name, value in (
        ("drag area", drag_area),
        ("dynamic pressure", dynamic_pressure),
        ("opening-force coefficient", opening_force_coefficient),
        ("force-reduction factor", force_reduction_factor),
    ):
        _positive(name, value)
    return drag_area * dynamic_pressure * opening_force_coefficient * force_reduction_factor


def fill_constant_time(fill_constant: float, diameter: float, velocity: float) -> float:
    """t_f = n D_o / v_s, the handbook's filling time from its fill constant n."""
    return (
        _positive("fill constant", fill_constant)
        * _positive("diameter", diameter)
        / _positive("velocity", velocity)
    )
