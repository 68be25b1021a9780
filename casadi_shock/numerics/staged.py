"""Direct collocation of a reefed opening: every stage's fill time a decision variable.

The segments of :mod:`casadi_shock.physics.stages` are collocated one after the other, each on
its own dimensionless time, with v and theta continuous at every boundary. The decision vector
starts with one t_f per inflation stage and one T_r per reefing line (where the stage's skirt
meets the line: a mesh boundary, fixed by its own equation d(a_i(T_r)) = d_r); then come the
segments' states. Each inflation stage's continuity equation is Q_i(1) = 1. A hold's length in
time is the cutter time less the end of its inflation. The system is square, built once per
stage structure and mesh with every number a parameter.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from casadi_shock.numerics.basis import Basis
from casadi_shock.numerics.compiled import compiled
from casadi_shock.numerics.memo import BUILDING, built
from casadi_shock.numerics.mesh import Collocation, PhaseLayout
from casadi_shock.numerics.transcription import collocation_equations, speed_scale, state_scale
from casadi_shock.physics import equations
from casadi_shock.physics.stages import Structure, segment_span, segments, stage_area, symbols


class StagedTranscription:
    """The collocation equations of one stage structure on one mesh.

    Attributes
    ----------
    nlp
        ``{"x": w, "p": p, "f": 0, "g": g}``.
    layouts
        Per segment, where its states lie in w.
    timing
        (w, p) -> per segment (T_start, T_end, scale, origin): its span in its stage's T, the
        stage's t_f (a hold's length in time), and the real time at T = 0 of its stage.
    node_forces
        (w, p) -> the force at every node of every segment, segment after segment.

    The equations (``nlp``, ``residuals``, ``jacobians``) and ``node_forces`` are built on first
    use; the layouts, sizes and ``timing`` at once.
    """

    def __init__(self, structure: Structure, mesh: Collocation) -> None:
        self.structure, self.mesh = structure, mesh
        self.basis = Basis.of(mesh.degree, mesh.scheme)
        self.segments = segments(structure)
        lines = structure.n_lines
        self.n_stages = lines + 1
        points = mesh.degree + 1
        offset = self.n_stages + lines  # the fill times, then the T_r
        layouts = []
        for segment in self.segments:
            layout = PhaseLayout(segment, mesh.intervals_of(segment.kind), offset, points)
            layouts.append(layout)
            offset += layout.size
        self.layouts = tuple(layouts)
        self.n_variables = offset

        self.symbols = symbols(structure)
        self._w = ca.SX.sym("w", offset)
        self._spans = self._segment_spans()
        self.timing_expression = ca.horzcat(*(ca.vertcat(*span) for span in self._spans))
        self.timing = ca.Function("timing", [self._w, self.symbols.p], [self.timing_expression])
        self._built: dict[str, object] = {}

    @property
    def nlp(self) -> dict:
        return self._once("nlp", self._equations)

    @property
    def residuals(self) -> ca.Function:
        w, p = self._w, self.symbols.p
        return self._once("residuals", lambda: ca.Function("residuals", [w, p], [self.nlp["g"]]))

    @property
    def node_forces(self) -> ca.Function:
        """Compiled where the cache holds it (then its graph is never built)."""
        identity = (self.structure, self.mesh)
        return self._once("node_forces", lambda: compiled("staged_node_forces", self._node_forces, *identity))

    def _once(self, name: str, build):
        """A part built on first use, by one thread (the others wait for it): a cold solve whose
        NLP the compiled cache holds builds no equations (1.4 s of a reefed command's 2)."""
        with BUILDING:
            if name not in self._built:
                self._built[name] = build()
            return self._built[name]

    def _segment_spans(self) -> list[tuple]:
        """Per segment: (T_start, T_end, scale, origin), as :attr:`timing` gives them."""
        S, w, lines = self.symbols, self._w, self.structure.n_lines
        fill = [w[i] for i in range(self.n_stages)]
        kinks = [w[self.n_stages + i] for i in range(lines)]
        out, origin = [], 0.0
        for segment in self.segments:
            stage = segment.stage
            scale = fill[stage]
            T_start, T_end = segment_span(segment, S.P.drag_only_until, kinks)
            if segment.kind == "hold":
                origin = origin + fill[stage]  # the hold starts where the stage's inflation ends
                scale = S.lines[stage].cutter_time - origin
            out.append((T_start, T_end, scale, origin))
            if segment.kind == "hold":
                origin = S.lines[stage].cutter_time
        return out

    def _equations(self) -> dict:
        S, w, structure = self.symbols, self._w, self.structure
        P, p = S.P, S.p
        kinks = [w[self.n_stages + i] for i in range(structure.n_lines)]
        g = []
        state = ca.vertcat(P.velocity / speed_scale(P), P.angle)  # 1 where v_s is the scale
        for segment, layout, (T_start, T_end, scale, _) in zip(self.segments, self.layouts, self._spans):
            if segment.fills:
                start = ca.vertcat(state[0], state[1], state[2] if segment.kind == "taut" else 0)
            else:
                start = state[:2]

            def rates(T, x, segment=segment, scale=scale):
                return segment.rates(T, x, scale, p)

            scaled = state_scale(P, segment)
            ruler = layout.ruler(T_start, T_end)
            final, equations_ = collocation_equations(self.basis, layout, w, start, ruler, rates, scaled)
            g.append(equations_)
            if segment.kind in ("taut", "disreef"):
                g.append(final[2] - 1)  # the stage's continuity equation: Q_i(1) = 1
            state = final
        for stage in range(structure.n_lines):
            if structure.taut_from_start(stage):  # on the line from the start: no free segment
                g.append(kinks[stage] - (P.drag_only_until if stage == 0 else 0.0))
                continue
            # T_r: Eq 18's skirt along a_i meets the line's circle
            a = stage_area(structure, S, stage, kinks[stage])
            d = equations.inlet_diameter(P, equations.projected_diameter(P, a))
            g.append(d / S.lines[stage].diameter - 1)
        return {"x": w, "p": p, "f": 0, "g": ca.vertcat(*g)}

    def _node_forces(self) -> ca.Function:
        P, p, w = self.symbols.P, self.symbols.p, self._w
        forces = [
            self._forces(segment, layout, w, layout.ruler(T_start, T_end), scale, state_scale(P, segment), p)
            for segment, layout, (T_start, T_end, scale, _) in zip(self.segments, self.layouts, self._spans)
        ]
        # no cse: merging the common subexpressions took 0.42 s of a cold reefed command, to save
        # 0.35 ms of each evaluation (one a solve) on the G-11A's (64k operations against 21k)
        return ca.Function("node_forces", [w, p], [ca.vertcat(*forces)])

    def _forces(self, segment, layout, w, ruler, scale, scaled, p) -> ca.SX:
        position, _ = ruler
        columns = ca.reshape(w[layout.offset : layout.offset + layout.size], segment.n_states, -1)
        positions = [(k, tau) for k in range(layout.intervals) for tau in self.basis.tau]
        positions.append((layout.intervals - 1, 1.0))
        return ca.vertcat(
            *(
                segment.outputs(position(k, tau), columns[:, i] * scaled, scale, p)[0]
                for i, (k, tau) in enumerate(positions)
            )
        )

    def node_shares(self, segment: int) -> np.ndarray:
        """Where a segment's nodes lie, as shares of its span (every interval's start and
        collocation points, then its end)."""
        m = self.layouts[segment].intervals
        return np.array([*((k + tau) / m for k in range(m) for tau in self.basis.tau), 1.0])

    def node_slices(self) -> list[slice]:
        """Where each segment's nodes lie in :attr:`node_forces`' output."""
        out, at = [], 0
        for segment in range(len(self.segments)):
            count = len(self.node_shares(segment))
            out.append(slice(at, at + count))
            at += count
        return out

    def interval_function(self, segment: int) -> ca.Function:
        """(s, Z, T_start, T_end, scale, p) -> (T, x, outputs, dF/ds, d2F/ds2) on one interval
        of a segment, Z its (unscaled) node states as columns."""
        return _interval_function(self, segment)

    @property
    def jacobians(self) -> ca.Function:
        """(w, p) -> (dg/dw, dg/dp), for the implicit function theorem."""
        return self._once("jacobians", self._jacobians)

    def _jacobians(self) -> ca.Function:
        w, p, g = self.nlp["x"], self.nlp["p"], self.nlp["g"]
        return ca.Function("jacobians", [w, p], [ca.jacobian(g, w), ca.jacobian(g, p)])

    @property
    def decision(self) -> ca.SX:
        return self._w


@built(64)
def _interval_function(tr: StagedTranscription, index: int) -> ca.Function:
    segment, layout = tr.segments[index], tr.layouts[index]
    s = ca.SX.sym("s")
    Z = ca.SX.sym("Z", segment.n_states, len(tr.basis.tau))
    T_start, T_end, scale = ca.SX.sym("T_start"), ca.SX.sym("T_end"), ca.SX.sym("scale")
    p = tr.symbols.p
    k = ca.SX.sym("k")
    T = T_start + (T_end - T_start) * (k + s) / layout.intervals
    x = sum((L * Z[:, j] for j, L in enumerate(tr.basis.lagrange(s))), ca.SX.zeros(segment.n_states))
    outputs = segment.outputs(T, x, scale, p)
    dF = ca.jacobian(outputs[0], s)
    return ca.Function(
        f"interval_{index}",
        [s, Z, k, T_start, T_end, scale, p],
        [T, x, outputs, dF, ca.jacobian(dF, s)],
    )


@built(16)
def staged_transcription(structure: Structure, mesh: Collocation) -> StagedTranscription:
    """The staged transcription of a structure and mesh, built on first use and kept."""
    return StagedTranscription(structure, mesh)
