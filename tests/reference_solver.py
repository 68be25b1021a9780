"""Independent reference solver for the opening-shock model, used by the tests.

This is an independent reference implementation, written from ``MODEL.md`` (the
project's reading of Heinrich, Noreen and Saari, *A Parachute Opening Shock
Theory Based on Non-Linear Time Histories of Inflow Velocity and Projected
Area*, Technical Report 75-10 AMEL, 1975) without looking at the package's code.
It uses only numpy and scipy: the motion (Eqs 20-23) is integrated with
``scipy.integrate.solve_ivp`` (DOP853, tight tolerances), the filling time t_f
is the root of the continuity residual (Eq 27) found with
``scipy.optimize.brentq``, and the peak force (Eq 28) is refined as a root of
its time derivative.  The tests compare the main solver against it.
"""

import math

import numpy as np
from numpy.polynomial import polynomial as npoly
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq

_CROWN_VOLUME = 0.661  # Eq 17
_CROWN_DEPTH = 0.665  # Eqs 17, 18
_PHASE1_SAMPLES = 401
_PHASE2_SAMPLES = 4001
_MAX_BRACKET_STEPS = 60
_MAX_STIFFNESS = 1e6  # longest t_f, in units of the full-canopy deceleration time


def _horner(coeffs, x):
    """Evaluate a polynomial given in ascending powers.

    Parameters
    ----------
    coeffs : sequence of float
        Coefficients, constant term first.
    x : float or numpy.ndarray
        Abscissa; only arithmetic is used, so floats stay floats.

    Returns
    -------
    float or numpy.ndarray
        The polynomial's value at ``x``.
    """
    result = 0.0
    for c in reversed(coeffs):
        result = result * x + c
    return result


