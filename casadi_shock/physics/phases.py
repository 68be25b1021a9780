"""The two phases of the opening as CasADi Functions of (T, x, t_f, p).

The drag-only phase, 0 <= T <= T_0, has the state x = (v, theta); the inflation phase adds Q, the
share of Eq 27's volume brought in (``equations.filling_rate``). Each gives ``rates`` (dx/dT) and
``outputs`` (:data:`OUTPUTS`), for the collocation and the verifying integrator alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from casadi_shock.memo import built
from casadi_shock.physics import equations
from casadi_shock.physics.parameters import Parameters, coefficients_of, tethered_of

#: Names of the rows of a phase's ``outputs``.
OUTPUTS = ("force", "included_mass", "apparent_mass", "volume", "inlet_diameter")


@dataclass(frozen=True)
class Phase:
    """One segment of an opening: its kind, stage, state size, span in T and Functions of
    (T, x, scale, p), ``scale`` its stage's t_f (a reefed hold's length in time).

    ``span`` is p -> (T_start, T_end), or None where the span depends on the solution (a reefed
    stage's segments, cut where its skirt meets the line).
    """

    name: str
    n_states: int
    span: ca.Function | None
    rates: ca.Function  # (T, x, t_f, p) -> dx/dT
    outputs: ca.Function  # (T, x, t_f, p) -> OUTPUTS
    kind: str = "inflation"  # see casadi_shock.physics.stages.KINDS
    stage: int = 0

    @property
    def fills(self) -> bool:
        """Does the segment carry Q, the share of its stage's continuity volume brought in?"""
        return self.n_states == 3


@built(64)
def phases(n_coefficients: int, tethered: bool = False) -> tuple[Phase, Phase]:
    """The drag-only and the inflation phase for polynomials of ``n_coefficients`` terms; a
    ``tethered`` canopy's have v and theta constant and the tether's force."""
    P, p = Parameters.symbolic(n_coefficients)
    T = ca.SX.sym("T")
    tf = ca.SX.sym("t_f")
    return _drag_only(P, p, T, tf, tethered), _inflation(P, p, T, tf, tethered)


def phases_of(p) -> tuple[Phase, Phase]:
    """:func:`phases` of an unreefed opening's parameter vector: its length and its kind of load."""
    return phases(coefficients_of(p), tethered_of(p))


@built(64)
def canopy(n_coefficients: int) -> ca.Function:
    """(T, p) -> (a, V, dV/dT): the projected-area ratio and Eq 17's volume along a(T)."""
    P, p = Parameters.symbolic(n_coefficients)
    T = ca.SX.sym("T")
    a = equations.area_ratio(P, T)
    volume = equations.canopy_volume(P, equations.projected_diameter(P, a))
    return ca.Function("canopy", [T, p], [a, volume, ca.jacobian(volume, T)])


def _drag_only(P: Parameters, p: ca.SX, T: ca.SX, tf: ca.SX, tethered: bool) -> Phase:
    x = ca.SX.sym("x", 2)
    v, theta = x[0], x[1]
    dv_dt, dtheta_dt = equations.drag_only_rates(P, v, theta)
    rates = tf * ca.vertcat(dv_dt, dtheta_dt)
    force = equations.opening_force(P, theta, dv_dt)
    if tethered:
        rates = ca.DM.zeros(2)
        force = equations.tethered_force(P, v, equations.drag_only_drag_area(P), 0, tf)
    # Before T_0 the canopy only drags: no included air, no canopy volume (Section II.C).
    outputs = ca.vertcat(force, 0, 0, 0, 0)
    return Phase(
        name="drag_only",
        kind="drag_only",
        n_states=2,
        span=ca.Function("span", [p], [0, P.drag_only_until]),
        rates=ca.Function("rates", [T, x, tf, p], [rates]),
        outputs=ca.Function("outputs", [T, x, tf, p], [outputs]),
    )


def _inflation(P: Parameters, p: ca.SX, T: ca.SX, tf: ca.SX, tethered: bool) -> Phase:
    x = ca.SX.sym("x", 3)
    v, theta = x[0], x[1]
    a = equations.area_ratio(P, T)
    added_mass = equations.included_mass(P, a) + equations.apparent_mass(P, a)
    added_mass_rate = ca.jacobian(added_mass, T)
    dv_dt, dtheta_dt = equations.inflation_rates(P, v, theta, a, added_mass_rate, tf)
    dQ_dT = equations.filling_rate(P, T, v, tf)
    Dp = equations.projected_diameter(P, a)
    rates = ca.vertcat(tf * dv_dt, tf * dtheta_dt, dQ_dT)
    force = equations.opening_force(P, theta, dv_dt)
    if tethered:
        rates = ca.vertcat(0, 0, dQ_dT)
        force = equations.tethered_force(P, v, equations.inflation_drag_area(P, a), added_mass_rate, tf)
    outputs = ca.vertcat(
        force,
        equations.included_mass(P, a),
        equations.apparent_mass(P, a),
        equations.canopy_volume(P, Dp),
        equations.inlet_diameter(P, Dp),
    )
    return Phase(
        name="inflation",
        n_states=3,
        span=ca.Function("span", [p], [P.drag_only_until, 1]),
        rates=ca.Function("rates", [T, x, tf, p], [rates]),
        outputs=ca.Function("outputs", [T, x, tf, p], [outputs]),
    )


@built(64)
def force_slopes(phase: Phase) -> ca.Function:
    """(T, x, scale, p) -> Eq 28's force and its first and second T-derivatives along the motion
    in a segment (the chain rule through its rates)."""
    T, scale = ca.SX.sym("T"), ca.SX.sym("scale")
    x = ca.SX.sym("x", phase.n_states)
    p = ca.SX.sym("p", phase.rates.size1_in(3))
    rates = phase.rates(T, x, scale, p)
    F = phase.outputs(T, x, scale, p)[0]
    slope = ca.jacobian(F, T) + ca.mtimes(ca.jacobian(F, x), rates)
    curvature = ca.jacobian(slope, T) + ca.mtimes(ca.jacobian(slope, x), rates)
    return ca.Function("force_slopes", [T, x, scale, p], [F, slope, curvature])
