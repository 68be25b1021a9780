"""Checks of a case's numbers that need the model: the area function stays positive, the canopy
shape of Eqs 17-18 stays real, and Eq 27 has air to bring in and inflow to bring it."""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from casadi_shock.errors import ProblemError
from casadi_shock.physics import equations
from casadi_shock.physics.parameters import Parameters

#: Gauss-Legendre points of the inflow check's quadrature of Eq 27.
INFLOW_CHECK_POINTS = 40


def check_parameters(params: Parameters) -> None:
    """Refuse a case whose area, canopy shape or inflow leaves Eq 27 without a solution."""
    lowest, highest = _polynomial_extremes(tuple(params.area), params.drag_only_until)
    _check_area(params, lowest)
    _check_geometry(params, highest)
    _check_inflow(params)


@functools.lru_cache(maxsize=256)
def _polynomial_extremes(area: tuple[float, ...], T0: float) -> tuple[float, float]:
    """Minimum and maximum of a(T) on [T_0, 1], at the ends or where a'(T) = 0."""
    a = np.polynomial.Polynomial(area)
    candidates = [T0, 1.0]
    for root in a.deriv().roots():
        if abs(root.imag) < 1e-12 and T0 < root.real < 1.0:
            candidates.append(root.real)
    values = a(np.array(candidates))
    return float(values.min()), float(values.max())


def _check_area(params: Parameters, lowest: float) -> None:
    if not lowest > 0:
        raise ProblemError(
            f"inflation.area: a(T) = S_p/S_o must be positive on [T_0, 1] = "
            f"[{params.drag_only_until:g}, 1], its minimum there is {lowest:.4g}"
        )


def _check_geometry(params: Parameters, highest: float) -> None:
    largest = equations.projected_diameter(params, max(highest, params.steady_area_ratio))
    if not equations.geometry_margin(params, largest) > 0:
        raise ProblemError(
            "parachute.line_length: the canopy shape of Eqs 17-18 has no real volume: it needs"
            f" 2 L_s + D_o > 2.33 D_p, but D_p reaches {largest:.4g} with"
            f" L_s = {params.line_length:.4g}, D_o = {params.diameter:.4g}"
        )


def _check_inflow(params: Parameters) -> None:
    """Eq 27 needs inflow: its integral at the snatch speed must bring air in."""
    inflow, to_fill = inflow_numbers(params.n_coefficients(), params.vector())
    if not inflow > 0:
        raise ProblemError(
            "inflation.inflow: the inflow integral of Eq 27 over [T_0, 1] is not positive,"
            " so the canopy never fills"
        )
    if not to_fill > 0:
        raise ProblemError(
            "inflation.area: the canopy at T_0 already holds V_max (Eq 27 has nothing to fill);"
            " a(T_0) must be below model.steady_area_ratio"
        )


def inflow_numbers(n_coefficients: int, p: np.ndarray) -> tuple[float, float]:
    """Eq 27's inflow integral at unit speed (it scales with the speed) and V_max - V(T_0),
    remembered by the inputs they depend on (a sweep of speed or load computes them once)."""
    _, depends = _inflow_checks(n_coefficients)
    return _inflow_numbers_of(n_coefficients, tuple(p[depends]))


@functools.lru_cache(maxsize=4096)
def _inflow_numbers_of(n_coefficients: int, inputs: tuple[float, ...]) -> tuple[float, float]:
    function, depends = _inflow_checks(n_coefficients)
    p = np.zeros(function.size1_in(0))
    p[depends] = inputs
    return tuple(float(v) for v in np.asarray(function(p)).ravel())


@functools.lru_cache(maxsize=None)
def _inflow_checks(n_coefficients: int) -> tuple[ca.Function, np.ndarray]:
    """p -> (Eq 27's inflow integral at unit speed by Gauss-Legendre, V_max - V(T_0)), and the
    entries of p they depend on."""
    P, p = Parameters.symbolic(n_coefficients)
    nodes, weights = np.polynomial.legendre.leggauss(INFLOW_CHECK_POINTS)
    T0 = P.drag_only_until
    T = [T0 + (1 - T0) * (x + 1) / 2 for x in nodes]
    integral = equations.continuity_quadrature(P, T, [(1 - T0) / 2 * w for w in weights], 1.0)
    outputs = ca.cse(ca.vertcat(integral, equations.volume_to_fill(P)))
    depends = np.flatnonzero([ca.depends_on(outputs, p[i]) for i in range(p.shape[0])])
    return ca.Function("inflow_checks", [p], [outputs]), depends
