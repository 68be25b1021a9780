"""The force's maximum on the collocation polynomials, for one case or many at once.

Per phase, the nodes' local maxima within PEAK_TIE of the highest (at most PEAKS_REFINED) are
refined by Newton's steps on dF/ds = 0, one stopping at an inner interval end going on in the
neighbour (the docs' numerics page).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from casadi_shock.memo import built
from casadi_shock.numerics.compiled import compiled
from casadi_shock.numerics.interpolation import on_interval
from casadi_shock.numerics.mapped import evaluate_columns
from casadi_shock.numerics.mesh import PhaseLayout
from casadi_shock.numerics.transcription import Transcription

#: Newton steps toward a maximum on an interval's polynomial (quadratic from a node: a handful
#: reach machine precision).
REFINEMENT_STEPS = 8
#: Local maxima among the nodes within this share of the highest are refined too, at most
#: PEAKS_REFINED of them.
PEAK_TIE = 0.02
PEAKS_REFINED = 3
#: A maximum inside a segment is taken over the highest segment end only where it beats it by
#: more than this share: a force flat to the last digits (a tethered hold) has no time of maximum.
END_TIE = 1e-9


@dataclass(frozen=True)
class Peak:
    """A maximum of the force: where (T; phase, interval, local s) and how high."""

    T: float
    force: float
    phase: int
    interval: int
    s: float


def held(tr: Transcription, phase: int, interval: int, s: float) -> bool:
    """Is a maximum held at an end of its phase (T = 0, T_0 on either side, or T = 1), where the
    force need not be stationary and the maximiser cannot move?"""
    at_start = interval == 0 and s == 0.0
    at_end = interval == tr.layouts[phase].intervals - 1 and s == 1.0
    return bool(at_start or at_end)


@built(16)
def refiners(tr: Transcription) -> tuple[ca.Function, ...]:
    """Per segment: (s, Z, k, head, p) -> (s*, T*, F*), Newton's steps from s toward a maximum of
    Eq 28's F(s) on interval k, kept in [0, 1], still where F is not concave (compiled if cached)."""
    return tuple(
        compiled(f"refine_{layout.phase.name}", lambda: _refiner(tr, layout), *tr.identity, REFINEMENT_STEPS)
        for layout in tr.layouts  # compiled() calls its builder, where it does, before it returns
    )


def _refiner(tr: Transcription, layout: PhaseLayout) -> ca.Function:
    inputs, T, _, outputs = on_interval(tr, layout)
    s, Z, k, tf, p = inputs
    force = outputs[0]
    dF = ca.jacobian(force, s)
    # the subexpressions of p alone taken out once, so that the unrolled steps do not repeat them
    reduced, symbols, parametric = ca.extract_parametric(
        [T, force, dF, ca.jacobian(dF, s)], p, {"extract_trivial": True}
    )
    q_symbols, q = ca.vertcat(*symbols), ca.vertcat(*parametric)
    slopes = ca.Function("slopes", [s, Z, k, tf, q_symbols], ca.cse(reduced))
    s_i = s
    for _ in range(REFINEMENT_STEPS):
        _, _, dF_i, d2F_i = slopes(s_i, Z, k, tf, q)
        step = ca.if_else(d2F_i < 0, -dF_i / d2F_i, 0)
        s_i = ca.fmin(1, ca.fmax(0, s_i + step))
    T_i, F_i, _, _ = slopes(s_i, Z, k, tf, q)
    return ca.Function(f"refine_{layout.phase.name}", inputs, [s_i, T_i, F_i])


def locate_peak(
    tr: Transcription,
    w: np.ndarray,
    p: np.ndarray,
    segments: tuple[int, ...] | None = None,
    end_tie: float = END_TIE,
) -> Peak:
    """The force's maximum over the given segments (every one by default) of one solution;
    ``phase`` is the segment it lies in (see :func:`locate_peaks`)."""
    forces = tr.node_forces(w, p)[:, None]
    found = locate_peaks(tr, w[:, None], p[:, None], forces, segments=segments, end_tie=end_tie)
    return Peak(*(kind(column[0]) for kind, column in zip((float, float, int, int, float), found)))


