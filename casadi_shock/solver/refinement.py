"""Where a mesh whose solution fails its verification is refined.

An unreefed mesh is graded in a drag-only phase many deceleration or turning times long, else
split where the collocation defect is largest; a reefed mesh doubles the intervals of the kinds
of segment whose own error is largest. The docs' numerical-method page explains both.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from casadi_shock.errors import SolverError
from casadi_shock.numerics.collocation import speed_scale_of
from casadi_shock.numerics.cvodes import march_segment
from casadi_shock.numerics.defects import interval_defects
from casadi_shock.numerics.mesh import MOST_GRADING, Collocation
from casadi_shock.numerics.transcription import Transcription
from casadi_shock.physics import equations
from casadi_shock.physics.parameters import Parameters
from casadi_shock.physics.stages import KINDS

#: A drag-only period of more deceleration times tau per interval is graded: at least GRADED_INTERVALS
#: geometric intervals, the first no wider than tau, graded by a power of ten (few transcriptions to build).
TAUS_PER_INTERVAL = 32
GRADED_INTERVALS = 16


def resolving(collocation: Collocation, params: Parameters, filling_time: float) -> Collocation:
    """The mesh graded to follow a drag-only period many deceleration times tau
    (v = v_s / (1 + t / tau) without gravity) or turning times v_s / (g sin theta_s) long, which
    equal intervals cannot follow. Raises SolverError where even the finest grading cannot."""
    if params.tethered:  # the speed is held: nothing to follow
        return collocation
    tau, turning = float(equations.deceleration_time(params)), equations.turning_time(params)
    taus = params.drag_only_until * filling_time / min(tau, turning)
    if taus <= TAUS_PER_INTERVAL * collocation.drag_only_intervals:
        return collocation
    intervals = max(GRADED_INTERVALS, collocation.drag_only_intervals)
    grading = max(10.0, collocation.drag_only_grading)
    while grading < MOST_GRADING and _first_width(intervals, grading) * taus > 1:
        grading *= 10
    if _first_width(intervals, min(grading, MOST_GRADING)) * taus > 1:
        how = (
            f"gravity turns the load's path in v_s / (g sin theta_s) = {turning:.3g} s"
            if turning < tau
            else f"drag decelerates the load in tau = {tau:.3g} s"
        )
        raise SolverError(
            f"no verified filling time: {how}, {1 / taus:.2g} of its drag-only period (t_f about"
            f" {filling_time:.4g} s), less than the first interval of a mesh graded 1:{MOST_GRADING:g}"
            " follows"
        )
    # a drag-only phase split where its error was largest gives way to the graded one
    return dataclasses.replace(
        collocation,
        drag_only_intervals=intervals,
        drag_only_grading=min(grading, MOST_GRADING),
        edges=(None, collocation.edges[1]),
    )


def _first_width(intervals: int, grading: float) -> float:
    """The first interval's share of a drag-only phase of ``intervals`` intervals graded 1:``grading``."""
    return Collocation(drag_only_intervals=intervals, drag_only_grading=grading).phase_edges(0)[1]


def split_worst(tr: Transcription, w: np.ndarray, p: np.ndarray, share: float) -> Collocation:
    """The mesh with its intervals split where the solution's defect is at least ``share`` of
    the largest (every interval where the defects say nothing)."""
    defects = interval_defects(tr, w, p)
    worst = max(float(np.nanmax(d)) for d in defects)
    if not np.isfinite(worst) or worst == 0:
        return tr.collocation.refined()
    return tr.collocation.split(tuple(~(d < share * worst) for d in defects))


def finer(
    collocation: Collocation,
    params: Parameters,
    tr: Transcription,
    w: np.ndarray,
    p: np.ndarray,
    first: bool,
    share: float,
    failed: tuple[int, ...] = (),
) -> Collocation:
    """The next mesh after a failed verification: graded where the drag-only period asks (after
    the first mesh only), else split where the defect is largest; a reefed one's worst kinds of
    segment doubled, with those whose force maximum failed (``failed``)."""
    if tr.chained:
        if failed and all(tr.segments[i].kind == "open" for i in failed):  # the rest verified
            return _refined(tr, collocation, ("open",))
        kinds = worst_kinds(tr, p, w)
        kinds += tuple(dict.fromkeys(tr.segments[i].kind for i in failed if tr.segments[i].kind not in kinds))
        return _refined(tr, collocation, kinds)
    graded = resolving(collocation, params, float(w[0])) if first else collocation
    return graded if graded != collocation else split_worst(tr, w, p, share)


def doubled(tr: Transcription) -> Collocation:
    """The next mesh after IPOPT found no solution: twice the intervals everywhere."""
    return _refined(tr, tr.collocation, KINDS) if tr.chained else tr.collocation.refined()


def _refined(tr: Transcription, collocation: Collocation, kinds: tuple[str, ...]) -> Collocation:
    """Twice the intervals of the given kinds of a chain's segments; where the chain is the
    report's opening and the open phase, its two phases refined as the report's opening is."""
    if tr.n_lines:
        return collocation.refined_kinds(kinds)
    if set(kinds) & {"drag_only", "inflation"}:
        collocation = collocation.refined()
    return collocation.refined_kinds(("open",)) if "open" in kinds else collocation


def largest(tr: Transcription, collocation: Collocation) -> int:
    """The most intervals of any segment a mesh gives the transcription's opening."""
    if not tr.chained:
        return max(collocation.intervals)
    return (
        collocation.most_intervals if tr.n_lines else max(*collocation.intervals, collocation.open_intervals)
    )


def worst_kinds(tr: Transcription, p: np.ndarray, w: np.ndarray) -> tuple[str, ...]:
    """The kinds of segment whose own error (integrated from the collocated start, against the
    collocated end) is at least a tenth of the largest."""
    timing = tr.timing_at(w, p)
    speed = speed_scale_of(p)  # the states' scale
    errors: dict[str, float] = {}
    for index, (segment, layout) in enumerate(zip(tr.segments, tr.layouts)):
        start = np.asarray(layout.nodes(w)[0, 0], dtype=float).copy()
        end = np.asarray(layout.final(w), dtype=float).copy()
        start[0] *= speed
        end[0] *= speed
        try:
            found = march_segment(segment, start, timing[:3, index], p).ravel()
        except SolverError:
            return KINDS
        scale = np.array([speed, 1.0, 1.0])[: segment.n_states]
        errors[segment.kind] = max(errors.get(segment.kind, 0.0), float(np.max(np.abs(found - end) / scale)))
    worst = max(errors.values())
    if not np.isfinite(worst) or worst == 0:
        return KINDS
    return tuple(kind for kind, error in errors.items() if error >= 0.1 * worst)
