"""Independent reference solver for the opening-shock model, used by the tests.

This is an independent reference implementation, written from ``docs/explanation/model.md`` (the
project's reading of Heinrich, Noreen and Saari, *A Parachute Opening Shock
Theory Based on Non-Linear Time Histories of Inflow Velocity and Projected
Area*, Technical Report 75-10 AMEL, 1975) without looking at the package's code.
It uses only numpy and scipy: the motion (Eqs 20-23) is integrated with
``scipy.integrate.solve_ivp`` (DOP853, tight tolerances), the filling time t_f
is the root of the continuity residual (Eq 27) found with
``scipy.optimize.brentq``, and the peak force (Eq 28) is refined as a root of
its time derivative.  The tests compare the main solver against it.

``reference_staged`` extends it to reefed openings (docs/explanation/model.md, "Reefed stages"): a chain of
inflation stages and holds, each inflation with its own filling time and continuity equation; and
to the open canopy after full inflation ("After full inflation"), run on to a given time.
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
_KINK_GRID = 2001  # grid that brackets the instants where a reefed skirt meets its line


def _area_values(area, slope, T_lo):
    """Return a(T) at T_lo, at 1 and at its stationary points in between."""
    critical = [r.real for r in npoly.polyroots(slope) if abs(r.imag) < 1e-6 and T_lo < r.real < 1.0]
    return [_horner(area, T) for T in (T_lo, 1.0, *critical)]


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
        self.cds_i = float(case["initial_drag_fraction"]) * self.C_Dp * self.k * self.S_o  # Eq 29
        self.drag_only_rate = self.rho * (self.cds_s + self.cds_i) / (2.0 * self.m_phys)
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
        values = _area_values(self.area, self.area_slope, self.T_0)
        if min(values) <= 0.0:
            raise ValueError("the area function a(T) must be positive on [T_0, 1]")
        if max(max(values), self.k) >= self.area_limit():
            raise ValueError("canopy geometry (Eqs 17, 18) is not real: D_p too large for L_s")

    def area_limit(self):
        """Return the area ratio at which the cone of Eq 17 breaks.

        l > D_p/2 and L_s > d/2 both reduce to 2.33 D_p < 2 L_s + D_o.
        """
        return ((2.0 * self.L_s + self.D_o) / ((1.0 + 2.0 * _CROWN_DEPTH) * self.D_o)) ** 2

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

    def skirt_diameter(self, T):
        """Return the skirt diameter at dimensionless time T: Eq 18's d."""
        return self.inlet_diameter(self.D_o * _horner(self.area, T) ** 0.5)

    def inlet_area(self, T):
        """Return the inlet area pi d^2 / 4 at dimensionless time T."""
        d = self.skirt_diameter(T)
        return 0.25 * math.pi * d * d

    def drag_only_accel(self, v, cos_theta):
        """Return dv/dt of the drag-only period (Eq 20)."""
        return self.g * cos_theta - self.drag_only_rate * v * v

    def masses(self, T):
        """Return a(T), the total mass m_T (Eq 26) and d(m_i + m_a)/dT at T."""
        a = _horner(self.area, T)
        r = a / self.k  # (D_p / D_pmax)^2
        m_ref = self.rho * self.V_max
        m_i = m_ref * r**1.5  # Eq 15
        m_a = 0.375 * r * m_i  # Eq 16
        m_T = self.m_phys + m_i + m_a  # Eq 26
        # d(m_i + m_a)/dT by the chain rule through r = a/k.
        dm_dT = m_ref * (1.5 * r**0.5 + 0.9375 * r**1.5) * _horner(self.area_slope, T) / self.k
        return a, m_T, dm_dT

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
        a, m_T, dm_dT = self.masses(T)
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
    return _expand_bracket(
        lambda t_f: _residual(model, t_f, rtol),
        model.delta_V / (model.v_s * flux),
        _MAX_STIFFNESS / model.deceleration_rate,
    )


