"""Checks of a case's numbers that need the model: the area function stays positive, the canopy
shape of Eqs 17-18 stays real, and Eq 27 has air to bring in and inflow to bring it."""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np

from casadi_shock.errors import ProblemError
from casadi_shock.memo import built
from casadi_shock.physics import equations
from casadi_shock.physics.parameters import SCALARS, Parameters
from casadi_shock.physics.stages import Structure, stage_geometry
from casadi_shock.problem.sections import BOUNDS, _coefficients, _number

#: Gauss-Legendre points of the inflow check's quadrature of Eq 27.
INFLOW_CHECK_POINTS = 40


#: The limits (above, minimum, below, maximum) of each number of :class:`Parameters` given directly:
#: its problem-file input's, but the angle in radians, and gravity and C_Dp may be 0 (analytic limits).
PARAMETER_BOUNDS = {
    "load_mass": BOUNDS["load", "mass"][1],
    "suspension_mass": BOUNDS["parachute", "suspension_mass"][1],
    "parachute_mass": BOUNDS["parachute", "mass"][1],
    "load_drag_area": BOUNDS["load", "drag_area"][1],
    "diameter": BOUNDS["parachute", "diameter"][1],
    "line_length": BOUNDS["parachute", "line_length"][1],
    "density": BOUNDS["deployment", "density"][1],
    "velocity": BOUNDS["deployment", "velocity"][1],
    "angle": (None, 0.0, None, math.pi),
    "gravity": (None, 0.0, None, None),
    "drag_coefficient": (None, 0.0, None, None),
    "steady_area_ratio": BOUNDS["model", "steady_area_ratio"][1],
    "initial_drag_fraction": BOUNDS["model", "initial_drag_fraction"][1],
    "drag_only_until": BOUNDS["model", "drag_only_until"][1],
}


def check_numbers(params: Parameters) -> None:
    """Refuse Parameters given directly whose numbers a problem's sections would refuse: each
    a finite real within :data:`PARAMETER_BOUNDS`, ``tethered`` 0 or 1, each polynomial a
    non-empty list of them (TypeError for what is not Parameters)."""
    if not isinstance(params, Parameters):
        raise TypeError(f"expected Parameters, got {type(params).__name__}")
    for name, bounds in PARAMETER_BOUNDS.items():
        _number(f"parameters.{name}", getattr(params, name), bounds)
    if _number("parameters.tethered", params.tethered) not in (0.0, 1.0):
        raise ProblemError(f"parameters.tethered must be 0 or 1, got {params.tethered!r}")
    for name in ("area", "inflow"):
        if _coefficients(f"parameters.{name}", getattr(params, name)) is None:
            raise ProblemError(f"parameters.{name} must be a list of coefficients, got None")


def check_parameters(params: Parameters) -> None:
    """Refuse a case whose area, canopy shape or inflow leaves Eq 27 without a solution, or
    whose magnitudes double precision does not hold."""
    lowest, highest = _polynomial_extremes(tuple(params.area), params.drag_only_until)
    _check_area(params, lowest)
    _check_geometry(params, highest)
    _check_magnitudes(params)
    _check_inflow(params)


#: The range of magnitudes a case's dynamic pressure, drag scale, mass, volume and deceleration
#: may take: far beyond any parachute's, within which their products stay floats.
MAGNITUDES = (1e-100, 1e100)


def _check_magnitudes(params: Parameters) -> None:
    """Each scale of the case within MAGNITUDES: beyond them a float overflows or underflows, and
    the case would pass for a stalled load or a canopy with no inflow."""
    v = float(params.velocity)  # a product of floats goes to inf, where a power raises
    pressure = 0.5 * params.density * v * v
    try:
        area, volume = float(equations.nominal_area(params)), float(equations.max_volume(params))
    except OverflowError:  # their powers of D_o
        area = volume = math.inf
    drag = pressure * max(area, params.load_drag_area)
    scales = {
        "the dynamic pressure at snatch, rho v_s^2 / 2": pressure,
        "the drag scale at snatch, rho v_s^2 max(S_o, (C_D S)_s) / 2": drag,
        "the canopy's volume when full": volume,
    }
    if not params.tethered:  # a tethered canopy's load has no mass to speak of: it is held
        mass = float(equations.physical_mass(params))
        scales["the mass, m_s + m_ss + m_p"] = mass
        scales["the deceleration scale at snatch, that drag over m"] = drag / mass if mass > 0 else math.inf
    low, high = MAGNITUDES
    for what, value in scales.items():
        if not low <= value <= high:
            raise ProblemError(
                f"the inputs' magnitudes are out of any parachute's range: {what} comes out as"
                f" {value:.3g}, where from {low:g} to {high:g} is worked with"
            )


@functools.lru_cache(maxsize=256)
def _polynomial_extremes(area: tuple[float, ...], T0: float) -> tuple[float, float]:
    """Minimum and maximum of a(T) on [T_0, 1], at the ends or where a'(T) = 0."""
    a = np.polynomial.Polynomial(area)
    with np.errstate(over="ignore", invalid="ignore"):
        slope = a.deriv()
    if not np.all(np.isfinite(slope.coef)):  # its roots could not be found
        largest = max(abs(c) for c in area)
        raise ProblemError(f"inflation.area: a coefficient is too large to work with, {largest:g}")
    candidates = [T0, 1.0]
    for root in slope.roots():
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


