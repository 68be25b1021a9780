"""The data of a fit's IPOPT problems (:mod:`.problem`): the samples in each interval's slots,
the guide's points and spline, and the samples' assignment to collocation intervals.

Every function takes a solution's ``timing`` (:meth:`Transcription.timing_at`: per segment its
span in T, scale and origin), so that T = (t - origin) / scale serves any opening."""

from __future__ import annotations

import math

import numpy as np

from casadi_shock.analysis.fitting.problem import SPLINE_POINTS, guide_positions, spline_coefficients
from casadi_shock.errors import ProblemError
from casadi_shock.numerics.interpolation import locate_on
from casadi_shock.numerics.transcription import Transcription
from casadi_shock.problem.measurements import Trace

#: The least number of slots per interval; more are given in powers of two.
FEWEST_SLOTS = 4


def jumps(tr: Transcription, timing: np.ndarray) -> list[tuple[int, float]]:
    """Where the force jumps: every segment boundary but a reefed stage's kink T_r (T_0, an
    inflation's end, a cut), each as the segment on whose clock its window is measured (the
    inflation beside it, not a hold) and the boundary's T there."""
    out = []
    for index in range(len(tr.segments) - 1):
        before, after = tr.segments[index], tr.segments[index + 1]
        if (before.kind, after.kind) == ("free", "taut"):
            continue
        if before.kind != "hold":
            out.append((index, float(timing[1, index])))
        else:
            out.append((index + 1, float(timing[0, index + 1])))
    return out


def opening_end(timing: np.ndarray, segment: int = -1) -> float:
    """The end of a solution's segment (its last by default), s after snatch."""
    return float(timing[3, segment] + timing[2, segment] * timing[1, segment])


def _on_clock(timing: np.ndarray, segment: int, times: np.ndarray) -> np.ndarray:
    """Real times as T of a segment's stage: (t - origin) / scale."""
    return (np.asarray(times, dtype=float) - timing[3, segment]) / timing[2, segment]


def outside_windows(tr: Transcription, timing: np.ndarray, times: np.ndarray, window: float) -> np.ndarray:
    """Which of the real times lie outside the window of half-width ``window`` (in the T of the
    stage beside it) around every jump of the force."""
    keep = np.ones(len(times), dtype=bool)
    for segment, T in jumps(tr, timing):
        keep &= np.abs(_on_clock(timing, segment, times) - T) >= window
    return keep


def used_samples(tr: Transcription, timing: np.ndarray, times: np.ndarray, window: float) -> np.ndarray:
    """Which samples a fit or a calibration compares: those from snatch to the last segment's end
    (full inflation, or the open phase's end), outside the windows around the force's jumps."""
    last = len(tr.segments) - 1
    inside = (np.asarray(times) >= 0) & (_on_clock(timing, last, times) <= timing[1, last])
    return inside & outside_windows(tr, timing, times, window)


def binned(times: np.ndarray, forces: np.ndarray, most: int) -> tuple[np.ndarray, np.ndarray]:
    """Samples averaged over runs of consecutive ones where there are more than ``most``."""
    group = math.ceil(len(times) / most)
    usable = len(times) // group * group
    if group == 1:
        return times, forces
    shape = (-1, group)
    return times[:usable].reshape(shape).mean(axis=1), forces[:usable].reshape(shape).mean(axis=1)


def assign(tr: Transcription, timing: np.ndarray, times: np.ndarray, window: float) -> np.ndarray:
    """Each sample's segment and interval at a solution (-1: outside the opening or in a window)."""
    times = np.asarray(times, dtype=float)
    out = np.full((len(times), 2), -1)
    used = used_samples(tr, timing, times, window)
    for segment, inside, _, k, _ in locate_on(tr, timing, np.clip(times, 0.0, opening_end(timing))):
        out[inside, 0] = segment
        out[inside, 1] = k
    out[~used] = -1
    return out