class _Model:
    """System data and the model's equations, in the case's own units.

    Parameters
    ----------
    case : dict
        The case, with the keys documented in :func:`reference_solve`.
    """

    def __init__(self, case):
        self.m_s = float(case["load_mass"])
        self.m_phys = self.m_s + float(case["suspension_mass"]) + float(case["parachute_mass"])
        self.cds_s = float(case["load_drag_area"])
        self.D_o = float(case["diameter"])
        self.L_s = float(case["line_length"])
        self.rho = float(case["density"])
        self.v_s = float(case["velocity"])
        self.theta_s = float(case["angle"])
        self.g = float(case["gravity"])
        self.C_Dp = float(case["drag_coefficient"])
        self.k = float(case["steady_area_ratio"])
        self.T_0 = float(case["drag_only_until"])
        self.area = [float(c) for c in case["area"]]
        self.area_slope = [float(c) for c in npoly.polyder(self.area)]
        self.inflow = [float(c) for c in case["inflow"]]

        self.S_o = math.pi * self.D_o**2 / 4.0
        cds_i = float(case["initial_drag_fraction"]) * self.C_Dp * self.k * self.S_o  # Eq 29
        self.drag_only_rate = self.rho * (self.cds_s + cds_i) / (2.0 * self.m_phys)
        self.deceleration_rate = (
            self.rho * self.v_s * (self.cds_s + self.C_Dp * self.k * self.S_o) / (2.0 * self.m_phys)
        )
        self._validate()
        self.V_max = self.volume(self.D_o * math.sqrt(self.k))
        self.delta_V = self.V_max - self.volume(self.D_o * math.sqrt(_horner(self.area, self.T_0)))
        if self.delta_V <= 0.0:
            raise ValueError("V_max - V(T_0) must be positive for Eq 27 to have a root")

    def _validate(self):
        """Check the inputs the equations need to stay real and finite.

        Raises
        ------
        ValueError
            If a(T) is not positive on [T_0, 1], or the cone of Eq 17 breaks
            (l > D_p/2, equivalently L_s > d/2) somewhere on [T_0, 1] or at
            steady inflation.
        """
        if not 0.0 < self.T_0 < 1.0:
            raise ValueError(f"drag_only_until must lie in (0, 1), got {self.T_0}")
        if self.m_phys <= 0.0 or self.v_s <= 0.0 or self.k <= 0.0:
            raise ValueError("masses, snatch velocity and steady_area_ratio must be positive")
        critical = [
            r.real for r in npoly.polyroots(self.area_slope) if abs(r.imag) < 1e-6 and self.T_0 < r.real < 1.0
        ]
        values = [_horner(self.area, T) for T in (self.T_0, 1.0, *critical)]
        if min(values) <= 0.0:
            raise ValueError("the area function a(T) must be positive on [T_0, 1]")
        # l > D_p/2 and L_s > d/2 both reduce to 2.33 D_p < 2 L_s + D_o.
        a_limit = ((2.0 * self.L_s + self.D_o) / ((1.0 + 2.0 * _CROWN_DEPTH) * self.D_o)) ** 2
        if max(max(values), self.k) >= a_limit:
            raise ValueError("canopy geometry (Eqs 17, 18) is not real: D_p too large for L_s")

    def inlet_diameter(self, D_p):
        """Return the inlet diameter d (Eq 18, with l = L_s + D_o/2 - 0.665 D_p)."""
        return self.L_s * D_p / (self.L_s + 0.5 * self.D_o - _CROWN_DEPTH * D_p)

    def volume(self, D_p):
        """Return the canopy volume V(D_p) of Eq 17."""
        slant = self.L_s + 0.5 * self.D_o - _CROWN_DEPTH * D_p
        d = self.L_s * D_p / slant
        return (
            math.pi
            / 12.0
            * (
                _CROWN_VOLUME * D_p**3
                + D_p**2 * math.sqrt(slant**2 - D_p**2 / 4.0)
                - d**2 * math.sqrt(self.L_s**2 - d**2 / 4.0)
            )
        )

    def inlet_area(self, T):
        """Return the inlet area pi d^2 / 4 at dimensionless time T."""
        d = self.inlet_diameter(self.D_o * _horner(self.area, T) ** 0.5)
        return 0.25 * math.pi * d * d

    def drag_only_accel(self, v, cos_theta):
        """Return dv/dt of the drag-only period (Eq 20)."""
        return self.g * cos_theta - self.drag_only_rate * v * v

    def inflation_accel(self, T, v, cos_theta, t_f):
        """Return the total mass and dv/dt of the inflation period.

        Parameters
        ----------
        T : float or numpy.ndarray
            Dimensionless time, T_0 <= T <= 1.
        v : float or numpy.ndarray
            Velocity.
        cos_theta : float or numpy.ndarray
            Cosine of the trajectory angle.
        t_f : float
            Filling time.

        Returns
        -------
        m_T : float or numpy.ndarray
            Total mass m_phys + m_i + m_a (Eq 26).
        dvdt : float or numpy.ndarray
            Real-time acceleration of Eq 22.
        """
        a = _horner(self.area, T)
        r = a / self.k  # (D_p / D_pmax)^2
        m_ref = self.rho * self.V_max
        m_i = m_ref * r**1.5  # Eq 15
        m_a = 0.375 * r * m_i  # Eq 16
        m_T = self.m_phys + m_i + m_a  # Eq 26
        # d(m_i + m_a)/dT by the chain rule through r = a/k.
        dm_dT = m_ref * (1.5 * r**0.5 + 0.9375 * r**1.5) * _horner(self.area_slope, T) / self.k
        drag = 0.5 * self.rho * v * v * (self.cds_s + self.C_Dp * self.S_o * a)
        dvdt = (self.m_phys * self.g * cos_theta - drag - v * dm_dT / t_f) / m_T  # Eq 22
        return m_T, dvdt

    def rhs_drag_only(self, T, y, t_f):
        """Right-hand side in T of Eqs 20, 21 for the state (v, theta)."""
        v, theta = y.tolist()
        return (t_f * self.drag_only_accel(v, math.cos(theta)), -t_f * self.g * math.sin(theta) / v)

    def rhs_inflation(self, T, y, t_f):
        """Right-hand side in T of Eqs 22, 23 and of the Eq 27 integrand.

        The state is (v, theta, I) with dI/dT = (pi d^2/4) b(T) v.
        """
        v, theta, _ = y.tolist()
        m_T, dvdt = self.inflation_accel(T, v, math.cos(theta), t_f)
        return (
            t_f * dvdt,
            -t_f * self.m_phys * self.g * math.sin(theta) / (m_T * v),  # Eq 23
            self.inlet_area(T) * _horner(self.inflow, T) * v,
        )

    def force_drag_only(self, v, theta):
        """Return the force of Eq 28 during the drag-only period."""
        return self.m_s * (self.g * np.cos(theta) - self.drag_only_accel(v, np.cos(theta)))

    def force_inflation(self, T, v, theta, t_f):
        """Return the force of Eq 28 during inflation."""
        _, dvdt = self.inflation_accel(T, v, np.cos(theta), t_f)
        return self.m_s * (self.g * np.cos(theta) - dvdt)


