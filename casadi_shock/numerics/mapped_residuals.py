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
from casadi_shock.numerics.parametric import split
from casadi_shock.numerics.transcription import Transcription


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
        constants, reduced = split(segment.rates)
        q = constants(p)

        def rates(T, x, scale=scale, q=q):
            return reduced(T, x, scale, q)

        def position(tau, T_start=T_start, T_end=T_end):
            return layout.position(T_start, T_end, k, tau)

        columns = [Z[:, j] for j in range(points)]
        h = layout.step(T_start, T_end, k)
        g = interval_equations(tr.basis, columns, following, position, h, rates, state_scale(P, segment))
        out.append(ca.Function(f"intervals_{segment.name}", [Z, following, k, head, p], [ca.vertcat(*g)]))
    return tuple(out)


def mapped_residuals(tr: Transcription, w: ca.MX, p: ca.MX) -> ca.MX:
    """g(w, p) of the transcription as MX (``w`` and ``p`` MX expressions): its joins, then every
    segment's intervals by one mapped call."""
    g = [tr.joins(w, p)]
    head = w[: tr.n_head]
    for segment, (layout, function) in enumerate(zip(tr.layouts, interval_functions(tr))):
        nx, points, n = layout.phase.n_states, layout.n_points, layout.intervals
        nodes = ca.reshape(w[layout.offset : layout.offset + n * points * nx], nx, n * points)
        final = w[layout.final_index : layout.offset + layout.size]
        following = ca.horzcat(*[nodes[:, (k + 1) * points] for k in range(n - 1)], final)
        intervals = ca.DM(range(n)).T
        g.append(ca.vec(function.map(n)(nodes, following, intervals, head, p)))
    return ca.vertcat(*g)