@built(64)
def _inflow_checks(n_coefficients: int) -> tuple[ca.Function, np.ndarray]:
    """p -> (Eq 27's inflow integral at unit speed by Gauss-Legendre, V_max - V(T_0)), and the
    entries of p they depend on."""
    P, p = Parameters.symbolic(n_coefficients)
    nodes, weights = np.polynomial.legendre.leggauss(INFLOW_CHECK_POINTS)
    T0 = P.drag_only_until
    T = [T0 + (1 - T0) * (x + 1) / 2 for x in nodes]
    integral = equations.continuity_quadrature(P, T, [(1 - T0) / 2 * w for w in weights], 1.0)
    # no cse: every cold command builds this but calls it once per distinct case
    outputs = ca.vertcat(integral, equations.volume_to_fill(P))
    # sorted by hand: np.unique imports numpy.ma, slow to import and otherwise unused by a cold command
    depends = np.array(sorted(set(ca.jacobian_sparsity(outputs, p).get_col())), dtype=int)
    return ca.Function("inflow_checks", [p], [outputs]), depends


#: Points per stage at which a staged case's geometry is checked, and how closely a given stage
#: function must start and end at the area ratios of its stage (a share of the ratio).
STAGE_CHECK_POINTS = 401
STAGE_AREA_MATCH = 1e-3


def check_stages(structure: Structure, p: np.ndarray) -> None:
    """Refuse a reefed case whose stages leave a continuity equation without a solution or the
    canopy without a shape (the bad input of docs/explanation/model.md, reefed stages)."""
    T = np.linspace(0.0, 1.0, STAGE_CHECK_POINTS)
    values = np.asarray(stage_geometry(structure)(ca.DM(T).T, p))
    lines = structure.n_lines
    stages = values[2 * lines :].reshape(lines + 1, 5, -1)
    diameter = np.array([p[structure.line_index(i, "line_length")] for i in range(lines)]) / math.pi
    ratios = [p[structure.line_index(i, "area_ratio")] for i in range(lines)]
    ratios.append(p[SCALARS.index("steady_area_ratio")])
    for stage in range(lines + 1):
        area, _, _, _, start = stages[stage]
        _check_stage_area(structure, stage, T, area, T >= start[0], ratios)
    for stage in range(lines):  # the canopy's shape before the volumes it gives
        gap, margin = values[2 * stage], values[2 * stage + 1]
        _check_line(stage, T, gap, margin, stages[stage, 4, 0], diameter[stage])
    for stage in range(lines + 1):
        area, inflow, inlet_area, to_fill, start = stages[stage]
        inside = T >= start[0]
        key = f"reefing.{stage + 1}" if stage < lines else "inflation"
        flux = np.trapezoid((inlet_area * inflow)[inside], T[inside])
        if not flux > 0 or not to_fill[0] > 0:
            raise ProblemError(
                f"{key}: the stage's continuity equation has no solution (its inflow integral is"
                f" {flux:.3g}, its volume to fill {to_fill[0]:.4g})"
            )


def _check_stage_area(structure, stage, T, area, inside, ratios) -> None:
    key = f"reefing.{stage + 1}.area" if stage < structure.n_lines else "inflation.area"
    if not np.all(area[inside] > 0):
        raise ProblemError(f"{key}: the stage's area function must stay positive")
    given = structure.final_given if stage == structure.n_lines else structure.given[stage][0]
    if not given:
        return
    ends = [(1.0, ratios[stage], "end")]
    if stage > 0:
        ends.append((0.0, ratios[stage - 1], "start"))
    for at, target, word in ends:
        found = area[0] if at == 0.0 else area[-1]
        if abs(found - target) > STAGE_AREA_MATCH * target:
            raise ProblemError(
                f"{key}: the stage's area function must {word} at {target:g} where the stage does,"
                f" it gives {found:.6g} at T = {at:g}"
            )


def _check_line(stage: int, T, gap, margin, start: float, diameter: float) -> None:
    key = f"reefing.{stage + 1}.line_length"
    inside = T >= start
    if not gap[-1] > 0:
        raise ProblemError(
            f"{key}: the reefing line is never taut: its circle d_r = L_r/pi = {diameter:.4g} is at"
            f" or above Eq 18's skirt diameter {diameter + gap[-1]:.4g} at the reefed area"
        )
    if gap[inside][0] >= 0:  # on the line from the start of the stage's inflation
        if not np.all(gap[inside] >= 0):
            raise ProblemError(f"{key}: the skirt leaves the reefing line's circle after its stage's start")
    else:
        crossings = np.count_nonzero(np.diff(np.sign(gap[inside])) != 0)
        if crossings != 1:
            raise ProblemError(f"{key}: the skirt meets the line's circle {crossings} times, not once")
    taut = inside & (gap >= 0)
    if not np.all(margin[taut] > 0):
        raise ProblemError(
            f"{key}: the reefed canopy has no real shape: the cloth from the skirt on the line to"
            " the widest circle is too short for the frustum of the model's V(D_p; d_s)"
        )


def taut_at_start(structure: Structure, p: np.ndarray) -> tuple[bool, ...]:
    """Per reefing line: is the skirt on the line from the start of its stage's inflation?"""
    geometry = stage_geometry(structure)
    lines = structure.n_lines
    out = []
    for stage in range(lines):
        start = float(p[SCALARS.index("drag_only_until")]) if stage == 0 else 0.0
        out.append(bool(float(np.asarray(geometry(start, p)).ravel()[2 * stage]) >= 0))
    return tuple(out)