def _integrate(model, t_f, rtol, dense):
    """Integrate both phases for a given filling time.

    Parameters
    ----------
    model : _Model
        The system.
    t_f : float
        Filling time.
    rtol : float
        Relative tolerance of ``solve_ivp``.
    dense : bool
        Whether to keep dense output.

    Returns
    -------
    tuple of scipy.integrate.OdeResult
        The drag-only solution on [0, T_0] and the inflation solution on
        [T_0, 1]; the latter's last state holds v(1), theta(1) and I(1).

    Raises
    ------
    ValueError
        If an integration fails.
    """
    atol = 1e-3 * rtol * np.array([model.v_s, 1.0, model.delta_V / t_f])
    options = dict(method="DOP853", rtol=rtol, args=(t_f,), dense_output=dense)
    drag_only = solve_ivp(
        model.rhs_drag_only, (0.0, model.T_0), [model.v_s, model.theta_s], atol=atol[:2], **options
    )
    if not drag_only.success:
        raise ValueError(f"drag-only integration failed for t_f={t_f}: {drag_only.message}")
    start = [*drag_only.y[:, -1], 0.0]  # v and theta continuous at T_0
    inflation = solve_ivp(model.rhs_inflation, (model.T_0, 1.0), start, atol=atol, **options)
    if not inflation.success:
        raise ValueError(f"inflation integration failed for t_f={t_f}: {inflation.message}")
    return drag_only, inflation


def _residual(model, t_f, rtol):
    """Return the Eq 27 residual t_f * I(1) - (V_max - V(T_0))."""
    _, inflation = _integrate(model, t_f, rtol, dense=False)
    return t_f * inflation.y[2, -1] - model.delta_V


def _bracket(model, rtol):
    """Bracket the filling time between two sign changes of the residual.

    Starts from t_f0 = (V_max - V(T_0)) / (v_s * integral (pi d^2/4) b dT),
    the root at constant velocity, and doubles or halves it.  A t_f longer
    than ``_MAX_STIFFNESS`` times the deceleration time
    2 m_phys / (rho v_s [(C_D S)_s + C_Dp k S_o]) is not tried: the motion
    would be stiff and the opening unphysical.

    Returns
    -------
    tuple of float
        (low, high) with residuals of opposite signs (or one zero).

    Raises
    ------
    ValueError
        If the inflow gives no net inflow or no sign change is found.
    """
    flux, _ = quad(
        lambda T: model.inlet_area(T) * _horner(model.inflow, T), model.T_0, 1.0, epsrel=1e-10, limit=200
    )
    if flux <= 0.0:
        raise ValueError("integral of (pi d^2/4) b(T) over [T_0, 1] must be positive")
    guess = model.delta_V / (model.v_s * flux)
    longest = _MAX_STIFFNESS / model.deceleration_rate
    failure = ValueError(
        f"could not bracket the filling time (Eq 27) from t_f0={guess:.6g} "
        f"between t_f0/2**{_MAX_BRACKET_STEPS} and {longest:.6g} "
        f"({_MAX_STIFFNESS:g} deceleration times)"
    )
    if not guess <= longest:
        raise failure
    t_f, residual = guess, _residual(model, guess, rtol)
    factor = 2.0 if residual < 0.0 else 0.5
    for _ in range(_MAX_BRACKET_STEPS):
        t_next = factor * t_f
        if t_next > longest:
            break
        residual_next = _residual(model, t_next, rtol)
        if residual * residual_next <= 0.0:
            return min(t_f, t_next), max(t_f, t_next)
        t_f, residual = t_next, residual_next
    raise failure