def _expand_bracket(residual, guess, longest):
    """Bracket a filling time by doubling or halving a guess.

    Parameters
    ----------
    residual : callable
        The continuity residual t_f -> t_f * I(1) - Delta V.
    guess : float
        The first trial, the root at constant velocity.
    longest : float
        The longest filling time tried.

    Returns
    -------
    tuple of float
        (low, high) with residuals of opposite signs (or one zero).

    Raises
    ------
    ValueError
        If no sign change is found.
    """
    failure = ValueError(
        f"could not bracket the filling time (Eq 27) from t_f0={guess:.6g} "
        f"between t_f0/2**{_MAX_BRACKET_STEPS} and {longest:.6g} "
        f"({_MAX_STIFFNESS:g} deceleration times)"
    )
    if not guess <= longest:
        raise failure
    t_f, value = guess, residual(guess)
    factor = 2.0 if value < 0.0 else 0.5
    for _ in range(_MAX_BRACKET_STEPS):
        t_next = factor * t_f
        if t_next > longest:
            break
        value_next = residual(t_next)
        if value * value_next <= 0.0:
            return min(t_f, t_next), max(t_f, t_next)
        t_f, value = t_next, value_next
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
    if slope(low) * slope(high) > 0.0:  # flat to rounding between its neighbours: no root to refine
        return float(values[i]), float(grid[i])
    T_peak = brentq(slope, low, high, xtol=1e-15, rtol=1e-14)
    return float(force_at(T_peak)), T_peak


def reference_solve(case: dict, rtol: float = 1e-12) -> dict:
    """Solve one opening with Eqs 15-29 of the report, as read in docs/explanation/model.md.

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
    """Solve the opening of a tethered canopy (docs/explanation/model.md, "Extensions beyond the report").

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

    def inflating(T):
        a, _, dm_dT = model.masses(T)
        return pressure * (model.cds_s + model.C_Dp * model.S_o * a) + model.v_s / t_f * dm_dT

    def force(T):
        T = np.asarray(T, dtype=float)
        return np.where(T < model.T_0, pressure * (model.cds_s + model.cds_i), inflating(T))

    grid = np.linspace(model.T_0, 1.0, _PHASE2_SAMPLES)
    values = inflating(grid)
    i = int(np.argmax(values))
    T_peak = grid[i]
    if 0 < i < _PHASE2_SAMPLES - 1:
        step = 1e-30
        T_peak = brentq(lambda T: inflating(T + 1j * step).imag / step, grid[i - 1], grid[i + 1], xtol=1e-15)
    F_max = float(inflating(T_peak))
    if pressure * (model.cds_s + model.cds_i) > F_max:
        F_max, T_peak = pressure * (model.cds_s + model.cds_i), 0.0
    return dict(filling_time=t_f, max_force=F_max, time_of_max_force=t_f * T_peak, force=force)


# Reefed stages (docs/explanation/model.md, "Extensions beyond the report").