def excursion(tr: Transcription, timing: np.ndarray, times: np.ndarray, assignment: np.ndarray) -> float:
    """How far (in intervals) any sample now lies outside the interval it was assigned to."""
    worst = 0.0
    for segment, layout in enumerate(tr.layouts):
        mine = assignment[:, 0] == segment
        if not mine.any():
            continue
        T = _on_clock(timing, segment, times[mine])
        s = layout.local(T, timing[0, segment], timing[1, segment], assignment[mine, 1])
        worst = max(worst, float(np.max(-s)), float(np.max(s - 1)))
    return worst


def slots_for(tr: Transcription, assignment: np.ndarray) -> tuple[int, ...]:
    """Per segment, slots enough for the most samples assigned to one interval (a power of two)."""
    out = []
    for segment, layout in enumerate(tr.layouts):
        ks = assignment[assignment[:, 0] == segment, 1]
        most = int(np.bincount(ks, minlength=layout.intervals).max()) if ks.size else 0
        out.append(max(FEWEST_SLOTS, 1 << max(most - 1, 0).bit_length()))
    return tuple(out)


def misfit_data(
    tr: Transcription,
    slots: tuple[int, ...],
    timing: np.ndarray,
    times: np.ndarray,
    forces: np.ndarray,
    assignment: np.ndarray,
    sigma: float | None = None,
    shift: float = 0.0,
) -> np.ndarray:
    """Each interval's slots: its samples' times, forces and weights 1 / (count max|F|^2), the
    misfit the mean square of (calculated - measured) / max|measured| (given ``sigma``, weights
    1 / sigma^2); an empty slot has weight 0 at its interval's middle. The times are on a clock
    whose snatch is at ``shift`` (the assignment is on the model's, times - shift)."""
    used = assignment[:, 0] >= 0
    if not used.any():
        raise ProblemError("trace: no samples within the opening, outside the windows at the force's jumps")
    if sigma is None:
        weight = 1.0 / (int(used.sum()) * float(np.max(np.abs(forces))) ** 2)
    else:
        weight = 1.0 / sigma**2
    out = []
    for segment, (layout, count) in enumerate(zip(tr.layouts, slots)):
        T_start, T_end, scale, origin = timing[:, segment]
        middles = np.array([layout.position(T_start, T_end, k, 0.5) for k in range(layout.intervals)])
        t = np.tile(origin + scale * middles + shift, (count, 1))
        f = np.zeros((count, layout.intervals))
        wt = np.zeros((count, layout.intervals))
        for k in range(layout.intervals):
            mine = np.flatnonzero((assignment[:, 0] == segment) & (assignment[:, 1] == k))
            t[: mine.size, k], f[: mine.size, k], wt[: mine.size, k] = times[mine], forces[mine], weight
        out += [t.ravel(order="F"), f.ravel(order="F"), wt.ravel(order="F")]
    return np.concatenate(out)


def guide_data(tr: Transcription, timing: np.ndarray, trace: Trace, window: float) -> np.ndarray:
    """The guide's weights at its points (0 inside the windows around the force's jumps, at the
    solution of ``timing``), the coefficients of the spline through a coarse average of the
    trace (SPLINE_POINTS runs of its samples), and the spline's time range."""
    times, forces = binned(trace.time, trace.force, SPLINE_POINTS)
    on = []
    for segment, (k, s) in enumerate(guide_positions(tr)):
        T = tr.layouts[segment].position(timing[0, segment], timing[1, segment], k, s)
        keep = np.ones(len(T), dtype=bool)
        for side, T_jump in jumps(tr, timing):
            # on the segment's own clock where the jump's is the same (one stage's T)
            same = np.array_equal(timing[2:, side], timing[2:, segment])
            at = T if same else _on_clock(timing, side, timing[3, segment] + timing[2, segment] * T)
            keep &= np.abs(at - T_jump) >= window
        on.append(keep)
    on = np.concatenate(on).astype(float)
    weights = on / (float(np.max(np.abs(forces))) ** 2 * max(int(on.sum()), 1))
    lo, hi = float(times[0]), float(times[-1])
    values = np.interp(np.linspace(lo, hi, SPLINE_POINTS), times, forces)
    return np.concatenate([weights, spline_coefficients(values), [lo, hi]])