def _history(model, drag_only, inflation, t_f):
    """Build the callable T -> dict(v, theta, force) from the dense outputs."""

    def history(T):
        T_arr = np.asarray(T, dtype=float)
        if np.any((T_arr < 0.0) | (T_arr > 1.0)):
            raise ValueError("history is defined for 0 <= T <= 1 only")
        v1, th1 = drag_only.sol(np.clip(T_arr, 0.0, model.T_0))
        v2, th2, _ = inflation.sol(np.clip(T_arr, model.T_0, 1.0))
        in_drag_only = T_arr < model.T_0
        out = dict(
            v=np.where(in_drag_only, v1, v2),
            theta=np.where(in_drag_only, th1, th2),
            force=np.where(
                in_drag_only, model.force_drag_only(v1, th1), model.force_inflation(T_arr, v2, th2, t_f)
            ),
        )
        return {key: float(val) for key, val in out.items()} if T_arr.ndim == 0 else out

    return history


def _phase_peak(phase, rhs, force, t_f, samples):
    """Return (F, T) at the largest force of one phase.

    Samples the force on a uniform grid over the phase (endpoints included)
    and, unless the best sample is an endpoint where the force decreases
    inwards, refines it as the root of dF/dT between its neighbours.  dF/dT is
    the force's derivative along the trajectory, taken by a complex step in
    (T, v, theta) in the direction (1, dv/dT, dtheta/dT).

    Parameters
    ----------
    phase : scipy.integrate.OdeResult
        A solution with dense output; its first two states are v and theta.
    rhs : callable
        The phase's right-hand side rhs(T, y, t_f) in T.
    force : callable
        force(T, v, theta) of Eq 28 in the phase; arithmetic and numpy only,
        so that it accepts complex arguments.
    t_f : float
        Filling time.
    samples : int
        Number of grid points.

    Returns
    -------
    tuple of float
        The peak force and its dimensionless time.
    """
    step = 1e-30

    def force_at(T):
        v, theta = phase.sol(T)[:2]
        return force(T, v, theta)

    def slope(T):
        y = phase.sol(T)
        dv, dtheta = rhs(T, y, t_f)[:2]
        return force(T + 1j * step, y[0] + 1j * step * dv, y[1] + 1j * step * dtheta).imag / step

    grid = np.linspace(phase.t[0], phase.t[-1], samples)
    values = force_at(grid)
    i = int(np.argmax(values))
    low, high = grid[max(i - 1, 0)], grid[min(i + 1, samples - 1)]
    if (i == 0 and slope(low) <= 0.0) or (i == samples - 1 and slope(high) >= 0.0):
        return float(values[i]), float(grid[i])
    T_peak = brentq(slope, low, high, xtol=1e-15, rtol=1e-14)
    return float(force_at(T_peak)), T_peak


