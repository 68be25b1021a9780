"""The collocation equations as MX calls of one small SX Function per segment mapped over its
intervals, and one for the equations between them: the same equations as
:attr:`Transcription.residuals` (in another order), whose derivatives CasADi builds per interval
rather than over the whole mesh. An NLP that adds unknowns to the parameters (a fit's
polynomials, every one in every interval's equations) builds its Hessian in a fraction of the time.
"""

from __future__ import annotations

import casadi as ca

from casadi_shock.memo import built
from casadi_shock.numerics.collocation import interval_equations, state_scale
from casadi_shock.numerics.transcription import Transcription, case_rates


@built(16)
def interval_functions(tr: Transcription) -> tuple[ca.Function, ...]:
    """Per segment: (Z, following, k, head, p) -> interval k's collocation equations, Z its scaled
    states (one column a point), ``following`` the next interval's first (the segment's last
    state after its last interval), ``head`` w's fill times and T_r."""
    P, p = tr.symbols.P, tr.symbols.p
    out = []
    for index, (segment, layout) in enumerate(zip(tr.segments, tr.layouts)):
        nx, points = segment.n_states, layout.n_points
        Z, following = ca.SX.sym("Z", nx, points), ca.SX.sym("following", nx)
        k, head = ca.SX.sym("k"), ca.SX.sym("head", tr.n_head)
        T_start, T_end, scale, _ = tr.spans(head)[index]
        rates = case_rates(segment, scale, p)

        def position(tau, T_start=T_start, T_end=T_end):
            return layout.position(T_start, T_end, k, tau)

        columns = [Z[:, j] for j in range(points)]
        h = layout.step(T_start, T_end, k)
        g = interval_equations(tr.basis, columns, following, position, h, rates, state_scale(P, segment))
        out.append(ca.Function(f"intervals_{segment.name}", [Z, following, k, head, p], [ca.vertcat(*g)]))
    return tuple(out)


def interval_columns(tr: Transcription, segment: int, w):
    """Every interval's scaled states of a segment side by side (``w`` a symbol), and their
    indices, for a map over the intervals."""
    layout = tr.layouts[segment]
    nx, points = layout.phase.n_states, layout.n_points
    block = w[layout.offset : layout.offset + layout.intervals * points * nx]
    return ca.reshape(block, nx, points * layout.intervals), ca.DM(range(layout.intervals)).T


def residual_parts(tr: Transcription, w) -> list[tuple[ca.Function, list, int]]:
    """g of the transcription as parts, each (function, its inputs but the case's vector p, which
    is its last, copies): the joins, then every segment's intervals mapped (``w`` MX)."""
    parts = [(tr.joins, [w], 1)]
    head = w[: tr.n_head]
    for segment, (layout, function) in enumerate(zip(tr.layouts, interval_functions(tr))):
        nodes, intervals = interval_columns(tr, segment, w)
        points = layout.n_points
        following = ca.horzcat(
            *[nodes[:, (k + 1) * points] for k in range(layout.intervals - 1)], layout.final(w)
        )
        parts.append((function, [nodes, following, intervals, head], layout.intervals))
    return parts


def mapped_residuals(tr: Transcription, w: ca.MX, p: ca.MX) -> ca.MX:
    """g(w, p) of the transcription as MX (``w`` and ``p`` MX expressions): its joins, then every
    segment's intervals by one mapped call."""
    parts = residual_parts(tr, w)
    return ca.vertcat(*[ca.vec((f if count == 1 else f.map(count))(*a, p)) for f, a, count in parts])
