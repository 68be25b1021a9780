"""Direct collocation of the two phases with the filling time t_f as a decision variable.

The opening runs in dimensionless time over [0, T_0] (drag only) and [T_0, 1] (inflation).
Each phase is cut into intervals (equal, or in the drag-only phase graded: see
:class:`~casadi_shock.numerics.mesh.Collocation`); on each the state is a Lagrange polynomial through the
interval's start and ``degree`` collocation points, which must satisfy the phase's rates. The
phases join by continuity of v and theta, Q starts at 0 at T_0, and Eq 27 is the one equation
that fixes t_f: Q(1) = 1. The system g(w, p) = 0 is square.

The transcription is built once per discretisation and polynomial length (:func:`transcription`),
with every number of a case as a parameter, so later solves do no symbolic work. Its equations
are built on first use: where every Function a solve needs is in the compiled cache
(:mod:`casadi_shock.numerics.compiled`), they are never built.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from casadi_shock.numerics.basis import Basis
from casadi_shock.numerics.buffers import evaluate_dense
from casadi_shock.numerics.compiled import compiled
from casadi_shock.numerics.memo import BUILDING, built, built_once
from casadi_shock.numerics.mesh import Collocation, PhaseLayout
from casadi_shock.numerics.parametric import split
from casadi_shock.physics.parameters import SCALARS, Parameters, vector_size
from casadi_shock.physics.phases import Phase, phases


def speed_scale(P: Parameters) -> ca.SX:
    """The speed the velocity state is scaled by: v_s, or where that is slower sqrt(g D_o), the
    speed gravity gives a load over the canopy's size. A load snatched near rest speeds up to
    many times v_s: scaled by v_s alone its states reached 1e4 and IPOPT's steps stalled (the
    C-9 at 0.001 ft/s). Written sqrt(max(v_s^2, g D_o)), whose derivatives are finite at g = 0,
    and which is v_s to the last bit where v_s is the larger."""
    return ca.sqrt(ca.fmax(P.velocity * P.velocity, P.gravity * P.diameter))


def speed_scale_of(p: np.ndarray) -> np.ndarray:
    """:func:`speed_scale` of a numeric parameter vector (or of each column of a matrix of them)."""
    v, g, D = (p[SCALARS.index(name)] for name in ("velocity", "gravity", "diameter"))
    return np.sqrt(np.maximum(v * v, g * D))


def speed_scale_gradient(p: np.ndarray) -> np.ndarray:
    """d speed_scale / dp of a numeric parameter vector."""
    v, g, D = (float(p[SCALARS.index(name)]) for name in ("velocity", "gravity", "diameter"))
    out = np.zeros(len(p))
    if v * v >= g * D:
        out[SCALARS.index("velocity")] = 1.0
    else:
        scale = float(speed_scale_of(p))
        out[SCALARS.index("gravity")] = D / (2 * scale)
        out[SCALARS.index("diameter")] = g / (2 * scale)
    return out


def state_scale(P: Parameters, phase: Phase) -> ca.SX:
    """States are solved for as (v / speed_scale, theta[, Q])."""
    return ca.vertcat(speed_scale(P), *([1] * (phase.n_states - 1)))


class Transcription:
    """The collocation equations of one discretisation, built once and solved for many cases.

    Attributes
    ----------
    nlp
        ``{"x": w, "p": p, "f": 0, "g": g}``: the square system as an NLP with no objective.
    residuals
        (w, p) -> g, the collocation equations and Eq 27.
    node_force_function
        (w, p) -> Eq 28's force at every interval's points and each phase's end.
    symbols
        (P, p): the model's parameters as symbols, and their vector.

    These four are built on first use, once (the layout, the sizes and the basis at once).
    """

    def __init__(self, collocation: Collocation, n_coefficients: int, tethered: bool = False) -> None:
        self.collocation = collocation
        self.n_coefficients = n_coefficients
        self.tethered = tethered
        self.basis = Basis.of(collocation.degree, collocation.scheme)
        drag, inflation = phases(n_coefficients, tethered)
        points = collocation.degree + 1
        first = PhaseLayout(drag, collocation.drag_only_intervals, 1, points, collocation.phase_edges(0))
        second = PhaseLayout(
            inflation, collocation.inflation_intervals, 1 + first.size, points, collocation.phase_edges(1)
        )
        self.layouts = (first, second)
        self.n_variables = 1 + first.size + second.size
        self.n_parameters = vector_size(n_coefficients)
        self._built: dict | None = None

    @property
    def nlp(self) -> dict:
        return self._symbolic()["nlp"]

    @property
    def residuals(self) -> ca.Function:
        return self._symbolic()["residuals"]

    @property
    def node_force_function(self) -> ca.Function:
        return self._symbolic()["node_force_function"]

    @property
    def symbols(self) -> tuple[Parameters, ca.SX]:
        return self._symbolic()["symbols"]

    def _symbolic(self) -> dict:
        """The equations, built on first use by one thread (the others wait for them)."""
        with BUILDING:
            if self._built is None:
                self._built = self._build()
            return self._built

    def _build(self) -> dict:
        first, second = self.layouts
        P, p = Parameters.symbolic(self.n_coefficients)
        w = ca.SX.sym("w", self.n_variables)
        tf = w[0]
        start = ca.vertcat(P.velocity / speed_scale(P), P.angle)  # 1 where v_s is the scale
        end_drag, g_drag = self._phase_equations(first, w, tf, P, p, start)
        end_inflation, g_inflation = self._phase_equations(
            second, w, tf, P, p, ca.vertcat(end_drag[0], end_drag[1], 0)
        )
        # Eq 27: Q(1) = 1. The rates' terms of the case alone are computed once (parametric.split),
        # and the remaining common subexpressions merged: g takes 16k operations instead of 38k,
        # and its derivatives (IPOPT's and the implicit function theorem's) shrink too
        g = ca.cse(ca.vertcat(g_drag, g_inflation, end_inflation[2] - 1))
        forces = [self._forces_at_nodes(layout, w, tf, P, p) for layout in self.layouts]
        return {
            "symbols": (P, p),
            "nlp": {"x": w, "p": p, "f": 0, "g": g},
            "residuals": ca.Function("residuals", [w, p], [g]),
            "node_force_function": ca.Function("node_forces", [w, p], [ca.vertcat(*forces)]),
        }

    def _phase_equations(
        self,
        layout: PhaseLayout,
        w: ca.SX,
        tf: ca.SX,
        P: Parameters,
        p: ca.SX,
        start: ca.SX,
    ) -> tuple[ca.SX, ca.SX]:
        phase = layout.phase
        scale = state_scale(P, phase)
        T_start, T_end = phase.span(p)
        constants, reduced = split(phase.rates)
        q = constants(p)
        return collocation_equations(
            self.basis,
            layout,
            w,
            start,
            layout.ruler(T_start, T_end),
            lambda T, x: reduced(T, x, tf, q),
            scale,
        )

    def _forces_at_nodes(self, layout: PhaseLayout, w: ca.SX, tf: ca.SX, P: Parameters, p: ca.SX) -> ca.SX:
        """Eq 28 at each interval's points and the phase's end, in :meth:`node_forces` order."""
        phase = layout.phase
        nx = phase.n_states
        scale = state_scale(P, phase)
        T_start, T_end = phase.span(p)
        position, _ = layout.ruler(T_start, T_end)
        columns = ca.reshape(w[layout.offset : layout.offset + layout.size], nx, -1)
        positions = [(k, tau) for k in range(layout.intervals) for tau in self.basis.tau]
        positions.append((layout.intervals - 1, 1.0))
        constants, reduced = split(phase.outputs)
        q = constants(p)
        forces = [
            reduced(position(k, tau), columns[:, i] * scale, tf, q)[0] for i, (k, tau) in enumerate(positions)
        ]
        return ca.vertcat(*forces)

    def node_forces(self, w: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Eq 28's force at every interval start, collocation point and phase end, both phases
        one after the other (:attr:`node_phase_split` is where the inflation's begin)."""
        return evaluate_dense(self._node_forces, w, p)[0].ravel()

    @built_once
    def _node_forces(self) -> ca.Function:
        """:attr:`node_force_function`, compiled where the cache holds it."""
        return compiled("node_forces", lambda: self.node_force_function, *self.identity)

    @property
    def identity(self) -> tuple:
        """What makes this transcription: :func:`transcription`'s arguments."""
        return self.collocation, self.n_coefficients, self.tethered

    @property
    def node_phase_split(self) -> int:
        """How many of :meth:`node_forces` belong to the drag-only phase."""
        return self.layouts[0].intervals * len(self.basis.tau) + 1

    def node_positions(self, phase: int) -> np.ndarray:
        """Where a phase's nodes lie, as shares of its span: every interval's start and
        collocation points, then its end (the order of the decision vector)."""
        layout = self.layouts[phase]
        intervals = layout.intervals
        if layout.edges is None:
            local = [(k + tau) / intervals for k in range(intervals) for tau in self.basis.tau]
        else:
            local = [layout.position(0.0, 1.0, k, tau) for k in range(intervals) for tau in self.basis.tau]
        return np.array([*local, 1.0])

    def final_velocity(self, w: np.ndarray, p: np.ndarray) -> np.ndarray:
        """v at T = 1 of a decision vector (or of each column of a matrix of them)."""
        return self.layouts[1].final(w)[0] * speed_scale_of(p)

    @built_once
    def jacobians(self) -> ca.Function:
        """(w, p) -> (dg/dw, dg/dp) of the collocation equations, for the implicit function theorem
        (compiled where the cache holds it)."""

        def build() -> ca.Function:
            w, p, g = self.nlp["x"], self.nlp["p"], self.nlp["g"]
            return ca.Function("jacobians", [w, p], [ca.jacobian(g, w), ca.jacobian(g, p)])

        return compiled("jacobians", build, *self.identity)