class _Stage(_Model):
    """The equations of one stage of a reefed opening.

    Shares the whole canopy's data with a :class:`_Model` (V_max, the masses' scale, Eq 29's
    (C_D S)_i) and replaces the stage functions: T is the stage's own dimensionless time, and a
    reefed skirt follows Eq 18 until it reaches the reefing line's circle, d_s = min(d, d_r).

    Parameters
    ----------
    model : _Model
        The whole canopy.
    area, inflow : sequence of float
        The stage's a(T) and b(T), ascending powers of T.
    skirt_limit : float or None
        The reefing line's diameter d_r = L_r / pi; None for the disreef stage.
    """

    def __init__(self, model, area, inflow, skirt_limit=None):
        vars(self).update(vars(model))
        self.area = [float(c) for c in area]
        self.area_slope = [float(c) for c in npoly.polyder(self.area)]
        self.inflow = [float(c) for c in inflow]
        self.skirt_limit = skirt_limit

    def skirt(self, D_p):
        """Return the skirt diameter d_s = min(Eq 18's d, d_r) at projected diameter D_p."""
        d = self.inlet_diameter(D_p)
        return d if self.skirt_limit is None else min(d, self.skirt_limit)

    def skirt_diameter(self, T):
        """Return the skirt diameter at the stage's dimensionless time T."""
        return self.skirt(self.D_o * _horner(self.area, T) ** 0.5)

    def volume(self, D_p):
        """Return the canopy volume at D_p: Eq 17, or V(D_p; d_r) once the skirt is held."""
        d_s = self.skirt(D_p)
        if d_s == self.inlet_diameter(D_p):
            return _Model.volume(self, D_p)
        return self.frustum_volume(D_p, d_s)

    def frustum_volume(self, D_p, d_s):
        """Return V(D_p; d_s), the crown plus the frustum from the skirt to the widest circle.

        Raises
        ------
        ValueError
            If the frustum's height h = sqrt(s^2 - (D_p - d_s)^2/4) is imaginary.
        """
        slant = 0.5 * self.D_o - _CROWN_DEPTH * D_p  # s = l - L_s
        height_sq = slant**2 - 0.25 * (D_p - d_s) ** 2
        if height_sq < 0.0:
            raise ValueError(
                f"the reefed skirt's frustum is not real (imaginary h) at D_p={D_p:.6g}, d_s={d_s:.6g}"
            )
        return (
            math.pi / 12.0 * (_CROWN_VOLUME * D_p**3 + math.sqrt(height_sq) * (D_p**2 + D_p * d_s + d_s**2))
        )

    def kinks(self, T_begin):
        """Return the T in (T_begin, 1) where Eq 18's d crosses d_r, and whether d_s = d_r at T_begin.

        Eq 18's d grows with D_p, so the crossings are those of a(T) through the area ratio at
        which d = d_r; each is bracketed on a grid and found by brentq.
        """
        if self.skirt_limit is None:
            return [], False
        d_r = self.skirt_limit
        a_r = (d_r * (self.L_s + 0.5 * self.D_o) / ((self.L_s + _CROWN_DEPTH * d_r) * self.D_o)) ** 2
        grid = np.linspace(T_begin, 1.0, _KINK_GRID)
        gap = _horner(self.area, grid) - a_r
        roots = [
            brentq(lambda T: _horner(self.area, T) - a_r, grid[j], grid[j + 1], xtol=1e-15, rtol=1e-15)
            for j in np.flatnonzero(gap[:-1] * gap[1:] < 0.0)
        ]
        roots += [grid[j] for j in np.flatnonzero(gap[1:-1] == 0.0) + 1]
        return sorted(roots), bool(gap[0] >= 0.0)

    def tether_force(self, T, t_f):
        """Return the tethered canopy's force 0.5 rho v_s^2 (C_D S) + (v_s/t_f) d(m_i + m_a)/dT."""
        a, _, dm_dT = self.masses(T)
        return 0.5 * self.rho * self.v_s**2 * (self.cds_s + self.C_Dp * self.S_o * a) + self.v_s / t_f * dm_dT


class _Pieces:
    """The dense output of consecutive integrations of one stage, split at its kinks."""

    def __init__(self, pieces):
        self.pieces = pieces
        self.starts = np.array([piece.t[0] for piece in pieces])
        self.t = np.array([pieces[0].t[0], pieces[-1].t[-1]])

    def sol(self, T):
        T = np.asarray(T, dtype=float)
        which = np.clip(np.searchsorted(self.starts, T, side="right") - 1, 0, len(self.pieces) - 1)
        if T.ndim == 0:
            return self.pieces[int(which)].sol(float(T))
        out = np.empty((self.pieces[0].y.shape[0], *T.shape))
        for j, piece in enumerate(self.pieces):
            mask = which == j
            if np.any(mask):
                out[:, mask] = piece.sol(T[mask])
        return out


class _Steady:
    """A constant state (v, theta) on [lo, hi], shaped like a dense ``solve_ivp`` output."""

    def __init__(self, lo, hi, state):
        self.t = np.array([lo, hi])
        self.state = np.asarray(state, dtype=float)

    def sol(self, T):
        return np.multiply.outer(self.state, np.ones_like(np.asarray(T, dtype=float)))


def _at_rest(T, y, t_f):
    """Right-hand side of a :class:`_Steady` state."""
    return (0.0, 0.0)


