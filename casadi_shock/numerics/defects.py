"""Each interval's defect: its polynomial's slope against the phase's rates between the collocation
points, where refinement splits a failing mesh (the docs' numerics page)."""

from __future__ import annotations

import casadi as ca
import numpy as np

from casadi_shock.memo import built
from casadi_shock.numerics.collocation import state_scale
from casadi_shock.numerics.interpolation import on_interval
from casadi_shock.numerics.mapped import mapped
from casadi_shock.numerics.transcription import Transcription


@built(16)
def defect_functions(tr: Transcription) -> tuple[ca.Function, ...]:
    """Per segment: (s, Z, k, head, p) -> the scaled defect dx/ds - h_k dx/dT at position s of
    interval k (zero at the collocation points)."""
    P = tr.symbols.P
    out = []
    for index, layout in enumerate(tr.layouts):
        phase = layout.phase
        inputs, T, x, _ = on_interval(tr, layout)
        s, _, k, head, p = inputs
        T_start, T_end, scale, _ = tr.spans(head)[index]
        h = layout.step(T_start, T_end, k)
        defect = (ca.jacobian(x, s) - h * phase.rates(T, x, scale, p)) / state_scale(P, phase)
        out.append(ca.Function(f"defect_{phase.name}", inputs, [defect]))
    return tuple(out)


def interval_defects(tr: Transcription, w: np.ndarray, p: np.ndarray) -> list[np.ndarray]:
    """Per segment, each interval's largest scaled defect, at the midpoints between its nodes."""
    stops = np.concatenate([[0.0], tr.basis.tau[1:], [1.0]])
    middles = (stops[:-1] + stops[1:]) / 2
    out = []
    for phase, layout in enumerate(tr.layouts):
        k = np.repeat(np.arange(layout.intervals), len(middles))
        s = np.tile(middles, layout.intervals)
        function = mapped(defect_functions(tr)[phase], len(s))
        defect = np.abs(np.asarray(function(s, layout.columns(w, k), k, w[: tr.n_head], p)))
        out.append(defect.max(axis=0).reshape(layout.intervals, len(middles)).max(axis=1))
    return out
