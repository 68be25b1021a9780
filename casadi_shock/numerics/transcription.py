"""Direct collocation of an opening's chain of segments, every inflation's fill time a decision
variable.

The chain is [drag-only, inflation]; a reefed opening adds per line its stage's free and taut
segments and its hold, and the open canopy's phase may follow the last inflation
(:mod:`casadi_shock.physics.stages`). Each interval's Lagrange polynomial meets its segment's
rates at the collocation points; v and theta are continuous across segments; each inflation's Q
starts at 0 and its Eq 27, Q_i(1) = 1, fixes its t_f. w holds one t_f per stage and one T_r per
line (fixed by d(a_i(T_r)) = d_r), then the states; a hold lasts the cutter time less its
inflation's end, the open phase its end less the last inflation's. The square g(w, p) = 0 is built
once per structure and mesh, on first use (never where the compiled cache holds every Function a
solve needs); the docs' numerics page explains the method.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

from casadi_shock.memo import built, built_once
from casadi_shock.numerics.basis import Basis
from casadi_shock.numerics.buffers import evaluate_dense
from casadi_shock.numerics.collocation import collocation_equations, speed_scale, speed_scale_of, state_scale
from casadi_shock.numerics.compiled import compiled
from casadi_shock.numerics.mesh import Collocation, PhaseLayout
from casadi_shock.numerics.parametric import split
from casadi_shock.physics import equations
from casadi_shock.physics.parameters import SCALARS, Parameters
from casadi_shock.physics.stages import Structure, Symbols, segment_span, segments, stage_area, symbols

__all__ = ["Transcription", "chain_transcription", "transcription"]


class Transcription:
    """The collocation equations of one opening's structure on one mesh, built once and solved
    for many cases. The equations are built on first use, once; the layouts and sizes at once.

    Attributes
    ----------
    nlp
        ``{"x": w, "p": p, "f": 0, "g": g}``: the square system as an NLP with no objective.
    residuals
        (w, p) -> g.
    node_force_function
        (w, p) -> Eq 28's force at every interval's points and each segment's end.
    timing
        (w, p) -> per segment (T_start, T_end, scale, origin): its span in its stage's T, the
        stage's t_f (a hold's or the open phase's length in time), and the real time at T = 0 of
        its stage (of the hold or open phase itself).
    layouts
        Per segment, where its states lie in w.
    """

    def __init__(self, structure: Structure, collocation: Collocation) -> None:
        self.structure = structure
        self.collocation = collocation
        self.basis = Basis.of(collocation.degree, collocation.scheme)
        self.segments = segments(structure)
        self.n_lines = structure.n_lines
        self.n_stages = self.n_lines + 1
        points = collocation.degree + 1
        offset = self.n_stages + self.n_lines  # the fill times, then the T_r
        layouts = []
        for index, segment in enumerate(self.segments):
            # the report's two phases take the mesh's edges or grading, reefed or not followed
            edges = collocation.phase_edges(index) if not self.n_lines and index < 2 else None
            if segment.kind == "open":
                edges = collocation.open_edges()
            layout = PhaseLayout(segment, collocation.intervals_of(segment.kind), offset, points, edges)
            layouts.append(layout)
            offset += layout.size
        self.layouts = tuple(layouts)
        self.n_variables = offset
        self.n_parameters = structure.size
        #: The fill times and T_r leading w: with the case's numbers, every segment's span and scale.
        self.n_head = self.n_stages + self.n_lines

    @property
    def n_coefficients(self) -> int:
        return self.structure.n_coefficients

    @property
    def tethered(self) -> bool:
        return self.structure.tethered

    @property
    def chained(self) -> bool:
        """Solved, verified and searched segment by segment (reefing lines, or the open phase)."""
        return self.structure.chained

    @property
    def last_inflation(self) -> int:
        """The index of the last inflation's segment (the open phase, if any, follows it)."""
        return len(self.segments) - 1 - int(self.structure.after)

    @property
    def identity(self) -> tuple:
        """What makes this transcription: its structure and mesh."""
        return self.structure, self.collocation

    def result_stages(self) -> list[tuple[str, str, tuple[int, ...]]]:
        """The stages of the results: (name, kind, segment indices), in time order; an unreefed
        opening's inflation is "inflation" (its drag-only period with it), a reefed one's last
        "disreef"; the open phase is "open"."""
        if not self.chained:
            return [("inflation", "inflation", tuple(range(len(self.segments))))]
        out = []
        for stage in range(self.n_stages):
            inflation = tuple(
                i for i, s in enumerate(self.segments) if s.stage == stage and s.kind not in ("hold", "open")
            )
            name = (
                f"reefed {stage + 1}" if stage < self.n_lines else "disreef" if self.n_lines else "inflation"
            )
            out.append((name, "inflation", inflation))
            holds = tuple(i for i, s in enumerate(self.segments) if s.stage == stage and s.kind == "hold")
            if holds:
                out.append((f"hold {stage + 1}", "hold", holds))
        if self.structure.after:
            out.append(("open", "open", (len(self.segments) - 1,)))
        return out

    @built_once
    def symbols(self) -> Symbols:
        """The case's numbers as symbols: the model's Parameters, the reefing lines, the vector."""
        if self.chained:
            return symbols(self.structure)
        P, p = Parameters.symbolic(self.n_coefficients)
        return Symbols(P, (), p)

    @built_once
    def decision(self) -> ca.SX:
        """w as a symbol."""
        return ca.SX.sym("w", self.n_variables)

    @built_once
    def _spans(self) -> list[tuple]:
        return self.spans(self.decision[: self.n_head])

    def spans(self, head: ca.SX) -> list[tuple]:
        """Per segment: :attr:`timing`'s (T_start, T_end, scale, origin) as expressions of w's head
        (the fill times, then the T_r) and the case's symbols."""
        S = self.symbols
        fill = [head[i] for i in range(self.n_stages)]
        kinks = [head[self.n_stages + i] for i in range(self.n_lines)]
        out, origin = [], 0.0
        for segment in self.segments:
            stage = segment.stage
            scale = fill[stage]
            if segment.span is not None:
                T_start, T_end = segment.span(S.p)
            else:
                T_start, T_end = segment_span(segment, S.P.drag_only_until, kinks)
            if segment.kind in ("hold", "open"):
                origin = origin + fill[stage]  # it starts where the stage's inflation ends
                scale = (S.until if segment.kind == "open" else S.lines[stage].cutter_time) - origin
            out.append((T_start, T_end, scale, origin))
            if segment.kind == "hold":
                origin = S.lines[stage].cutter_time
        return out

    @built_once
    def timing_expression(self) -> ca.SX:
        """:attr:`timing` as an expression of :attr:`decision` and the parameters' symbols."""
        return ca.horzcat(*(ca.vertcat(*span) for span in self._spans))

    @built_once
    def timing(self) -> ca.Function:
        return ca.Function("timing", [self.decision, self.symbols.p], [self.timing_expression])

    def timing_at(self, w: np.ndarray, p: np.ndarray) -> np.ndarray:
        """:attr:`timing` at one solution, as numbers (unreefed: [0, T_0] and [T_0, 1] by t_f from
        t = 0, without building the Function)."""
        if self.chained:
            return np.asarray(self.timing(w, p))
        T_0, filling_time = float(p[SCALARS.index("drag_only_until")]), float(w[0])
        return np.array([[0.0, T_0], [T_0, 1.0], [filling_time, filling_time], [0.0, 0.0]])

    @property
    def equations_built(self) -> bool:
        """Have the collocation equations been built (not all loaded from the compiled cache)?"""
        return "_symbolic" in self.__dict__

    @property
    def nlp(self) -> dict:
        return self._symbolic["nlp"]

    @property
    def residuals(self) -> ca.Function:
        return self._symbolic["residuals"]

    @property
    def node_force_function(self) -> ca.Function:
        return self._symbolic["node_force_function"]

    @built_once
    def _symbolic(self) -> dict:
        S, w = self.symbols, self.decision
        P, p = S.P, S.p
        g = []
        state = initial_state(P)
        for segment, layout, (T_start, T_end, scale, _) in zip(self.segments, self.layouts, self._spans):
            start = segment_start(segment, state)
            ruler = layout.ruler(T_start, T_end)
            rates = case_rates(segment, scale, p)
            final, found = collocation_equations(
                self.basis, layout, w, start, ruler, rates, state_scale(P, segment)
            )
            g += [found, *continuity(segment, final)]
            state = final
        g += self._kink_equations()
        # common subexpressions merged: g and its derivatives shrink
        g = ca.cse(ca.vertcat(*g))
        forces = [
            self._forces_at_nodes(segment, layout, span)
            for segment, layout, span in zip(self.segments, self.layouts, self._spans)
        ]
        return {
            "nlp": {"x": w, "p": p, "f": 0, "g": g},
            "residuals": ca.Function("residuals", [w, p], [g]),
            "node_force_function": ca.Function("node_forces", [w, p], [ca.vertcat(*forces)]),
        }

    @built_once
    def joins(self) -> ca.Function:
        """(w, p) -> the equations beside the intervals' own (:func:`interval_functions`): each
        segment's first state against the one before's last (the case's start first), each
        stage's continuity equation, and the kink equations."""
        S, w = self.symbols, self.decision
        state, g = initial_state(S.P), []
        for segment, layout in zip(self.segments, self.layouts):
            g.append(w[layout.offset : layout.offset + segment.n_states] - segment_start(segment, state))
            state = layout.final(w)
            g += continuity(segment, state)
        return ca.Function("joins", [w, S.p], [ca.vertcat(*g, *self._kink_equations())])

    def _kink_equations(self) -> list:
        """Per reefing line: T_r, where Eq 18's skirt along a_i meets the line's circle."""
        S, w, structure = self.symbols, self.decision, self.structure
        out = []
        for stage in range(self.n_lines):
            kink = w[self.n_stages + stage]
            if structure.taut_from_start(stage):  # on the line from the start: no free segment
                out.append(kink - (S.P.drag_only_until if stage == 0 else 0.0))
                continue
            a = stage_area(structure, S, stage, kink)
            d = equations.inlet_diameter(S.P, equations.projected_diameter(S.P, a))
            out.append(d / S.lines[stage].diameter - 1)
        return out

    def _forces_at_nodes(self, segment, layout: PhaseLayout, span: tuple) -> ca.SX:
        """Eq 28 at each interval's points and the segment's end, in :meth:`node_forces` order."""
        S, w = self.symbols, self.decision
        T_start, T_end, scale, _ = span
        position, _ = layout.ruler(T_start, T_end)
        columns = ca.reshape(w[layout.offset : layout.offset + layout.size], segment.n_states, -1)
        positions = [(k, tau) for k in range(layout.intervals) for tau in self.basis.tau]
        positions.append((layout.intervals - 1, 1.0))
        constants, reduced = split(segment.outputs)
        q = constants(S.p)
        scaled = state_scale(S.P, segment)
        forces = [
            reduced(position(k, tau), columns[:, i] * scaled, scale, q)[0]
            for i, (k, tau) in enumerate(positions)
        ]
        return ca.vertcat(*forces)

    def node_forces(self, w: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Eq 28's force at every interval start, collocation point and segment end
        (:meth:`node_slices` says where each segment's lie)."""
        return evaluate_dense(self._node_forces, w, p)[0].ravel()

    @built_once
    def _node_forces(self) -> ca.Function:
        """:attr:`node_force_function`, compiled where the cache holds it."""
        return compiled("node_forces", lambda: self.node_force_function, *self.identity)

    def node_positions(self, segment: int) -> np.ndarray:
        """A segment's nodes as shares of its span, in w's order: every interval's start and
        collocation points, then its end."""
        layout = self.layouts[segment]
        intervals = layout.intervals
        if layout.edges is None:
            local = [(k + tau) / intervals for k in range(intervals) for tau in self.basis.tau]
        else:
            local = [layout.position(0.0, 1.0, k, tau) for k in range(intervals) for tau in self.basis.tau]
        return np.array([*local, 1.0])

    def node_slices(self) -> list[slice]:
        """Where each segment's nodes lie in :meth:`node_forces`' output."""
        out, at = [], 0
        for layout in self.layouts:
            count = layout.intervals * len(self.basis.tau) + 1
            out.append(slice(at, at + count))
            at += count
        return out

    def final_velocity(self, w: np.ndarray, p: np.ndarray) -> np.ndarray:
        """v at the end of the last inflation of a decision vector (or of each column of a matrix)."""
        return self.layouts[self.last_inflation].final(w)[0] * speed_scale_of(p)

    @built_once
    def jacobians(self) -> ca.Function:
        """(w, p) -> (dg/dw, dg/dp), for the implicit function theorem (compiled where cached)."""

        def build() -> ca.Function:
            w, p, g = self.nlp["x"], self.nlp["p"], self.nlp["g"]
            return ca.Function("jacobians", [w, p], [ca.jacobian(g, w), ca.jacobian(g, p)])

        return compiled("jacobians", build, *self.identity)


def case_rates(segment, scale, p) -> Callable:
    """A segment's rates as (T, x) -> dx/dT at its stage's ``scale``, the terms of the case ``p``
    alone computed once (:func:`parametric.split`)."""
    constants, reduced = split(segment.rates)
    q = constants(p)
    return lambda T, x: reduced(T, x, scale, q)


def initial_state(P: Parameters) -> ca.SX:
    """The scaled state at snatch: v_s / speed_scale (1 where v_s is the scale), theta_s."""
    return ca.vertcat(P.velocity / speed_scale(P), P.angle)


def segment_start(segment, state: ca.SX) -> ca.SX:
    """A segment's first scaled state from the last of the one before: v and theta go on; an
    inflation's Q starts at 0, a taut segment's goes on from its free segment's."""
    if segment.fills:
        return ca.vertcat(state[0], state[1], state[2] if segment.kind == "taut" else 0)
    return state[:2]


def continuity(segment, final: ca.SX) -> list:
    """The stage's continuity equation Q_i(1) = 1 (Eq 27) at the end of an inflation or taut
    segment (none elsewhere)."""
    return [final[2] - 1] if segment.kind in ("taut", "inflation") else []


@built(16)
def chain_transcription(structure: Structure, collocation: Collocation) -> Transcription:
    """The transcription of an opening's structure on a mesh, built on first use and kept."""
    return Transcription(structure, collocation)


def transcription(collocation: Collocation, n_coefficients: int, tethered: bool = False) -> Transcription:
    """The transcription of an unreefed opening (of a free load or a tethered canopy)."""
    return chain_transcription(Structure.unreefed(n_coefficients, tethered), collocation)


transcription.cache_info = chain_transcription.cache_info  # type: ignore[attr-defined]
