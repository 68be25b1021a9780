"""The report's equations, one function each, with the report's equation numbers.

Heinrich, Noreen and Saari, University of Minnesota TR 75-10 AMEL (1975), as read in
docs/explanation/model.md. Each function takes a :class:`~casadi_shock.physics.parameters.Parameters`
and CasADi expressions or floats, so one formula serves the transcription, the verifying integrator
and numeric checks; no other module writes a formula of the report. T = t / t_f; d/dt = (1/t_f) d/dT.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca

from casadi_shock.physics.parameters import Parameters

#: Numbers of the canopy shape of Eq 17 and Eq 18 (the idealised profile of the report's Ref 9).
CROWN_VOLUME = 0.661
CLOTH_IN_CROWN = 0.665
#: Eq 16: apparent mass per included mass at full inflation.
APPARENT_MASS_FACTOR = 3.0 / 8.0


def polynomial(coefficients: Any, T: Any) -> Any:
    """Horner evaluation of ascending-power coefficients at T (the report's Tables III-VII)."""
    n = coefficients.shape[0] if hasattr(coefficients, "shape") else len(coefficients)
    value = coefficients[n - 1]
    for i in range(n - 2, -1, -1):
        value = value * T + coefficients[i]
    return value


def area_ratio(p: Parameters, T: Any) -> Any:
    """a(T) = S_p / S_o, the projected-area function."""
    return polynomial(p.area, T)


def inflow_ratio(p: Parameters, T: Any) -> Any:
    """b(T) = v_in* / v, the inflow function (used for T >= T_0 only, Section II.C)."""
    return polynomial(p.inflow, T)


def nominal_area(p: Parameters) -> Any:
    """S_o = pi D_o^2 / 4."""
    return math.pi * p.diameter**2 / 4


def projected_diameter(p: Parameters, a: Any) -> Any:
    """D_p = D_o sqrt(S_p / S_o)."""
    return p.diameter * ca.sqrt(a)


def steady_projected_diameter(p: Parameters) -> Any:
    """D_pmax = D_o sqrt(k), with k = S_pmax / S_o (Section II.B.3)."""
    return projected_diameter(p, p.steady_area_ratio)


def slant_length(p: Parameters, Dp: Any) -> Any:
    """l = L_s + D_o/2 - 0.665 D_p, the cone's slant length in Eqs 17 and 18 (the OCR prints
    D_p/2; Eq 19 and the physics give D_o/2)."""
    return p.line_length + p.diameter / 2 - CLOTH_IN_CROWN * Dp


def inlet_diameter(p: Parameters, Dp: Any) -> Any:
    """d = L_s D_p / l (Eq 18)."""
    return p.line_length * Dp / slant_length(p, Dp)


def canopy_volume(p: Parameters, Dp: Any) -> Any:
    """V(D_p) (Eq 17)."""
    slant = slant_length(p, Dp)
    d = inlet_diameter(p, Dp)
    cone = Dp**2 * ca.sqrt(slant**2 - Dp**2 / 4)
    inlet = d**2 * ca.sqrt(p.line_length**2 - d**2 / 4)
    return (math.pi / 12) * (CROWN_VOLUME * Dp**3 + cone - inlet)


def skirt_volume(p: Parameters, Dp: Any, ds: Any) -> Any:
    """V(D_p; d_s) = pi/12 {0.661 D_p^3 + h (D_p^2 + D_p d_s + d_s^2)}, h = sqrt(s^2 - (D_p -
    d_s)^2 / 4), s = D_o/2 - 0.665 D_p: the crown and the frustum from a skirt of diameter d_s
    (model.md, reefed stages); Eq 17 where d_s = d of Eq 18."""
    h = ca.sqrt(frustum_margin(p, Dp, ds))
    return (math.pi / 12) * (CROWN_VOLUME * Dp**3 + h * (Dp**2 + Dp * ds + ds**2))


def reefed_skirt_diameter(p: Parameters, Dp: Any, reefed_diameter: Any) -> Any:
    """d_s = min(L_s D_p / l, d_r): the skirt follows Eq 18 until it reaches the reefing line's
    circle d_r = L_r / pi, and stays there."""
    return ca.fmin(inlet_diameter(p, Dp), reefed_diameter)


def reefed_diameter(line_length: Any) -> Any:
    """d_r = L_r / pi: the diameter of the circle a reefing line of length L_r allows the skirt."""
    return line_length / math.pi


def frustum_margin(p: Parameters, Dp: Any, ds: Any) -> Any:
    """s^2 - (D_p - d_s)^2 / 4 of :func:`skirt_volume`: its h is real while this is positive."""
    cloth = slant_length(p, Dp) - p.line_length
    return cloth**2 - (Dp - ds) ** 2 / 4


def reefed_volume_to_fill(p: Parameters, start_area: Any, reefed_area: Any, reefed_diameter: Any) -> Any:
    """V(D_o sqrt(k_r); d_r) - V(D_p(start); d_s(start)), d_s = min(Eq 18's d, d_r): the left side
    of a reefed stage's continuity equation."""
    full = skirt_volume(p, projected_diameter(p, reefed_area), reefed_diameter)
    start = projected_diameter(p, start_area)
    return full - skirt_volume(p, start, reefed_skirt_diameter(p, start, reefed_diameter))


def disreef_volume_to_fill(p: Parameters, reefed_area: Any) -> Any:
    """V_max - V(D_o sqrt(k_r)) with Eq 18's skirt: the left side of the disreef stage's
    continuity equation (the volume's jump at the cut is not inflow)."""
    return max_volume(p) - canopy_volume(p, projected_diameter(p, reefed_area))


def stage_time(p: Parameters, T: Any) -> Any:
    """tau = T_0 + (1 - T_0) T: where a later stage's default functions read the combination's."""
    return p.drag_only_until + (1 - p.drag_only_until) * T


def first_stage_area(p: Parameters, reefed_area: Any, T: Any) -> Any:
    """a_1(T) = (k_r1 / a(1)) a(T): the first reefed stage's default area function."""
    return reefed_area / area_ratio(p, 1.0) * area_ratio(p, T)


def later_stage_area(p: Parameters, start_area: Any, end_area: Any, T: Any) -> Any:
    """k' + (k'' - k') (a(tau) - a(T_0)) / (a(1) - a(T_0)): the default area function of a stage
    from k' to k'' after a cut (the disreef stage ends at k)."""
    at_start = area_ratio(p, p.drag_only_until)
    shape = (area_ratio(p, stage_time(p, T)) - at_start) / (area_ratio(p, 1.0) - at_start)
    return start_area + (end_area - start_area) * shape


def later_stage_inflow(p: Parameters, T: Any) -> Any:
    """b(tau): the default inflow function of a stage after a cut."""
    return inflow_ratio(p, stage_time(p, T))


def geometry_margin(p: Parameters, Dp: Any) -> Any:
    """2 L_s + D_o - 2.33 D_p: the square roots of Eq 17 are real (l > D_p/2 and L_s > d/2) while
    this is positive."""
    return 2 * (slant_length(p, Dp) - Dp / 2)


def max_volume(p: Parameters) -> Any:
    """V_max = V(D_pmax), the volume at steady inflation (Eqs 14, 15, 27)."""
    return canopy_volume(p, steady_projected_diameter(p))


def included_mass(p: Parameters, a: Any) -> Any:
    """m_i = rho V_max (D_p / D_pmax)^3 (Eq 15), with (D_p/D_pmax)^2 = a / k."""
    return p.density * max_volume(p) * (a / p.steady_area_ratio) ** 1.5


def apparent_mass(p: Parameters, a: Any) -> Any:
    """m_a = 3/8 (D_p / D_pmax)^2 m_i (Eq 16)."""
    return APPARENT_MASS_FACTOR * (a / p.steady_area_ratio) * included_mass(p, a)


def physical_mass(p: Parameters) -> Any:
    """m_s + m_ss + m_p, the masses gravity acts on."""
    return p.load_mass + p.suspension_mass + p.parachute_mass


def total_mass(p: Parameters, a: Any) -> Any:
    """m_T = m_s + m_ss + m_p + m_i + m_a (Eq 26)."""
    return physical_mass(p) + included_mass(p, a) + apparent_mass(p, a)


def initial_drag_area(p: Parameters) -> Any:
    """(C_D S)_i = 0.01 C_Dp S_pmax (Eq 29); the 0.01 is ``initial_drag_fraction``."""
    return p.initial_drag_fraction * p.drag_coefficient * p.steady_area_ratio * nominal_area(p)


def canopy_drag_area(p: Parameters, a: Any) -> Any:
    """C_Dp pi D_p^2 / 4 = C_Dp S_o a (Eq 22)."""
    return p.drag_coefficient * nominal_area(p) * a


def steady_drag_area(p: Parameters) -> Any:
    """C_Dp S_pmax, the canopy's drag area at steady inflation."""
    return canopy_drag_area(p, p.steady_area_ratio)


def descent_speed(p: Parameters) -> Any:
    """The steady descent speed under the open canopy, the physical masses' weight against the
    drag of the state at T = 1 kept after full inflation: sqrt(2 m g / (rho [(C_D S)_s +
    C_Dp S_o a(1)])) (beyond the report: the phase after full inflation at its end)."""
    return ca.sqrt(
        2 * physical_mass(p) * p.gravity / (p.density * inflation_drag_area(p, area_ratio(p, 1.0)))
    )


def drag_only_drag_area(p: Parameters) -> Any:
    """(C_D S)_s + (C_D S)_i: the drag area while the parachute only drags (Eqs 20, 29)."""
    return p.load_drag_area + initial_drag_area(p)


def inflation_drag_area(p: Parameters, a: Any) -> Any:
    """(C_D S)_s + C_Dp pi D_p^2 / 4: the drag area during inflation (Eq 22)."""
    return p.load_drag_area + canopy_drag_area(p, a)


def drag_only_rates(p: Parameters, v: Any, theta: Any) -> tuple[Any, Any]:
    """dv/dt and dtheta/dt while the parachute only drags, 0 <= T < T_0 (Eqs 20, 21)."""
    drag_area = drag_only_drag_area(p)
    dv = p.gravity * ca.cos(theta) - p.density * v**2 * drag_area / (2 * physical_mass(p))
    dtheta = -p.gravity * ca.sin(theta) / v
    return dv, dtheta


def deceleration_time(p: Parameters) -> Any:
    """tau = 2 (m_s + m_ss + m_p) / (rho v_s [(C_D S)_s + (C_D S)_i]): Eq 20 without gravity gives
    v = v_s / (1 + t / tau)."""
    drag_area = drag_only_drag_area(p)
    return 2 * physical_mass(p) / (p.density * p.velocity * drag_area)


def turning_time(p: Parameters) -> float:
    """v_s / (g abs(sin theta_s)): the time scale of Eq 21's turn of the path at snatch; infinite
    where gravity lies along the path."""
    turning = abs(p.gravity * math.sin(p.angle))
    return p.velocity / turning if turning > 0 else math.inf


def inflation_rates(
    p: Parameters, v: Any, theta: Any, a: Any, added_mass_rate: Any, filling_time: Any
) -> tuple[Any, Any]:
    """dv/dt and dtheta/dt during inflation, T_0 <= T <= 1 (Eqs 22, 23); ``added_mass_rate`` is
    dm_i/dT + dm_a/dT (Eqs 15, 16)."""
    m_total = total_mass(p, a)
    share = physical_mass(p) / m_total
    drag_area = inflation_drag_area(p, a)
    dv = (
        share * p.gravity * ca.cos(theta)
        - p.density * v**2 * drag_area / (2 * m_total)
        - (v / m_total) * added_mass_rate / filling_time
    )
    dtheta = -share * p.gravity * ca.sin(theta) / v
    return dv, dtheta


def continuity_integrand(p: Parameters, T: Any, v: Any) -> Any:
    """(pi d^2 / 4) b(T) v, the integrand of Eq 27."""
    d = inlet_diameter(p, projected_diameter(p, area_ratio(p, T)))
    return inflow_through(d, inflow_ratio(p, T), v)


def inflow_through(skirt: Any, inflow: Any, v: Any) -> Any:
    """(pi d_s^2 / 4) b v: the volume flow through a skirt of diameter d_s (Eqs 5, 27)."""
    return math.pi * skirt**2 / 4 * inflow * v


def continuity_quadrature(p: Parameters, T: Any, weights: Any, v: Any) -> Any:
    """The integral of Eq 27 without its t_f, by a quadrature rule at a constant speed v: the sum
    of weights[i] (pi d^2 / 4) b(T[i]) v."""
    return ca.dot(ca.vertcat(*weights), continuity_integrand(p, ca.vertcat(*T), v))


def volume_to_fill(p: Parameters) -> Any:
    """V_max - V(T_0), the left side of Eq 27: the volume the inflow must bring in."""
    return max_volume(p) - canopy_volume(p, projected_diameter(p, area_ratio(p, p.drag_only_until)))


def filling_rate(p: Parameters, T: Any, v: Any, filling_time: Any) -> Any:
    """dQ/dT for Q(T) = t_f int_{T_0}^{T} (pi d^2/4) b v dT' / (V_max - V(T_0)), the share of
    Eq 27's volume brought in: Q(T_0) = 0, and Eq 27 says Q(1) = 1."""
    return filling_time * continuity_integrand(p, T, v) / volume_to_fill(p)


def net_inflow_velocity(p: Parameters, T: Any, volume_rate: Any, filling_time: Any) -> Any:
    """v_in* = (dV/dt) / (pi d^2 / 4) (Eqs 5, 19), dV/dt = (1/t_f) dV/dT; ``volume_rate`` is
    dV/dT of Eq 17 along a(T), by automatic differentiation in place of Eq 19."""
    d = inlet_diameter(p, projected_diameter(p, area_ratio(p, T)))
    return volume_rate / filling_time / (math.pi * d**2 / 4)


def opening_force(p: Parameters, theta: Any, dv_dt: Any) -> Any:
    """F = m_s (g cos(theta) - dv/dt) (Eq 28), the force at the load."""
    return p.load_mass * (p.gravity * ca.cos(theta) - dv_dt)


def tethered_force(p: Parameters, v: Any, drag_area: Any, added_mass_rate: Any, filling_time: Any) -> Any:
    """F = 0.5 rho v^2 (C_D S) + (v / t_f)(dm_i/dT + dm_a/dT): the force on the tether of a
    canopy held in a stream of constant speed v = v_s (model.md, a tethered canopy)."""
    return 0.5 * p.density * v**2 * drag_area + v / filling_time * added_mass_rate


def snatch_steady_drag(p: Parameters) -> Any:
    """0.5 rho v_s^2 C_Dp S_pmax: the steady canopy's drag at snatch speed."""
    return 0.5 * p.density * p.velocity**2 * steady_drag_area(p)


def opening_shock_factor(p: Parameters, max_force: Any) -> Any:
    """X = F_max / (0.5 rho v_s^2 C_Dp S_pmax): peak force over steady drag at snatch speed."""
    return max_force / snatch_steady_drag(p)
