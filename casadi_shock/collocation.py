"""Direct collocation of the two phases with the filling time t_f as a decision variable.

The opening runs in dimensionless time over [0, T_0] (drag only) and [T_0, 1] (inflation).
Each phase is cut into equal intervals; on each the state is a Lagrange polynomial through the
interval's start and ``degree`` collocation points, which must satisfy the phase's rates. The
phases join by continuity of v and theta, Q starts at 0 at T_0, and Eq 27 is the one equation
that fixes t_f: Q(1) = 1. The system is square, so IPOPT solves it as a system of equations.

The transcription is built once per discretisation and polynomial length (:func:`transcription`),
with every number of a case as a parameter, so later solves do no symbolic work.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from casadi_shock import dynamics, model
from casadi_shock.errors import ProblemError
from casadi_shock.parameters import Parameters

SCHEMES = ("legendre", "radau")


@dataclass(frozen=True)
class Collocation:
    """A discretisation: intervals per phase, polynomial degree and collocation points.

    The default meets a relative 1e-7 on t_f and F_max against an independent integrator on
    every case of the report (``tests/test_accuracy.py``).
    """

    drag_only_intervals: int = 4
    inflation_intervals: int = 24
    degree: int = 5
    scheme: str = "legendre"

    def __post_init__(self) -> None:
        for name in ("drag_only_intervals", "inflation_intervals", "degree"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ProblemError(f"collocation {name} must be a positive integer, got {value!r}")
        if self.degree > 9:
            raise ProblemError(f"collocation degree must be 9 or less, got {self.degree}")
        if self.scheme not in SCHEMES:
            raise ProblemError(f"collocation scheme must be one of {SCHEMES}, got {self.scheme!r}")


@dataclass(frozen=True)
class Basis:
    """Lagrange basis through tau_0 = 0 and the collocation points of one interval."""

    tau: np.ndarray  # degree + 1 points in [0, 1]
    derivative: np.ndarray  # derivative[j, r] = L_j'(tau_r)
    end: np.ndarray  # end[j] = L_j(1)
    weights: np.ndarray  # weights[j] = integral of L_j over [0, 1]

    @classmethod
    def of(cls, degree: int, scheme: str) -> Basis:
        tau = np.array([0.0, *ca.collocation_points(degree, scheme)])
        n = degree + 1
        derivative = np.zeros((n, n))
        end = np.zeros(n)
        weights = np.zeros(n)
        for j in range(n):
            L = np.poly1d([1.0])
            for r in range(n):
                if r != j:
                    L *= np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
            derivative[j] = np.polyder(L)(tau)
            end[j] = L(1.0)
            weights[j] = np.polyint(L)(1.0)
        return cls(tau, derivative, end, weights)

    def lagrange(self, s: ca.SX) -> list[ca.SX]:
        """The basis polynomials at s."""
        out = []
        for j, tj in enumerate(self.tau):
            L = 1
            for r, tr in enumerate(self.tau):
                if r != j:
                    L = L * (s - tr) / (tj - tr)
            out.append(L)
        return out


@dataclass(frozen=True)
class PhaseLayout:
    """Where one phase's scaled states lie in the decision vector.

    Each interval holds its start and its collocation points (``n_points`` columns of states);
    after the last interval comes the phase's final state.
    """

    phase: dynamics.Phase
    intervals: int
    offset: int
    n_points: int

    @property
    def size(self) -> int:
        return (self.intervals * self.n_points + 1) * self.phase.n_states

    def nodes(self, w: np.ndarray) -> np.ndarray:
        """The scaled states at every interval's points, shape (intervals, points, states)."""
        nx = self.phase.n_states
        block = w[self.offset : self.offset + self.intervals * self.n_points * nx]
        return block.reshape(self.intervals, self.n_points, nx)

    def final(self, w: np.ndarray) -> np.ndarray:
        """The scaled state at the end of the phase."""
        end = self.offset + self.size
        return w[end - self.phase.n_states : end]


