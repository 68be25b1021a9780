"""Where IPOPT does not converge from the transcription's guess: t_f found first by shooting.

Eq 27's imbalance Q(1; t_f) - 1 is scanned over log-spaced t_f, its first change of sign refined
by bisection in log t_f, and IPOPT started from CVODES's states there; without one, no filling time
exists and the error says why. The docs' numerical-method page explains the rescue.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from casadi_shock.errors import SolverError
from casadi_shock.numerics.collocation import speed_scale_of
from casadi_shock.numerics.guess import guess_at
from casadi_shock.numerics.mapped import mapped
from casadi_shock.numerics.transcription import Transcription
from casadi_shock.physics.parameters import SCALARS, coefficients_of, tethered_of
from casadi_shock.physics.phases import phases_of
from casadi_shock.solver.verification import explicit_check, integrate, motion

#: The scan's t_f, a share of the constant-speed estimate, log-spaced, and how many.
SCAN_RANGE = (1e-4, 1e5)
SCAN_POINTS = 91
#: The march's steps, a multiple of the verification's, and the bisection's steps in log t_f.
SCAN_MULTIPLIER = 4
BISECTIONS = 24  # 1e-8 of t_f: IPOPT takes it from there
#: A load stalls where its speed falls to this share of the snatch speed.
STALL = 1e-6
#: The rate evaluations one scan's stall checks (:func:`stall_point`) may spend: LSODA grinds
#: without end where the inputs' time scales lie hundreds of orders apart (v_s = 1e-300 ft/s).
STALL_EVALUATIONS = 50_000


def scan_filling_time(p: np.ndarray, estimate: float) -> float:
    """The smallest t_f at which Eq 27 holds on the re-integrated motion, near enough to start
    IPOPT: by the DOP853 march, else by CVODES (on every other t_f, up to the first change of
    sign), since a fixed-step march may break down where the load turns over or slows a lot.

    Raises
    ------
    SolverError
        No t_f in the scan's range satisfies Eq 27 (by CVODES); the message says why.
    """
    times = estimate * np.geomspace(*SCAN_RANGE, SCAN_POINTS)
    march = _by_march(p)
    values, usable = march(times)
    crossing = np.flatnonzero(usable[:-1] & usable[1:] & (values[:-1] < 0) & (values[1:] >= 0))
    if crossing.size:
        return _bisect(march, times[crossing[0]], times[crossing[0] + 1])
    # CVODES one t_f at a time, every other point of the scan, up to the first change of sign
    cvodes = _by_cvodes(p)
    times = times[::2]
    values, usable = np.full(len(times), np.nan), np.zeros(len(times), bool)
    for i in range(len(times)):
        values[i : i + 1], usable[i : i + 1] = cvodes(times[i : i + 1])
        if i and usable[i - 1] and usable[i] and values[i - 1] < 0 <= values[i]:
            return _bisect(cvodes, times[i - 1], times[i])
    raise SolverError(_no_filling_time(p, times, values, usable, cvodes))


def _by_march(p: np.ndarray):
    """t_f -> (Q(1) - 1, usable) by the DOP853 march, many t_f in one mapped call."""
    check = explicit_check(coefficients_of(p), SCAN_MULTIPLIER, tethered_of(p))

    def imbalance(times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        count = len(times)
        found = np.asarray(mapped(check, count)(ca.DM(times).T, ca.repmat(ca.DM(p), 1, count)))
        return found[0], np.isfinite(found[0]) & np.isfinite(found[1]) & (found[1] > 0)

    return imbalance


def _by_cvodes(p: np.ndarray):
    """t_f -> (Q(1) - 1, usable) by CVODES; unusable where it stops or the speed is not positive.
    After an unusable t_f, :func:`stall_point` tries each first (CVODES grinds where v falls to 0)."""
    stalled, spent = False, [0]

    def imbalance(times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nonlocal stalled
        values, usable = np.full(len(times), np.nan), np.zeros(len(times), bool)
        for i, time in enumerate(times):
            if stalled and stall_point(p, float(time), spent) is not None:
                continue
            try:
                v, _, Q = integrate(p, float(time))[:, -1]
            except RuntimeError:  # CVODES stops: the speed falls to zero on the way
                stalled = True
                continue
            values[i], usable[i] = Q - 1, np.isfinite(Q) and v > 0
            stalled = stalled or not usable[i]
        return values, usable

    imbalance.spent = spent
    return imbalance


def _bisect(imbalance, low: float, high: float, short: bool = True) -> float:
    """Bisection in log t_f between a t_f that brings in too little and one that brings enough
    (``short``), or between a usable t_f and one at which the motion breaks down."""
    low, high = np.log(low), np.log(high)
    for _ in range(BISECTIONS):
        middle = (low + high) / 2
        values, usable = imbalance(np.array([np.exp(middle)]))
        if usable[0] and (values[0] < 0 or not short):
            low = middle
        else:
            high = middle
    return float(np.exp(high))


def start_at(tr: Transcription, p: np.ndarray, filling_time: float) -> np.ndarray:
    """A start for IPOPT at a t_f: the nodes' states by CVODES (an RK4 march may blow up where
    the speed falls fast), by the transcription's RK4 march where CVODES stops."""
    drag_grid, grid = (tuple(tr.node_positions(phase)[1:].tolist()) for phase in (0, 1))
    try:
        drag, inflation = motion(p, filling_time, drag_grid, grid)
    except RuntimeError:
        return np.asarray(guess_at(tr)(p, filling_time)).ravel()
    first = np.column_stack([[p[SCALARS.index("velocity")], p[SCALARS.index("angle")]], drag])
    second = np.column_stack([[*drag[:, -1], 0.0], inflation])
    parts, speed = [[filling_time]], speed_scale_of(p)
    for states in (first, second):
        scaled = states.copy()
        scaled[0] /= speed
        parts.append(scaled.T.ravel())
    return np.concatenate(parts)