class _Segment:
    """One smooth piece of the force history, in its own time T with t = t0 + t_f T."""

    def __init__(self, phase, rhs, force, t_f, t0, samples):
        self.phase, self.rhs, self.force = phase, rhs, force
        self.t_f, self.t0, self.samples = t_f, t0, samples

    @property
    def start(self):
        return self.t0 + self.t_f * self.phase.t[0]

    def peak(self):
        """Return (F, t) at the segment's largest force, its one-sided end values included."""
        F, T = _phase_peak(self.phase, self.rhs, self.force, self.t_f, self.samples)
        return F, self.t0 + self.t_f * T

    def values(self, t):
        """Return the force and the velocity at real times t inside the segment."""
        T = np.clip((t - self.t0) / self.t_f, self.phase.t[0], self.phase.t[-1])
        v, theta = self.phase.sol(T)[:2]
        return self.force(T, v, theta), v


def _stage_functions(case, lines):
    """Return each stage's (area, inflow, skirt limit, T_begin, start ratio, target ratio).

    Explicit polynomials win; otherwise the package's defaults from the base a(T), b(T): the first
    stage a_1 = (k_r1 / a(1)) a, b_1 = b (a, b themselves with no line), and a stage from k' to
    k'' the base functions at tau = T_0 + (1 - T_0) T, a rescaled to run from k' to k''.
    """
    base_area = [float(c) for c in case["area"]]
    base_inflow = [float(c) for c in case["inflow"]]
    T_0 = float(case["drag_only_until"])
    k = float(case["steady_area_ratio"])
    tau = npoly.Polynomial([T_0, 1.0 - T_0])
    a_T0, a_1 = _horner(base_area, T_0), _horner(base_area, 1.0)
    stages = []
    for i in range(len(lines) + 1):
        last = i == len(lines)
        given = (
            (case.get("final_area"), case.get("final_inflow"))
            if last
            else (lines[i].get("area"), lines[i].get("inflow"))
        )
        k_hi = k if last else float(lines[i]["area_ratio"])
        if i == 0:
            if not last and a_1 == 0.0:
                raise ValueError("a(1) = 0: the default first stage a_1 = (k_r1 / a(1)) a is undefined")
            scale = 1.0 if last else k_hi / a_1
            area, inflow = [scale * c for c in base_area], base_inflow
        else:
            k_lo = float(lines[i - 1]["area_ratio"])
            if a_1 == a_T0:
                raise ValueError("a(1) = a(T_0): the default stage functions are undefined")
            slope = (k_hi - k_lo) / (a_1 - a_T0)
            area = slope * npoly.Polynomial(base_area)(tau).coef
            area[0] += k_lo - slope * a_T0
            inflow = npoly.Polynomial(base_inflow)(tau).coef
        area = list(area) if given[0] is None else given[0]
        inflow = list(inflow) if given[1] is None else given[1]
        limit = None if last else float(lines[i]["line_length"]) / math.pi
        T_begin = T_0 if i == 0 else 0.0
        start = _horner(area, T_0) if i == 0 else float(lines[i - 1]["area_ratio"])
        stages.append((area, inflow, limit, T_begin, start, k_hi))
    return stages


def _check_lines(model, lines):
    """Raise ValueError unless 0 < k_r1 < k_r2 < ... < k and every line has a positive length."""
    previous = 0.0
    for i, line in enumerate(lines):
        k_r, L_r = float(line["area_ratio"]), float(line["line_length"])
        if not previous < k_r < model.k:
            raise ValueError(f"lines[{i}]: area_ratio must lie in ({previous:g}, {model.k:g}), got {k_r}")
        if not L_r > 0.0:
            raise ValueError(f"lines[{i}]: line_length must be positive, got {L_r}")
        previous = k_r