def reference_solve(case: dict, rtol: float = 1e-12) -> dict:
    """Solve one opening with Eqs 15-29 of the report, as read in MODEL.md.

    Parameters
    ----------
    case : dict
        Inputs in one consistent unit system: ``load_mass`` (m_s),
        ``suspension_mass`` (m_ss), ``parachute_mass`` (m_p),
        ``load_drag_area`` ((C_D S)_s), ``diameter`` (D_o), ``line_length``
        (L_s), ``density`` (rho), ``velocity`` (v_s), ``angle`` (theta_s in
        radians from the downward vertical), ``gravity`` (g),
        ``drag_coefficient`` (C_Dp), ``steady_area_ratio`` (k),
        ``initial_drag_fraction`` (0.01 in Eq 29), ``drag_only_until``
        (T_0, 0 < T_0 < 1), ``area`` and ``inflow`` (coefficients of a(T) and
        b(T) in ascending powers of T).
    rtol : float, optional
        Relative tolerance of the integrations.

    Returns
    -------
    dict
        ``filling_time`` (t_f), ``max_force`` (F_max of Eq 28 over
        0 <= T <= 1, F(T_0+) included), ``time_of_max_force`` (t_f times the
        T of F_max), ``final_velocity`` (v at T = 1),
        ``opening_shock_factor`` (F_max / (0.5 rho v_s^2 C_Dp k S_o)) and
        ``history``, a callable T -> dict(v=..., theta=..., force=...) for
        scalar or array T in [0, 1].

    Raises
    ------
    ValueError
        For inputs outside the model's domain, or if Eq 27 cannot be solved.
    """
    model = _Model(case)
    low, high = _bracket(model, rtol)
    t_f = brentq(lambda t: _residual(model, t, rtol), low, high, xtol=1e-14 * low, rtol=1e-13)
    drag_only, inflation = _integrate(model, t_f, rtol, dense=True)

    F_max, T_max = max(
        _phase_peak(
            drag_only,
            model.rhs_drag_only,
            lambda T, v, theta: model.force_drag_only(v, theta),
            t_f,
            _PHASE1_SAMPLES,
        ),
        _phase_peak(
            inflation,
            model.rhs_inflation,
            lambda T, v, theta: model.force_inflation(T, v, theta, t_f),
            t_f,
            _PHASE2_SAMPLES,
        ),
    )
    return dict(
        filling_time=t_f,
        max_force=F_max,
        time_of_max_force=t_f * T_max,
        final_velocity=float(inflation.y[0, -1]),
        opening_shock_factor=F_max / (0.5 * model.rho * model.v_s**2 * model.C_Dp * model.k * model.S_o),
        history=_history(model, drag_only, inflation, t_f),
    )


def reference_tethered(case: dict) -> dict:
    """Solve the opening of a tethered canopy (MODEL.md, "Extensions beyond the report").

    The canopy is held in a stream of constant speed: v = v_s throughout, so Eq 27 gives t_f in
    closed form, t_f = (V_max - V(T_0)) / (v_s * integral T_0..1 of (pi d^2/4) b dT), and the
    force on the tether is 0.5 rho v_s^2 (C_D S)(T) + (v_s / t_f) d(m_i + m_a)/dT, with the
    drag-only period's (C_D S)_s + (C_D S)_i before T_0.

    Parameters
    ----------
    case : dict
        As for :func:`reference_solve` (the angle and the load's mass play no part).

    Returns
    -------
    dict
        ``filling_time``, ``max_force``, ``time_of_max_force`` and ``force``, a callable T ->
        the force at T in [0, 1].
    """
    model = _Model(case)
    flux, _ = quad(
        lambda T: model.inlet_area(T) * _horner(model.inflow, T), model.T_0, 1.0, epsrel=1e-13, limit=200
    )
    t_f = model.delta_V / (model.v_s * flux)
    pressure = 0.5 * model.rho * model.v_s**2
    cds_i = float(case["initial_drag_fraction"]) * model.C_Dp * model.k * model.S_o  # Eq 29
    m_ref = model.rho * model.V_max

    def inflating(T):
        a = _horner(model.area, T)
        r = a / model.k
        dm_dT = m_ref * (1.5 * r**0.5 + 0.9375 * r**1.5) * _horner(model.area_slope, T) / model.k
        return pressure * (model.cds_s + model.C_Dp * model.S_o * a) + model.v_s / t_f * dm_dT

    def force(T):
        T = np.asarray(T, dtype=float)
        return np.where(T < model.T_0, pressure * (model.cds_s + cds_i), inflating(T))

    grid = np.linspace(model.T_0, 1.0, _PHASE2_SAMPLES)
    values = inflating(grid)
    i = int(np.argmax(values))
    T_peak = grid[i]
    if 0 < i < _PHASE2_SAMPLES - 1:
        step = 1e-30
        T_peak = brentq(lambda T: inflating(T + 1j * step).imag / step, grid[i - 1], grid[i + 1], xtol=1e-15)
    F_max = float(inflating(T_peak))
    if pressure * (model.cds_s + cds_i) > F_max:
        F_max, T_peak = pressure * (model.cds_s + cds_i), 0.0
    return dict(filling_time=t_f, max_force=F_max, time_of_max_force=t_f * T_peak, force=force)
