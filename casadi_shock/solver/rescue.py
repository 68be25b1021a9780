"""Where IPOPT does not converge from the transcription's guess: t_f found first by shooting.

Eq 27's imbalance Q(1; t_f) - 1 is evaluated by the verification's DOP853 march at many t_f at
once, log-spaced around the constant-speed estimate; its first change of sign is refined by
bisection in log t_f, and IPOPT starts again from the states marched at that t_f. Where there is
no change of sign, no filling time exists, and the error says why: the load stalls (its speed
reaches zero before the canopy fills) or the inflow cannot bring in the canopy's volume.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from casadi_shock.errors import SolverError
from casadi_shock.numerics.guess import guess_at
from casadi_shock.numerics.mapped import mapped
from casadi_shock.numerics.transcription import Transcription
from casadi_shock.physics.parameters import SCALARS
from casadi_shock.solver.verification import explicit_check, integrate, motion

#: The scan's t_f, a share of the constant-speed estimate, log-spaced, and how many.
SCAN_RANGE = (1e-4, 1e5)
SCAN_POINTS = 91
#: The march's steps, a multiple of the verification's, and the bisection's steps in log t_f.
SCAN_MULTIPLIER = 4
BISECTIONS = 40


def scan_filling_time(p: np.ndarray, n_coefficients: int, estimate: float) -> float:
    """The smallest t_f at which Eq 27 holds on the re-integrated motion, near enough to start
    IPOPT: scanned by the DOP853 march, or by CVODES where the march finds no change of sign (a
    fixed-step march may break down where the load turns over or slows down a lot).

    Raises
    ------
    SolverError
        No t_f in the scan's range satisfies Eq 27 (by CVODES); the message says why.
    """
    times = estimate * np.geomspace(*SCAN_RANGE, SCAN_POINTS)
    for imbalance in (_by_march(p, n_coefficients), _by_cvodes(p, n_coefficients)):
        values, usable = imbalance(times)
        crossing = np.flatnonzero(usable[:-1] & usable[1:] & (values[:-1] < 0) & (values[1:] >= 0))
        if crossing.size:
            return _bisect(imbalance, times[crossing[0]], times[crossing[0] + 1])
    raise SolverError(_no_filling_time(times, values, usable))


def _by_march(p: np.ndarray, n_coefficients: int):
    """t_f -> (Q(1) - 1, usable) by the DOP853 march, many t_f in one mapped call."""
    check = explicit_check(n_coefficients, SCAN_MULTIPLIER)

    def imbalance(times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        count = len(times)
        found = np.asarray(mapped(check, count)(ca.DM(times).T, ca.repmat(ca.DM(p), 1, count)))
        return found[0], np.isfinite(found[0]) & np.isfinite(found[1]) & (found[1] > 0)

    return imbalance


def _by_cvodes(p: np.ndarray, n_coefficients: int):
    """t_f -> (Q(1) - 1, usable) by CVODES; unusable where it stops or the speed is not positive."""

    def imbalance(times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        values, usable = np.full(len(times), np.nan), np.zeros(len(times), bool)
        for i, time in enumerate(times):
            try:
                v, _, Q = integrate(p, n_coefficients, float(time))[:, -1]
            except RuntimeError:  # CVODES stops: the speed falls to zero on the way
                continue
            values[i], usable[i] = Q - 1, np.isfinite(Q) and v > 0
        return values, usable

    return imbalance


def _bisect(imbalance, low: float, high: float) -> float:
    """Bisection in log t_f between a t_f that brings in too little and one that brings enough."""
    low, high = np.log(low), np.log(high)
    for _ in range(BISECTIONS):
        middle = (low + high) / 2
        values, usable = imbalance(np.array([np.exp(middle)]))
        if usable[0] and values[0] < 0:
            low = middle
        else:
            high = middle
    return float(np.exp(high))


def start_at(tr: Transcription, p: np.ndarray, filling_time: float) -> np.ndarray:
    """A start for IPOPT at a t_f: the states at the nodes by CVODES (an RK4 march through the
    grid may blow up where the speed falls fast), by the transcription's RK4 march where CVODES
    stops."""
    grids = []
    for layout in tr.layouts:
        local = [(k + tau) / layout.intervals for k in range(layout.intervals) for tau in tr.basis.tau]
        grids.append(local + [1.0])
    try:
        drag, inflation = motion(p, tr.n_coefficients, filling_time, tuple(grids[0][1:]), tuple(grids[1][1:]))
    except RuntimeError:
        return np.asarray(guess_at(tr)(p, filling_time)).ravel()
    velocity = p[SCALARS.index("velocity")]
    first = np.column_stack([[velocity, p[SCALARS.index("angle")]], drag])
    second = np.column_stack([[*drag[:, -1], 0.0], inflation])
    parts = [[filling_time]]
    for states in (first, second):
        scaled = states.copy()
        scaled[0] /= velocity
        parts.append(scaled.T.ravel())
    return np.concatenate(parts)


def _no_filling_time(times: np.ndarray, imbalance: np.ndarray, usable: np.ndarray) -> str:
    """Why no t_f satisfies Eq 27: the load stalls, or the inflow falls short at every t_f."""
    brought = 1 + np.max(imbalance[usable]) if usable.any() else 0.0
    if not usable.all():
        stall = times[np.flatnonzero(~usable)[0]]
        return (
            f"no filling time exists: with t_f of {stall:.3g} s or more the load stalls (its speed"
            f" falls to zero) before the canopy fills, and with a shorter t_f the inflow of Eq 27"
            f" brings in at most {100 * brought:.3g}% of the canopy's volume"
        )
    return (
        f"no filling time exists: for t_f from {times[0]:.3g} s to {times[-1]:.3g} s the inflow of"
        f" Eq 27 brings in at most {100 * brought:.3g}% of the canopy's volume"
    )
