"""The data of a fit's IPOPT problems (:mod:`.problem`): the trace's samples in each
interval's slots with their weights, the guide's points and spline, and the assignment of the
samples to collocation intervals at a t_f."""

from __future__ import annotations

import math

import numpy as np

from casadi_shock.analysis.fitting.problem import (
    SPLINE_POINTS,
    FitShape,
    guide_positions,
    spline_coefficients,
)
from casadi_shock.errors import ProblemError
from casadi_shock.numerics.interpolation import locate
from casadi_shock.numerics.transcription import Transcription
from casadi_shock.physics.parameters import Parameters
from casadi_shock.problem.measurements import Trace

#: The least number of slots per interval; more are given in powers of two.
FEWEST_SLOTS = 4


def used_samples(times: np.ndarray, filling_time: float, T0: float, window: float) -> np.ndarray:
    """Which samples a fit or a calibration compares: those of the opening (0 <= t <= t_f; the
    model ends at full inflation) outside the window around T_0."""
    T = np.asarray(times) / filling_time
    return (T >= 0) & (T <= 1) & (np.abs(T - T0) >= window)


def binned(trace: Trace, most: int) -> tuple[np.ndarray, np.ndarray]:
    """The trace, averaged over runs of consecutive samples where it has more than ``most``."""
    group = math.ceil(len(trace.time) / most)
    usable = len(trace.time) // group * group
    if group == 1:
        return trace.time, trace.force
    shape = (-1, group)
    return trace.time[:usable].reshape(shape).mean(axis=1), trace.force[:usable].reshape(shape).mean(axis=1)


def assign(
    tr: Transcription, params: Parameters, times: np.ndarray, filling_time: float, window: float
) -> np.ndarray:
    """Each sample's phase and interval at this t_f (-1: outside the opening or near T_0)."""
    T = times / filling_time
    out = np.full((len(times), 2), -1)
    for phase, (inside, k, _) in enumerate(locate(tr, params.vector(tr.n_coefficients), np.minimum(T, 1.0))):
        chosen = np.flatnonzero(inside)
        out[chosen, 0] = phase
        out[chosen, 1] = k
    out[~used_samples(times, filling_time, params.drag_only_until, window)] = -1
    return out


def excursion(
    tr: Transcription, spans: list, times: np.ndarray, filling_time: float, assignment: np.ndarray
) -> float:
    """How far (in intervals) any sample now lies outside the interval it was assigned to."""
    worst = 0.0
    for (phase, k), time in zip(assignment, times):
        if phase < 0:
            continue
        start, end = spans[phase]
        s = tr.layouts[phase].local(time / filling_time, start, end, k)
        worst = max(worst, -s, s - 1)
    return worst


def slots_for(tr: Transcription, assignment: np.ndarray) -> tuple[int, int]:
    """Per phase, slots enough for the most samples assigned to one interval (a power of two)."""
    out = []
    for phase, layout in enumerate(tr.layouts):
        ks = assignment[assignment[:, 0] == phase, 1]
        most = int(np.bincount(ks, minlength=layout.intervals).max()) if ks.size else 0
        out.append(max(FEWEST_SLOTS, 1 << max(most - 1, 0).bit_length()))
    return out[0], out[1]


def misfit_data(
    shape: FitShape,
    params: Parameters,
    times: np.ndarray,
    forces: np.ndarray,
    assignment: np.ndarray,
    filling_time: float,
    sigma: float | None = None,
    shift: float = 0.0,
) -> np.ndarray:
    """Each interval's slots: its samples' times, forces and weights 1 / (count max|F|^2), so
    that the misfit is the mean square of (calculated - measured) / max|measured| (or, given the
    samples' standard deviation ``sigma``, 1 / sigma^2: the sum of squared weighted residuals);
    an empty slot has weight 0 and the time of its interval's middle. The times are on a clock
    whose snatch is at ``shift`` (the assignment is made on the model's, times - shift)."""
    tr = shape.transcription
    used = assignment[:, 0] >= 0
    if not used.any():
        raise ProblemError("trace: no samples within the opening")
    if sigma is None:
        weight = 1.0 / (int(used.sum()) * float(np.max(np.abs(forces))) ** 2)
    else:
        weight = 1.0 / sigma**2
    p = params.vector(tr.n_coefficients)
    out = []
    for phase, (layout, count) in enumerate(zip(tr.layouts, shape.slots)):
        start, end = (float(v) for v in layout.phase.span(p))
        middles = np.array([layout.position(start, end, k, 0.5) for k in range(layout.intervals)])
        t = np.tile(filling_time * middles + shift, (count, 1))
        f = np.zeros((count, layout.intervals))
        wt = np.zeros((count, layout.intervals))
        for k in range(layout.intervals):
            mine = np.flatnonzero((assignment[:, 0] == phase) & (assignment[:, 1] == k))
            t[: mine.size, k], f[: mine.size, k], wt[: mine.size, k] = times[mine], forces[mine], weight
        out += [t.ravel(order="F"), f.ravel(order="F"), wt.ravel(order="F")]
    return np.concatenate(out)


def guide_data(tr: Transcription, params: Parameters, trace: Trace, window: float) -> np.ndarray:
    """The guide's weights at its points (0 inside the window around T_0), the coefficients of
    the spline through a coarse average of the trace (SPLINE_POINTS runs of its samples), and
    the spline's time range."""
    times, forces = binned(trace, SPLINE_POINTS)
    p = params.vector(tr.n_coefficients)
    T = []
    for phase, (k, s) in enumerate(guide_positions(tr)):
        layout = tr.layouts[phase]
        start, end = (float(v) for v in layout.phase.span(p))
        T.append(layout.position(start, end, k, s))
    T = np.concatenate(T)
    on = (np.abs(T - params.drag_only_until) >= window).astype(float)
    weights = on / (float(np.max(np.abs(forces))) ** 2 * max(int(on.sum()), 1))
    lo, hi = float(times[0]), float(times[-1])
    values = np.interp(np.linspace(lo, hi, SPLINE_POINTS), times, forces)
    return np.concatenate([weights, spline_coefficients(values), [lo, hi]])
