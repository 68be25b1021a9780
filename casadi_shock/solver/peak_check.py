"""Independent check of a solution's force maximum: re-integrate the motion to its time.

Eq 28 on the re-integrated state at the time of F_max is compared with F_max, and -F'/F'' there
says how far the re-integrated maximum lies. One DOP853 step from the verification's march (and its
half march) decides where its error bound leaves no doubt, CVODES otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from casadi_shock.memo import built
from casadi_shock.numerics.buffers import evaluate
from casadi_shock.numerics.compiled import compiled
from casadi_shock.numerics.cvodes import march_segment
from casadi_shock.numerics.dop853 import dop853_step, expanded
from casadi_shock.numerics.peaks import Peak
from casadi_shock.numerics.transcription import Transcription
from casadi_shock.physics.parameters import SCALARS, coefficients_of, tethered_of, vector_size
from casadi_shock.physics.phases import Phase, force_slopes, phases, phases_of
from casadi_shock.solver.verification import (
    BOUND_FLOOR,
    TOLERANCE,
    Verification,
    explicit_check,
    marched_states,
)


@dataclass(frozen=True)
class PeakVerification:
    """What the independent integration says of F_max and its time.

    Attributes
    ----------
    force_error
        |F re-integrated - F_max| / F_max, Eq 28 on the re-integrated state at the time of F_max
        (on the side of T_0 the peak lies on).
    time_error
        How far the re-integrated force's maximum lies from the time of F_max, a share of t_f:
        -F'/F'' there (0 where the peak is held at T_0 or at T = 0 or 1).
    verified_by
        The integrator that decided: "DOP853" (the march) or "CVODES".
    tolerance
        What both must meet.
    """

    force_error: float
    time_error: float
    verified_by: str = "DOP853"
    tolerance: float = TOLERANCE

    @property
    def passed(self) -> bool:
        return self.force_error <= self.tolerance and self.time_error <= self.tolerance


def verify_peak(
    p: np.ndarray,
    filling_time: float,
    T: float,
    phase: int,
    force: float,
    held: bool,
    tolerance: float = TOLERANCE,
    march: np.ndarray | None = None,
) -> PeakVerification:
    """Re-integrate to the time of F_max and compare Eq 28 there with F_max: the verification's
    march decides where it can (``march``, :func:`explicit_check`'s at this t_f; None: marched
    here), else the march of four times the steps, else CVODES."""
    n_coefficients, tethered = coefficients_of(p), tethered_of(p)
    step = peak_step(n_coefficients, phase, tethered)
    for multiplier in (1, 4):
        if march is None or multiplier > 1:
            (march,) = evaluate(explicit_check(n_coefficients, multiplier, tethered), filling_time, p)
        start, start_half = marched_states(march, multiplier, phase, np.array([T]))
        (found,) = evaluate(step, filling_time, p, T, start.ravel(), start_half.ravel())
        check = peak_verification_from_march(force, held, *found, tolerance)
        if check is not None:
            return check
    drag, inflation = phases_of(p)
    start = np.array([p[SCALARS.index("velocity")], p[SCALARS.index("angle")]])
    T_0 = float(p[SCALARS.index("drag_only_until")])
    if phase == 1:
        end_drag = march_segment(drag, start, [0.0, T_0, filling_time], p).ravel()
        start = np.array([*end_drag, 0.0])
    segment = (drag, inflation)[phase]
    return segment_peak_check(
        segment, start, [0.0 if phase == 0 else T_0, T, filling_time], p, force, held, tolerance
    )


def check_peak(
    tr: Transcription, p: np.ndarray, w: np.ndarray, peak: Peak, held: bool, check: Verification
) -> PeakVerification:
    """A force maximum of a solution ``w`` checked: by :func:`verify_peak` where unreefed, else by
    CVODES from the segment's re-integrated start (``check.starts``). Raises SolverError where
    CVODES fails."""
    tolerance = check.tolerance
    if not tr.chained:
        return verify_peak(p, float(w[0]), peak.T, peak.phase, peak.force, held, tolerance, check.march)
    timing = tr.timing_at(w, p)
    index = peak.phase
    bounds = [timing[0, index], peak.T, timing[2, index]]
    return segment_peak_check(tr.segments[index], check.starts[index], bounds, p, peak.force, held, tolerance)


def segment_peak_check(
    segment: Phase,
    start: np.ndarray,
    bounds: list,
    p: np.ndarray,
    force: float,
    held: bool,
    tolerance: float,
) -> PeakVerification:
    """A force maximum at T = bounds[1] of a segment checked by CVODES: re-integrated from
    ``start`` (at T = bounds[0], its t_f bounds[2]) to T, Eq 28 there compared with ``force``."""
    T_start, T, scale = (float(b) for b in bounds)
    x = np.asarray(start, dtype=float)
    if T > T_start:
        x = march_segment(segment, x, [T_start, T, scale], p).ravel()
    F, slope, curvature = (float(v) for v in force_slopes(segment)(T, x, scale, p))
    return PeakVerification(relative_error(F, force), time_off(held, slope, curvature), "CVODES", tolerance)


def relative_error(value: float, truth: float) -> float:
    """|value - truth| / |truth|; infinite where truth is 0 or not finite (nothing to compare)."""
    return abs(value - truth) / abs(truth) if truth != 0 and math.isfinite(truth) else math.inf


def time_off(held: bool, slope: float, curvature: float) -> float:
    """How far the force's maximum lies from T: -F'/F'' (0 where the peak is held at an end)."""
    if held:
        return 0.0
    return abs(slope / curvature) if curvature < 0 else float("inf")


def peak_verification_from_march(
    force: float,
    held: bool,
    F: float,
    slope: float,
    curvature: float,
    bound: float,
    tolerance: float = TOLERANCE,
) -> PeakVerification | None:
    """The peak's check from the march's (F, F', F'', bound) where it passes with its bound to
    spare; None otherwise."""
    error = relative_error(F, force)
    widened = bound / abs(force) if force else math.inf
    time_error = time_off(held, slope, curvature)
    if not all(math.isfinite(v) for v in (error, widened, time_error)):
        return None
    if error + widened <= tolerance and time_error <= tolerance:
        return PeakVerification(float(error), float(time_error), tolerance=tolerance)
    return None


@built(64)
def peak_step(n_coefficients: int, phase: int, tethered: bool = False, merged: bool = False) -> ca.Function:
    """(t_f, p, T, start, start_half) -> (F, dF/dT, d2F/dT2, bound) at T in ``phase`` (0: drag
    only, 1: inflation): one DOP853 step to T from the march's and the half march's last state
    [x; T] before it (:func:`~casadi_shock.solver.verification.marched_states`); ``bound`` is
    |F - F_half| + BOUND_FLOOR F. Compiled where the cache holds it."""
    identity = (n_coefficients, phase, tethered, merged, BOUND_FLOOR)
    return compiled("peak_step", lambda: _peak_step(*identity[:4]), *identity)


def _peak_step(n_coefficients: int, phase: int, tethered: bool, merged: bool) -> ca.Function:
    segment = phases(n_coefficients, tethered)[phase]
    p = ca.MX.sym("p", vector_size(n_coefficients))
    tf, T = ca.MX.sym("t_f"), ca.MX.sym("T")
    starts = [ca.MX.sym(name, segment.n_states + 1) for name in ("start", "start_half")]
    step, slopes = dop853_step(segment), force_slopes(segment)
    results = []
    for start in starts:
        x = step(start, T - start[segment.n_states], tf, p)[: segment.n_states]
        results.append(slopes(T, x, tf, p))
    (F, slope, curvature), (F_half, _, _) = results
    bound = ca.fabs(F - F_half) + BOUND_FLOOR * ca.fabs(F)
    found = ca.Function("peak_step", [tf, p, T, *starts], [ca.vertcat(F, slope, curvature, bound)])
    return expanded(found, merged)