def _make_stage(model, i, area, inflow, limit, T_begin, start, target):
    """Build stage i, check its geometry, and set its Delta V, kinks and T_begin.

    Raises
    ------
    ValueError
        If a(T) is not positive or breaks Eq 17's cone on the stage, if the reefing line is never
        taut (d_r at or above Eq 18's d at k_r), or if the frustum's h is imaginary.
    """
    stage = _Stage(model, area, inflow, limit)
    values = _area_values(stage.area, stage.area_slope, T_begin)
    if min(values) <= 0.0:
        raise ValueError(f"stage {i}: the area function must be positive on [{T_begin:g}, 1]")
    if max(max(values), target) >= model.area_limit():
        raise ValueError(f"stage {i}: canopy geometry (Eqs 17, 18) is not real: D_p too large for L_s")
    D_target = model.D_o * math.sqrt(target)
    if limit is not None and limit >= model.inlet_diameter(D_target):
        raise ValueError(
            f"stage {i}: the reefing line (d_r={limit:.6g}) is never taut: Eq 18 gives "
            f"d={model.inlet_diameter(D_target):.6g} at the reefed steady state"
        )
    for a in values:
        stage.volume(model.D_o * math.sqrt(a))  # h must be real over the whole stage
    stage.T_begin = T_begin
    stage.delta_V = stage.volume(D_target) - stage.volume(model.D_o * math.sqrt(start))
    if stage.delta_V <= 0.0:
        raise ValueError(f"stage {i}: the volume change of its continuity equation must be positive")
    stage.breaks, stage.taut_at_start = stage.kinks(T_begin)
    return stage


def _stage_flux(stage, epsrel):
    """Return the integral over [T_begin, 1] of (pi d_s^2/4) b dT, split at the kinks."""
    flux, _ = quad(
        lambda T: stage.inlet_area(T) * _horner(stage.inflow, T),
        stage.T_begin,
        1.0,
        points=stage.breaks or None,
        epsrel=epsrel,
        limit=200,
    )
    if flux <= 0.0:
        raise ValueError("integral of (pi d_s^2/4) b(T) over the stage must be positive")
    return flux


def _integrate_stage(stage, t_f, start, rtol, dense):
    """Integrate one inflation stage from the state (v, theta) at its start.

    The first stage (T_begin = T_0) starts with the drag-only period (Eqs 20, 21); the
    inflation (Eqs 22, 23 with the Eq 27 integrand as a third state) restarts at every kink.

    Returns
    -------
    tuple
        The drag-only solution (None after the first stage) and the list of inflation pieces.
    """
    atol = 1e-3 * rtol * np.array([stage.v_s, 1.0, stage.delta_V / t_f])
    options = dict(method="DOP853", rtol=rtol, args=(t_f,), dense_output=dense)
    drag_only = None
    if stage.T_begin > 0.0:
        drag_only = solve_ivp(
            stage.rhs_drag_only, (0.0, stage.T_begin), list(start), atol=atol[:2], **options
        )
        if not drag_only.success:
            raise ValueError(f"drag-only integration failed for t_f={t_f}: {drag_only.message}")
        start = drag_only.y[:, -1]
    state = [*start, 0.0]
    pieces = []
    ends = [stage.T_begin, *stage.breaks, 1.0]
    for lo, hi in zip(ends[:-1], ends[1:]):
        piece = solve_ivp(stage.rhs_inflation, (lo, hi), state, atol=atol, **options)
        if not piece.success:
            raise ValueError(f"inflation integration failed for t_f={t_f}: {piece.message}")
        pieces.append(piece)
        state = piece.y[:, -1]
    return drag_only, pieces


def _free_stage(stage, t0, start, rtol):
    """Solve one inflation stage of the free load: its t_f (Eq 27), segments and end state."""

    def residual(t_f):
        return t_f * _integrate_stage(stage, t_f, start, rtol, dense=False)[1][-1].y[2, -1] - stage.delta_V

    guess = stage.delta_V / (start[0] * _stage_flux(stage, 1e-10))
    low, high = _expand_bracket(residual, guess, _MAX_STIFFNESS / stage.deceleration_rate)
    t_f = brentq(residual, low, high, xtol=1e-14 * low, rtol=1e-13)
    drag_only, pieces = _integrate_stage(stage, t_f, start, rtol, dense=True)
    segments = []
    if drag_only is not None:
        segments.append(
            _Segment(
                drag_only,
                stage.rhs_drag_only,
                lambda T, v, theta: stage.force_drag_only(v, theta),
                t_f,
                t0,
                _PHASE1_SAMPLES,
            )
        )
    segments.append(
        _Segment(
            _Pieces(pieces),
            stage.rhs_inflation,
            lambda T, v, theta: stage.force_inflation(T, v, theta, t_f),
            t_f,
            t0,
            _PHASE2_SAMPLES,
        )
    )
    return t_f, segments, pieces[-1].y[:2, -1]


