"""The two phases of the opening as CasADi Functions of (T, x, t_f, p).

The drag-only phase, 0 <= T <= T_0, has the state x = (v, theta); the inflation phase,
T_0 <= T <= 1, adds Q, the share of Eq 27's volume brought in so far (``equations.filling_rate``).
Each phase gives ``rates`` (dx/dT) and ``outputs`` (the force of Eq 28 and the canopy's masses,
volume and inlet diameter). The collocation and the verifying integrator both call these, so the
equations are written once, in :mod:`casadi_shock.physics.equations`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca

from casadi_shock.physics import equations
from casadi_shock.physics.parameters import Parameters

#: Names of the rows of a phase's ``outputs``.
OUTPUTS = ("force", "included_mass", "apparent_mass", "volume", "inlet_diameter")


@dataclass(frozen=True)
class Phase:
    """One phase: its state size, its span in T and its Functions."""

    name: str
    n_states: int
    span: ca.Function  # p -> (T_start, T_end)
    rates: ca.Function  # (T, x, t_f, p) -> dx/dT
    outputs: ca.Function  # (T, x, t_f, p) -> OUTPUTS


@functools.lru_cache(maxsize=None)
def phases(n_coefficients: int) -> tuple[Phase, Phase]:
    """The drag-only and the inflation phase for polynomials of ``n_coefficients`` terms."""
    P, p = Parameters.symbolic(n_coefficients)
    T = ca.SX.sym("T")
    tf = ca.SX.sym("t_f")
    return _drag_only(P, p, T, tf), _inflation(P, p, T, tf)


@functools.lru_cache(maxsize=None)
def canopy(n_coefficients: int) -> ca.Function:
    """(T, p) -> (a, V, dV/dT): the projected-area ratio and Eq 17's volume along a(T)."""
    P, p = Parameters.symbolic(n_coefficients)
    T = ca.SX.sym("T")
    a = equations.area_ratio(P, T)
    volume = equations.canopy_volume(P, equations.projected_diameter(P, a))
    return ca.Function("canopy", [T, p], [a, volume, ca.jacobian(volume, T)])


def _drag_only(P: Parameters, p: ca.SX, T: ca.SX, tf: ca.SX) -> Phase:
    x = ca.SX.sym("x", 2)
    v, theta = x[0], x[1]
    dv_dt, dtheta_dt = equations.drag_only_rates(P, v, theta)
    drag_area = P.load_drag_area + equations.initial_drag_area(P)
    force = ca.if_else(
        P.tethered, equations.tethered_force(P, v, drag_area, 0, tf), equations.opening_force(P, theta, dv_dt)
    )
    # Before T_0 the canopy only drags: no included air, no canopy volume (Section II.C).
    outputs = ca.vertcat(force, 0, 0, 0, 0)
    return Phase(
        name="drag_only",
        n_states=2,
        span=ca.Function("span", [p], [0, P.drag_only_until]),
        rates=ca.Function("rates", [T, x, tf, p], [_held(P, tf * ca.vertcat(dv_dt, dtheta_dt))]),
        outputs=ca.Function("outputs", [T, x, tf, p], [outputs]),
    )


def _held(P: Parameters, rates: ca.SX) -> ca.SX:
    """The rates of v and theta, zero for a tethered canopy (v = v_s throughout)."""
    return ca.if_else(P.tethered, ca.DM.zeros(rates.shape), rates)


def _inflation(P: Parameters, p: ca.SX, T: ca.SX, tf: ca.SX) -> Phase:
    x = ca.SX.sym("x", 3)
    v, theta = x[0], x[1]
    a = equations.area_ratio(P, T)
    added_mass = equations.included_mass(P, a) + equations.apparent_mass(P, a)
    added_mass_rate = ca.jacobian(added_mass, T)
    dv_dt, dtheta_dt = equations.inflation_rates(P, v, theta, a, added_mass_rate, tf)
    dQ_dT = equations.filling_rate(P, T, v, tf)
    Dp = equations.projected_diameter(P, a)
    drag_area = P.load_drag_area + equations.canopy_drag_area(P, a)
    tethered = equations.tethered_force(P, v, drag_area, added_mass_rate, tf)
    outputs = ca.vertcat(
        ca.if_else(P.tethered, tethered, equations.opening_force(P, theta, dv_dt)),
        equations.included_mass(P, a),
        equations.apparent_mass(P, a),
        equations.canopy_volume(P, Dp),
        equations.inlet_diameter(P, Dp),
    )
    return Phase(
        name="inflation",
        n_states=3,
        span=ca.Function("span", [p], [P.drag_only_until, 1]),
        rates=ca.Function(
            "rates", [T, x, tf, p], [ca.vertcat(_held(P, tf * ca.vertcat(dv_dt, dtheta_dt)), dQ_dT)]
        ),
        outputs=ca.Function("outputs", [T, x, tf, p], [outputs]),
    )