def _no_filling_time(
    p: np.ndarray, times: np.ndarray, imbalance: np.ndarray, usable: np.ndarray, cvodes
) -> str:
    """Why no t_f satisfies Eq 27: the load stalls (and where), or the inflow falls short."""
    brought = 1 + np.max(imbalance[usable]) if usable.any() else 0.0
    if not usable.all():
        first = np.flatnonzero(~usable)[0]
        stall = float(times[first])
        if first and usable[first - 1]:  # the shortest t_f at which the load stalls
            stall = _bisect(cvodes, float(times[first - 1]), stall, short=False)
        where = stall_point(p, stall, cvodes.spent)
        at = f" at t = {where * stall:.4g} s, T = {where:.4g}," if where is not None else ""
        return (
            f"no filling time exists: with t_f of {stall:.4g} s or more the load stalls (with that t_f"
            f" its speed falls to zero{at} before the canopy fills), and with a shorter t_f the"
            f" inflow of Eq 27 brings in at most {100 * brought:.3g}% of the canopy's volume"
        )
    return (
        f"no filling time exists: for t_f from {times[0]:.3g} s to {times[-1]:.3g} s the inflow of"
        f" Eq 27 brings in at most {100 * brought:.3g}% of the canopy's volume"
    )


def stall_point(p: np.ndarray, filling_time: float, spent: list[int] | None = None) -> float | None:
    """The T at which the speed falls to STALL of the snatch speed with this t_f (None where it
    does not), by scipy's LSODA; ``spent`` counts a scan's rate evaluations, at most
    STALL_EVALUATIONS (SolverError beyond)."""
    spent = [0] if spent is None else spent
    from scipy.integrate import solve_ivp  # not at import: scipy.integrate is slow to import

    speed = p[SCALARS.index("velocity")]
    x = np.array([speed, p[SCALARS.index("angle")]])
    for phase in phases_of(p):
        T_start, T_end = (float(v) for v in phase.span(p))
        x = x if phase.n_states == 2 else np.append(x, 0.0)
        if T_end <= T_start:
            continue

        def rates(T, state, phase=phase):
            spent[0] += 1
            if spent[0] > STALL_EVALUATIONS:
                raise SolverError(
                    f"no filling time found: the motion with these inputs is too stiff to integrate"
                    f" ({STALL_EVALUATIONS:,} evaluations of its rates spent by the scan's t_f of"
                    f" {filling_time:.3g} s); an input may lie beyond any parachute's range"
                )
            out = np.asarray(phase.rates(T, state, filling_time, p)).ravel()
            if not np.all(np.isfinite(out)):
                raise _NotFinite  # LSODA would grind on (a snatch speed of 1e200 ft/s, its drag)
            return out

        def stalls(T, state):
            return state[0] - STALL * speed

        stalls.terminal = True
        if not np.all(np.isfinite(x)):  # the motion has left the numbers: it does not stall
            return None
        # an absolute tolerance on the speed in proportion to it (1e-10 of 1e300 is none)
        atol = np.array([1e-10 * speed, 1e-10, 1e-10][: len(x)])
        try:
            found = solve_ivp(rates, (T_start, T_end), x, method="LSODA", events=stalls, rtol=1e-8, atol=atol)
        except _NotFinite:  # the motion has left the numbers: it does not stall
            return None
        if found.t_events[0].size:
            return float(found.t_events[0][0])
        if not found.success:
            return None
        x = found.y[:, -1]
    return None


class _NotFinite(ArithmeticError):
    """The rates of a march are not finite numbers."""