def _tethered_stage(stage, t0, start):
    """Solve one inflation stage of a tethered canopy: t_f in closed form from Eq 27 at v = v_s."""
    t_f = stage.delta_V / (stage.v_s * _stage_flux(stage, 1e-13))
    segments = []
    if stage.T_begin > 0.0:
        drag = 0.5 * stage.rho * stage.v_s**2 * (stage.cds_s + stage.cds_i)
        segments.append(
            _Segment(
                _Steady(0.0, stage.T_begin, start),
                _at_rest,
                lambda T, v, theta: drag + 0.0 * T,
                t_f,
                t0,
                _PHASE1_SAMPLES,
            )
        )
    segments.append(
        _Segment(
            _Steady(stage.T_begin, 1.0, start),
            _at_rest,
            lambda T, v, theta: stage.tether_force(T, t_f),
            t_f,
            t0,
            _PHASE2_SAMPLES,
        )
    )
    return t_f, segments, np.asarray(start, dtype=float)


def _hold(model, k_r, t_lo, t_hi, start, rtol, tethered):
    """Return the segment of the reefed hold (area k_r, constant masses) and its end state.

    T is real time here (t_f = 1); a hold of zero length is a single instant.
    """
    hold = _Stage(model, [k_r], [0.0])
    force = (
        (lambda T, v, theta: hold.tether_force(T, 1.0))
        if tethered
        else (lambda T, v, theta: hold.force_inflation(T, v, theta, 1.0))
    )
    if tethered or t_hi == t_lo:
        return _Segment(_Steady(t_lo, t_hi, start), _at_rest, force, 1.0, 0.0, _PHASE2_SAMPLES), start
    atol = 1e-3 * rtol * np.array([model.v_s, 1.0, 1.0])
    solution = solve_ivp(
        hold.rhs_inflation,
        (t_lo, t_hi),
        [*start, 0.0],
        method="DOP853",
        rtol=rtol,
        atol=atol,
        args=(1.0,),
        dense_output=True,
    )
    if not solution.success:
        raise ValueError(f"hold integration failed: {solution.message}")
    return _Segment(solution, hold.rhs_inflation, force, 1.0, 0.0, _PHASE2_SAMPLES), solution.y[:2, -1]


def _timeline(segments, t_end):
    """Return callables t -> force and t -> v over [0, t_end] (the later segment at a boundary)."""
    starts = np.array([segment.start for segment in segments])

    def evaluate(t, which):
        t = np.asarray(t, dtype=float)
        if np.any((t < 0.0) | (t > t_end)):
            raise ValueError(f"the history is defined for 0 <= t <= {t_end:.6g} only")
        index = np.searchsorted(starts, t, side="right") - 1
        out = np.empty(t.shape)
        for j, segment in enumerate(segments):
            mask = index == j
            if np.any(mask):
                out[mask] = segment.values(t[mask])[which]
        return float(out) if t.ndim == 0 else out

    return (lambda t: evaluate(t, 0)), (lambda t: evaluate(t, 1))