def collocation_equations(
    basis: Basis,
    layout: PhaseLayout,
    w: ca.SX,
    start: ca.SX,
    ruler: tuple,
    rates,
    scale: ca.SX,
) -> tuple[ca.SX, ca.SX]:
    """The collocation equations of one phase laid out in w: its first state equals ``start``,
    each interval's polynomial meets ``rates(T, x)`` (dx/dT) at its collocation points, and the
    intervals join end to start. States are scaled by ``scale``; ``ruler`` is the layout's
    (position, step) over the phase's span. Returns the phase's final (scaled) state and the
    equations."""
    nx = layout.phase.n_states
    d = len(basis.tau) - 1
    position, step = ruler
    g = []
    nodes = ca.reshape(
        w[layout.offset : layout.offset + layout.intervals * (d + 1) * nx],
        nx,
        layout.intervals * (d + 1),
    )
    final = w[layout.final_index : layout.offset + layout.size]
    g.append(nodes[:, 0] - start)
    for k in range(layout.intervals):
        h = step(k)
        Z = [nodes[:, k * (d + 1) + j] for j in range(d + 1)]
        for r in range(1, d + 1):
            slope = sum(basis.derivative[j, r] * Z[j] for j in range(d + 1))
            T = position(k, basis.tau[r])
            g.append(slope - h * rates(T, Z[r] * scale) / scale)
        end = sum(basis.end[j] * Z[j] for j in range(d + 1))
        following = final if k == layout.intervals - 1 else nodes[:, (k + 1) * (d + 1)]
        g.append(following - end)
    return final, ca.vertcat(*g)


@built(16)
def transcription(collocation: Collocation, n_coefficients: int, tethered: bool = False) -> Transcription:
    """The transcription of a discretisation (of a free load or a tethered canopy), built on
    first use and kept."""
    return Transcription(collocation, n_coefficients, tethered)