def locate_peaks(
    tr: Transcription,
    W: np.ndarray,
    P: np.ndarray,
    forces: np.ndarray,
    threads: int | None = None,
    segments: tuple[int, ...] | None = None,
    end_tie: float = END_TIE,
) -> tuple[np.ndarray, ...]:
    """(T, F_max, segment, interval, s) of the maximum over the given segments (default: all) of
    every case (a column of W and of P), from Eq 28 at its nodes (``forces``, a column per case),
    in a few mapped calls; ``end_tie``: see :data:`END_TIE`."""
    count = W.shape[1]
    points = len(tr.basis.tau)
    slices = tr.node_slices()
    chosen_segments = range(len(tr.layouts)) if segments is None else segments
    local = np.zeros(forces.shape, dtype=bool)
    for index in chosen_segments:  # no higher neighbour in its segment
        rows = slices[index]
        F, mine = forces[rows], local[rows]
        mine[:] = True
        mine[1:] &= F[1:] >= F[:-1]
        mine[:-1] &= F[:-1] >= F[1:]
    candidate = np.where(local, forces, -np.inf)
    order = np.argsort(-candidate, axis=0)[:PEAKS_REFINED]  # highest first
    top = candidate[order, np.arange(count)]
    chosen = top >= top[0] * (1 - PEAK_TIE)
    rank, case = np.nonzero(chosen)
    node = order[rank, case]
    starts = np.array([rows.start for rows in slices])
    phase = np.searchsorted(starts, node, side="right") - 1
    k, j = np.divmod(node - starts[phase], points)
    s = tr.basis.tau[j]
    intervals = np.array([layout.intervals for layout in tr.layouts])
    at_end = k == intervals[phase]  # a segment's final state: s = 1 on its last interval
    k[at_end], s[at_end] = intervals[phase][at_end] - 1, 1.0
    direction = np.zeros(len(case), int)
    best = {
        "T": np.full(count, np.nan),
        "force": np.full(count, -np.inf),
        "phase": np.zeros(count, int),
        "interval": np.zeros(count, int),
        "s": np.zeros(count),
    }
    while len(case):
        pending = []
        for ph in chosen_segments:
            mine = phase == ph
            if not mine.any():
                continue
            c, kk, d = case[mine], k[mine], direction[mine]
            s_end, T, F = _refine(tr, ph, W, P, c, kk, s[mine], threads)
            higher = F > best["force"][c]
            # the same case may appear twice in a round: keep the highest of its refinements
            for index in np.flatnonzero(higher)[np.argsort(F[higher])]:
                if F[index] > best["force"][c[index]]:
                    found = {"T": T[index], "force": F[index], "phase": ph, "interval": kk[index]}
                    for name, value in {**found, "s": s_end[index]}.items():
                        best[name][c[index]] = value
            left = (s_end == 0.0) & (kk > 0) & (d <= 0)
            right = (s_end == 1.0) & (kk < intervals[ph] - 1) & (d >= 0)
            for hop, step, start in ((left, -1, 1.0), (right, 1, 0.0)):
                n_hop = np.count_nonzero(hop)
                if n_hop:
                    pending.append(
                        (
                            c[hop],
                            np.full(n_hop, ph),
                            kk[hop] + step,
                            np.full(n_hop, start),
                            np.full(n_hop, step),
                        )
                    )
        if not pending:
            break
        case, phase, k, s, direction = (np.concatenate(parts) for parts in zip(*pending))
    if end_tie:
        _prefer_ends(tr, W, P, forces, slices, chosen_segments, best, end_tie)
    return best["T"], best["force"], best["phase"], best["interval"], best["s"]


def _prefer_ends(tr, W, P, forces, slices, chosen_segments, best, end_tie) -> None:
    """Move each case's maximum to the highest segment end it does not beat by ``end_tie``."""
    ends = [(index, first) for index in chosen_segments for first in (True, False)]
    values = forces[[slices[i].start if first else slices[i].stop - 1 for i, first in ends]]
    F = values.max(axis=0)
    tied = best["force"] <= F + end_tie * np.abs(F)
    if not tied.any():  # every maximum beats every end
        return
    top = np.argmax(values, axis=0)
    intervals = np.array([layout.intervals for layout in tr.layouts])[best["phase"]]
    at_start = (best["interval"] == 0) & (best["s"] == 0.0)
    at_end = (best["interval"] == intervals - 1) & (best["s"] == 1.0)
    taken = ~(at_start | at_end) & tied
    for case in np.flatnonzero(taken):
        index, first = ends[top[case]]
        T_start, T_end = tr.timing_at(W[:, case], P[:, case])[:2, index]
        best["T"][case] = T_start if first else T_end
        best["force"][case], best["phase"][case] = F[case], index
        best["interval"][case], best["s"][case] = (
            (0, 0.0) if first else (tr.layouts[index].intervals - 1, 1.0)
        )


def _refine(
    tr: Transcription,
    phase: int,
    W: np.ndarray,
    P: np.ndarray,
    case: np.ndarray,
    k: np.ndarray,
    s: np.ndarray,
    threads: int | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Newton's steps toward a maximum of the force on interval k[i] of a segment, for case[i]."""
    Z = tr.layouts[phase].columns(W, k, case)
    out = evaluate_columns(refiners(tr)[phase], threads, s, Z, k, W[: tr.n_head, case], P[:, case])
    return tuple(v.ravel() for v in out)