def reference_staged(case: dict, lines: list[dict], rtol: float = 1e-12) -> dict:
    """Solve a reefed opening (docs/explanation/model.md, "Extensions beyond the report", "Reefed stages").

    The stages follow in time: the first inflation (the drag-only period, then the reefed
    inflation to k_r1, t = t_f1 T), a hold at k_r1 until the first cutter time, the next
    inflation from t_c1 (T = (t - t_c1)/t_f2, no drag-only period), ..., and the disreef
    inflation to k.  Each inflation's t_f is the root of its own continuity equation (Eq 27
    with the stage's skirt d_s = min(Eq 18's d, d_r) and the volume V(D_p; d_s)), found by
    brentq on DOP853 integrations split at the instants where the skirt meets its line.

    Parameters
    ----------
    case : dict
        As for :func:`reference_solve`; ``area`` and ``inflow`` are the base a(T), b(T) of the
        default stage functions.  Optional: ``final_area``, ``final_inflow`` (the disreef
        stage's polynomials), ``tethered`` (a canopy held in a stream of constant speed
        v_s: the force is the drag plus (v_s/t_f) d(m_i + m_a)/dT, the drag alone in a hold)
        and ``until`` (run on past full inflation to this time from snatch: the canopy keeps
        the last stage's area a(1) and masses, with no mass-derivative term).
    lines : list of dict
        The reefing lines in cutting order: ``line_length`` (L_r, d_r = L_r/pi),
        ``area_ratio`` (k_r), ``cutter_time`` (t_c from snatch) and optional ``area``,
        ``inflow`` (the polynomials of the stage that ends at this line).  An empty list is
        the unreefed opening of :func:`reference_solve`.
    rtol : float, optional
        Relative tolerance of the integrations.

    Returns
    -------
    dict
        ``stages`` (in time order, dicts with ``kind`` "inflation", "hold" or "open", ``start``,
        ``end``, ``filling_time`` (None for a hold), ``max_force`` and ``time_of_max_force``,
        each stage's maximum over its closed interval with its own one-sided end values),
        ``max_force``, ``time_of_max_force``, ``stage_of_max_force`` (index into
        ``stages``), ``final_velocity``, ``reefed_kinks`` (per reefed stage, the real time
        where its skirt meets its line, None if it never does), ``force`` and ``velocity``
        (callables of real time t, the later stage's value at a boundary).

    Raises
    ------
    ValueError
        For bad input: lines out of order, a line never taut, an imaginary frustum height,
        cutters firing before their stage has filled, or a geometry outside Eqs 17, 18.
    """
    model = _Model(case)
    _check_lines(model, lines)
    tethered = bool(case.get("tethered", False))
    state = np.array([model.v_s, model.theta_s])
    t_now = 0.0
    stages, kinks, timeline = [], [], []
    specs = _stage_functions(case, lines)
    for i, spec in enumerate(specs):
        stage = _make_stage(model, i, *spec)
        if tethered:
            t_f, segments, state = _tethered_stage(stage, t_now, state)
        else:
            t_f, segments, state = _free_stage(stage, t_now, state, rtol)
        t_end = t_now + t_f
        if stage.skirt_limit is not None:
            T_kink = stage.T_begin if stage.taut_at_start else (stage.breaks[0] if stage.breaks else None)
            kinks.append(None if T_kink is None else t_now + t_f * T_kink)
        stages.append((dict(kind="inflation", start=t_now, end=t_end, filling_time=t_f), segments))
        if i < len(lines):
            t_c = float(lines[i]["cutter_time"])
            if t_c < t_end:
                raise ValueError(
                    f"lines[{i}]: the cutters fire (t_c={t_c:.6g}) before the reefed inflation ends "
                    f"(t={t_end:.6g})"
                )
            hold, state = _hold(model, float(lines[i]["area_ratio"]), t_end, t_c, state, rtol, tethered)
            stages.append((dict(kind="hold", start=t_end, end=t_c, filling_time=None), [hold]))
            t_end = t_c
        t_now = t_end
    full_inflation = state
    until = case.get("until")
    if until is not None:
        if until < t_now:
            raise ValueError(f"until={until:.6g} comes before full inflation (t={t_now:.6g})")
        a_open = _horner(specs[-1][0], 1.0)
        after, _ = _hold(model, a_open, t_now, float(until), state, rtol, tethered)
        stages.append((dict(kind="open", start=t_now, end=float(until), filling_time=None), [after]))
        t_now = float(until)
    out_stages = []
    for info, segments in stages:
        F, t = max((segment.peak() for segment in segments), key=lambda peak: peak[0])
        out_stages.append(dict(info, max_force=F, time_of_max_force=t))
        timeline.extend(segments)
    best = max(range(len(out_stages)), key=lambda j: out_stages[j]["max_force"])
    force, velocity = _timeline(timeline, t_now)
    return dict(
        stages=out_stages,
        max_force=out_stages[best]["max_force"],
        time_of_max_force=out_stages[best]["time_of_max_force"],
        stage_of_max_force=best,
        final_velocity=float(full_inflation[0]),
        reefed_kinks=kinks,
        force=force,
        velocity=velocity,
    )