class Transcription:
    """The collocation NLP of one discretisation, built once and solved for many cases."""

    def __init__(self, collocation: Collocation, n_coefficients: int) -> None:
        self.collocation = collocation
        self.n_coefficients = n_coefficients
        self.basis = Basis.of(collocation.degree, collocation.scheme)
        drag, inflation = dynamics.phases(n_coefficients)
        points = collocation.degree + 1
        first = PhaseLayout(drag, collocation.drag_only_intervals, 1, points)
        second = PhaseLayout(inflation, collocation.inflation_intervals, 1 + first.size, points)
        self.layouts = (first, second)
        self.n_variables = 1 + first.size + second.size

        P, p = Parameters.symbolic(n_coefficients)
        w = ca.SX.sym("w", self.n_variables)
        tf = w[0]
        start = ca.vertcat(1, P.angle)
        end_drag, g_drag = self._phase_equations(first, w, tf, P, p, start)
        end_inflation, g_inflation = self._phase_equations(
            second, w, tf, P, p, ca.vertcat(end_drag[0], end_drag[1], 0)
        )
        g = ca.vertcat(g_drag, g_inflation, end_inflation[2] - 1)  # Eq 27: Q(1) = 1
        self.solver = ca.nlpsol(
            "filling_time",
            "ipopt",
            {"x": w, "p": p, "f": 0, "g": g},
            _ipopt_options(verbose=False),
        )
        self.verbose_solver = None
        self._nlp = {"x": w, "p": p, "f": 0, "g": g}
        self.guess = self._guess_function(P, p)
        self.interpolants = tuple(self._interpolant(layout, P, p) for layout in self.layouts)
        self._maps: dict[tuple[str, int], ca.Function] = {}

    def scale(self, P: Parameters, phase: dynamics.Phase) -> ca.SX:
        """States are solved for as (v / v_s, theta[, Q])."""
        return ca.vertcat(P.velocity, *([1] * (phase.n_states - 1)))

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
        nx = phase.n_states
        d = self.collocation.degree
        basis = self.basis
        scale = self.scale(P, phase)
        T_start, T_end = phase.span(p)
        h = (T_end - T_start) / layout.intervals
        g = []
        nodes = ca.reshape(
            w[layout.offset : layout.offset + layout.intervals * (d + 1) * nx],
            nx,
            layout.intervals * (d + 1),
        )
        final = w[layout.offset + layout.size - nx : layout.offset + layout.size]
        g.append(nodes[:, 0] - start)
        for k in range(layout.intervals):
            Z = [nodes[:, k * (d + 1) + j] for j in range(d + 1)]
            for r in range(1, d + 1):
                slope = sum(basis.derivative[j, r] * Z[j] for j in range(d + 1))
                T = T_start + h * (k + basis.tau[r])
                g.append(slope - h * phase.rates(T, Z[r] * scale, tf, p) / scale)
            end = sum(basis.end[j] * Z[j] for j in range(d + 1))
            following = final if k == layout.intervals - 1 else nodes[:, (k + 1) * (d + 1)]
            g.append(following - end)
        return final, ca.vertcat(*g)

    def _guess_function(self, P: Parameters, p: ca.SX) -> ca.Function:
        """Initial guess: a closed-form t_f and the states marched through the grid by RK4.

        With v held at v_s, Eq 27 gives t_f in closed form; the states are then marched at that
        t_f, and t_f is scaled once by the share of Eq 27's volume the march brought in.
        """
        first, second = self.layouts
        basis = self.basis
        T_start, T_end = second.phase.span(p)
        h = (T_end - T_start) / second.intervals
        unit_inflow = 0
        for k in range(second.intervals):
            for j in range(1, len(basis.tau)):
                T = T_start + h * (k + basis.tau[j])
                unit_inflow += h * basis.weights[j] * model.filling_rate(P, T, P.velocity, 1)
        tf0 = 1 / unit_inflow
        _, Q1 = self._march(P, p, tf0)
        tf1 = tf0 / Q1
        w1, _ = self._march(P, p, tf1)
        return ca.Function("guess", [p], [ca.vertcat(tf1, *w1)])

    def _march(self, P: Parameters, p: ca.SX, tf: ca.SX) -> tuple[list[ca.SX], ca.SX]:
        """RK4 from point to point of the grid; returns the scaled states in layout order."""
        x = ca.vertcat(P.velocity, P.angle)
        out = []
        for layout in self.layouts:
            phase = layout.phase
            if phase.n_states == 3:
                x = ca.vertcat(x[0], x[1], 0)
            scale = self.scale(P, phase)
            T_start, T_end = phase.span(p)
            h = (T_end - T_start) / layout.intervals
            stops = np.append(self.basis.tau, 1.0)
            for k in range(layout.intervals):
                for j in range(len(self.basis.tau)):
                    out.append(x / scale)
                    T = T_start + h * (k + stops[j])
                    x = _rk4(phase.rates, T, x, h * (stops[j + 1] - stops[j]), tf, p)
            out.append(x / scale)
        return out, x[2]

    def _interpolant(self, layout: PhaseLayout, P: Parameters, p: ca.SX) -> ca.Function:
        """(s, Z, k, t_f, p) -> (T, x, outputs, dF/ds, d2F/ds2) inside interval k of a phase."""
        phase = layout.phase
        nx = phase.n_states
        s = ca.SX.sym("s")
        k = ca.SX.sym("k")
        tf = ca.SX.sym("t_f")
        Z = ca.SX.sym("Z", nx, len(self.basis.tau))
        T_start, T_end = phase.span(p)
        T = T_start + (T_end - T_start) / layout.intervals * (k + s)
        L = self.basis.lagrange(s)
        x = sum(L[j] * Z[:, j] for j in range(len(L))) * self.scale(P, phase)
        outputs = phase.outputs(T, x, tf, p)
        force = outputs[0]
        dF = ca.jacobian(force, s)
        d2F = ca.jacobian(dF, s)
        return ca.Function(
            f"interpolant_{phase.name}",
            [s, Z, k, tf, p],
            [T, x, outputs, dF, d2F],
            ["s", "Z", "k", "t_f", "p"],
            ["T", "x", "outputs", "dF", "d2F"],
        )

    def sample(self, w: np.ndarray, p: np.ndarray, per_interval: tuple[int, int]) -> list[dict]:
        """The collocation polynomials on an even grid of each interval, phase by phase.

        Each phase's dict holds ``T``, ``x`` (states, unscaled), ``outputs`` (rows of
        ``dynamics.OUTPUTS``), and ``k``, ``s`` (interval and local position of each sample).
        """
        tf = w[0]
        out = []
        for layout, count in zip(self.layouts, per_interval):
            n = layout.intervals
            local = np.linspace(0.0, 1.0, count + 1)
            k = np.append(np.repeat(np.arange(n), count), n - 1)
            s = np.append(np.tile(local[:-1], n), 1.0)
            T, x, outputs, _, _ = self._mapped(layout, len(s))(s, self._columns(layout, w, k), k, tf, p)
            out.append(
                {"T": np.asarray(T).ravel(), "x": np.asarray(x), "outputs": np.asarray(outputs), "k": k, "s": s}
            )
        return out

    def peak(self, w: np.ndarray, p: np.ndarray, phase: int, k: int, s: float) -> tuple[float, float]:
        """Refine a sampled maximum of the force on its collocation polynomial.

        Newton's method on dF/ds = 0 inside interval ``k`` of ``phase``, started at ``s`` and kept
        in the interval; also tried in the previous interval when ``s`` is an interval's start.
        Returns (T, F) at the best point found, never worse than the sample.
        """
        layout = self.layouts[phase]
        f = self.interpolants[phase]
        nodes = layout.nodes(w)
        tf = w[0]

        def at(kk: int, ss: float) -> tuple[float, float, float, float]:
            T, _, outputs, dF, d2F = f(ss, nodes[kk].T, kk, tf, p)
            return float(T), float(outputs[0]), float(dF), float(d2F)

        T_best, F_best, _, _ = at(k, s)
        starts = [(k, s)] + ([(k - 1, 1.0)] if s == 0.0 and k > 0 else [])
        for kk, ss in starts:
            for _ in range(50):
                _, _, dF, d2F = at(kk, ss)
                if d2F >= 0:
                    break
                following = min(1.0, max(0.0, ss - dF / d2F))
                if abs(following - ss) < 1e-15:
                    break
                ss = following
            T, F, _, _ = at(kk, ss)
            if F > F_best:
                T_best, F_best = T, F
        return T_best, F_best

    def _columns(self, layout: PhaseLayout, w: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Interval k's scaled states as columns, one block of points per sample."""
        nodes = layout.nodes(w)[k]  # (samples, points, states)
        return nodes.transpose(2, 0, 1).reshape(layout.phase.n_states, -1)

    def _mapped(self, layout: PhaseLayout, n: int) -> ca.Function:
        key = (layout.phase.name, n)
        if key not in self._maps:
            self._maps[key] = self.interpolants[self.layouts.index(layout)].map(n)
        return self._maps[key]

    def solve(self, p: np.ndarray, verbose: bool = False) -> tuple[np.ndarray, dict]:
        """Solve the NLP for one parameter vector; returns the decision vector and IPOPT's stats."""
        solver = self.solver
        if verbose:
            if self.verbose_solver is None:
                self.verbose_solver = ca.nlpsol(
                    "filling_time", "ipopt", self._nlp, _ipopt_options(verbose=True)
                )
            solver = self.verbose_solver
        w0 = self.guess(p)
        result = solver(x0=w0, p=p, lbg=0, ubg=0)
        return np.asarray(result["x"]).ravel(), solver.stats()


def _rk4(rates: ca.Function, T: ca.SX, x: ca.SX, h: ca.SX, tf: ca.SX, p: ca.SX) -> ca.SX:
    k1 = rates(T, x, tf, p)
    k2 = rates(T + h / 2, x + h / 2 * k1, tf, p)
    k3 = rates(T + h / 2, x + h / 2 * k2, tf, p)
    k4 = rates(T + h, x + h * k3, tf, p)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _ipopt_options(verbose: bool) -> dict:
    return {
        "expand": True,
        "print_time": verbose,
        "ipopt": {
            "print_level": 5 if verbose else 0,
            "sb": "yes",
            "tol": 1e-12,
            "constr_viol_tol": 1e-12,
            "max_iter": 100,
        },
    }


@functools.lru_cache(maxsize=16)
def transcription(collocation: Collocation, n_coefficients: int) -> Transcription:
    """The transcription of a discretisation, built on first use and kept."""
    return Transcription(collocation, n_coefficients)
