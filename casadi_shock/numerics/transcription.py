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
#: Newton steps toward a maximum of the force on an interval's polynomial (quadratic
#: convergence from a node: a handful reach machine precision).
NEWTON_STEPS = 8


@dataclass(frozen=True)
class Collocation:
    """A discretisation: intervals per phase, polynomial degree and collocation points.

    The default meets a relative 1e-7 on t_f and F_max against an independent integrator on
    every case of the report (``tests/test_accuracy.py``).
    """

    drag_only_intervals: int = 2
    inflation_intervals: int = 12
    degree: int = 7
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
class Peak:
    """A maximum of the force: where (T; phase, interval, local s) and how high."""

    T: float
    force: float
    phase: int
    interval: int
    s: float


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
        """The scaled states at every interval's points, shape (intervals, points, states); for a
        matrix of decision vectors (one column per case), a last axis of cases."""
        nx = self.phase.n_states
        block = w[self.offset : self.offset + self.intervals * self.n_points * nx]
        return block.reshape(self.intervals, self.n_points, nx, *w.shape[1:])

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
        self._symbols = (P, p)
        w = ca.SX.sym("w", self.n_variables)
        tf = w[0]
        start = ca.vertcat(1, P.angle)
        end_drag, g_drag = self._phase_equations(first, w, tf, P, p, start)
        end_inflation, g_inflation = self._phase_equations(
            second, w, tf, P, p, ca.vertcat(end_drag[0], end_drag[1], 0)
        )
        g = ca.vertcat(g_drag, g_inflation, end_inflation[2] - 1)  # Eq 27: Q(1) = 1
        forces = [self._forces_at_nodes(layout, w, tf, P, p) for layout in self.layouts]
        self.node_force_function = ca.Function("node_forces", [w, p], [ca.cse(ca.vertcat(*forces))])
        self.solver = ca.nlpsol(
            "filling_time",
            "ipopt",
            {"x": w, "p": p, "f": 0, "g": g},
            _ipopt_options(verbose=False),
        )
        self.verbose_solver = None
        self.nlp = {"x": w, "p": p, "f": 0, "g": g}
        self.residuals = ca.Function("residuals", [w, p], [g])
        self.guess = self._guess_function(P, p)
        self.values, self.newton = zip(*(self._interpolants(layout, P, p) for layout in self.layouts))
        self._maps: dict[tuple[str, int, int], ca.Function] = {}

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

    def _forces_at_nodes(self, layout: PhaseLayout, w: ca.SX, tf: ca.SX, P: Parameters, p: ca.SX) -> ca.SX:
        """Eq 28 at each interval's points and the phase's end, in :meth:`node_forces` order."""
        phase = layout.phase
        nx = phase.n_states
        scale = self.scale(P, phase)
        T_start, T_end = phase.span(p)
        h = (T_end - T_start) / layout.intervals
        columns = ca.reshape(w[layout.offset : layout.offset + layout.size], nx, -1)
        positions = [(k, tau) for k in range(layout.intervals) for tau in self.basis.tau]
        positions.append((layout.intervals - 1, 1.0))
        forces = [
            phase.outputs(T_start + h * (k + tau), columns[:, i] * scale, tf, p)[0]
            for i, (k, tau) in enumerate(positions)
        ]
        return ca.vertcat(*forces)

    def _guess_function(self, P: Parameters, p: ca.SX) -> ca.Function:
        """Initial guess: t_f from Eq 27, and the states marched through the grid by RK4.

        With v held at v_s, Eq 27 gives t_f in closed form. Coarse marches (one RK4 step per
        interval) then say how much of Eq 27's volume comes in at that t_f and at a rescaled one,
        and one secant step on log Q(1) against log t_f aims at Q(1) = 1; the states are marched
        point by point at that t_f. Where the speed falls so much that the rescaled march breaks
        down (not finite, or Q(1) not positive), the rescaling is halved in log t_f, once and again.
        """
        second = self.layouts[1]
        basis = self.basis
        T_start, T_end = second.phase.span(p)
        h = (T_end - T_start) / second.intervals
        unit_inflow = 0
        for k in range(second.intervals):
            for j in range(1, len(basis.tau)):
                T = T_start + h * (k + basis.tau[j])
                unit_inflow += h * basis.weights[j] * model.filling_rate(P, T, P.velocity, 1)
        tf0 = 1 / unit_inflow
        _, Q0 = self._march(P, p, tf0, np.array([0.0, 1.0]))
        # The first usable of tf0 / Q0, tf0 / Q0^(1/2) and tf0 / Q0^(1/4) (none: tf0 itself).
        tf1, Q1 = tf0, np.nan
        for pull in (0.25, 0.5, 1.0):
            candidate = tf0 / Q0**pull
            _, Q_candidate = self._march(P, p, candidate, np.array([0.0, 1.0]))
            usable = ca.logic_and(Q_candidate > 0, Q_candidate < 1e6)  # false for NaN too
            tf1 = ca.if_else(usable, candidate, tf1)
            Q1 = ca.if_else(usable, Q_candidate, Q1)
        slope = (ca.log(Q1) - ca.log(Q0)) / (ca.log(tf1) - ca.log(tf0))
        tf2 = tf1 * ca.exp(-ca.log(Q1) / slope)
        sane = ca.logic_and(ca.logic_and(slope > 0, tf2 > 0), tf2 < 1e6 * tf0)  # false for NaN too
        tf2 = ca.if_else(sane, tf2, ca.if_else(Q1 > 0, tf1, tf0))
        w2, _ = self._march(P, p, tf2, np.append(basis.tau, 1.0))
        return ca.Function("guess", [p], [ca.vertcat(tf2, *w2)])

    def _march(self, P: Parameters, p: ca.SX, tf: ca.SX, stops: np.ndarray) -> tuple[list[ca.SX], ca.SX]:
        """RK4 through each interval from stop to stop (local positions ending with 1).

        Returns the scaled states at every stop but the last of each interval, then the
        phase's end (the layout order when ``stops`` are the collocation points), and Q(1).
        """
        x = ca.vertcat(P.velocity, P.angle)
        out = []
        for layout in self.layouts:
            phase = layout.phase
            if phase.n_states == 3:
                x = ca.vertcat(x[0], x[1], 0)
            scale = self.scale(P, phase)
            T_start, T_end = phase.span(p)
            h = (T_end - T_start) / layout.intervals
            for k in range(layout.intervals):
                for j in range(len(stops) - 1):
                    out.append(x / scale)
                    T = T_start + h * (k + stops[j])
                    x = _rk4(phase.rates, T, x, h * (stops[j + 1] - stops[j]), tf, p)
            out.append(x / scale)
        return out, x[2]

    def _on_interval(self, layout: PhaseLayout, P: Parameters, p: ca.SX) -> tuple[list, ca.SX, ca.SX, ca.SX]:
        """Symbols of a phase's interval polynomial: inputs (s, Z, k, t_f, p), T(s), x(s) (unscaled)
        and the phase's outputs there."""
        phase = layout.phase
        s, k, tf = ca.SX.sym("s"), ca.SX.sym("k"), ca.SX.sym("t_f")
        Z = ca.SX.sym("Z", phase.n_states, len(self.basis.tau))
        T_start, T_end = phase.span(p)
        T = T_start + (T_end - T_start) / layout.intervals * (k + s)
        L = self.basis.lagrange(s)
        x = sum(L[j] * Z[:, j] for j in range(len(L))) * self.scale(P, phase)
        return [s, Z, k, tf, p], T, x, phase.outputs(T, x, tf, p)

    def _interpolants(self, layout: PhaseLayout, P: Parameters, p: ca.SX) -> tuple[ca.Function, ca.Function]:
        """Inside interval k of a phase, at local position s in [0, 1]:

        ``values``: (s, Z, k, t_f, p) -> (T, x, outputs), and
        ``newton``: (s, Z, k, t_f, p) -> (s*, T*, F*), Newton's steps from s toward a maximum
        of the force F(s) of Eq 28.
        """
        phase = layout.phase
        inputs, T, x, outputs = self._on_interval(layout, P, p)
        s, Z, k, tf, _ = inputs
        force = outputs[0]
        dF = ca.jacobian(force, s)
        values = ca.Function(f"values_{phase.name}", inputs, ca.cse([T, x, outputs]))
        slopes = ca.Function(f"slopes_{phase.name}", inputs, [T, force, dF, ca.jacobian(dF, s)])
        # Newton on dF/ds = 0, unrolled, kept in [0, 1], standing still where F is not concave.
        s_i = s
        for _ in range(NEWTON_STEPS):
            _, _, dF_i, d2F_i = slopes(s_i, Z, k, tf, p)
            step = ca.if_else(d2F_i < 0, -dF_i / d2F_i, 0)
            s_i = ca.fmin(1, ca.fmax(0, s_i + step))
        T_i, F_i, _, _ = slopes(s_i, Z, k, tf, p)
        # cse: the unrolled steps would otherwise repeat every subexpression of p alone
        newton = ca.Function(f"newton_{phase.name}", inputs, ca.cse([s_i, T_i, F_i]))
        return values, newton

    def sample(self, w: np.ndarray, p: np.ndarray, per_interval: tuple[int, int]) -> list[dict]:
        """The collocation polynomials on an even grid of each interval, phase by phase.

        Each phase's dict holds ``T``, ``x`` (states, unscaled) and ``outputs`` (rows of
        ``dynamics.OUTPUTS``).
        """
        tf = w[0]
        out = []
        for index, (layout, count) in enumerate(zip(self.layouts, per_interval)):
            k, s = self.sample_positions(index, count)
            T, x, outputs = self._mapped(index, len(s))(s, self.columns(layout, w, k), k, tf, p)
            out.append({"T": np.asarray(T).ravel(), "x": np.asarray(x), "outputs": np.asarray(outputs)})
        return out

    def sample_positions(self, phase: int, per_interval: int) -> tuple[np.ndarray, np.ndarray]:
        """Interval k and local position s of an even grid of ``per_interval`` steps per interval,
        ending with the phase's end."""
        n = self.layouts[phase].intervals
        local = np.linspace(0.0, 1.0, per_interval + 1)
        k = np.append(np.repeat(np.arange(n), per_interval), n - 1)
        s = np.append(np.tile(local[:-1], n), 1.0)
        return k, s

    def locate(self, p: np.ndarray, T: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """For times T in [0, 1], per phase: which of them it holds, and their interval and s.

        T_0 itself belongs to the inflation phase (the force just after the jump).
        """
        T = np.asarray(T, dtype=float)
        out = []
        for phase, layout in enumerate(self.layouts):
            start, end = (float(v) for v in layout.phase.span(p))
            inside = (T < end) if phase == 0 else (T >= start)
            h = (end - start) / layout.intervals
            position = (T[inside] - start) / h if h > 0 else np.zeros(int(inside.sum()))
            k = np.clip(np.floor(position), 0, layout.intervals - 1)
            out.append((inside, k, position - k))
        return out

    def evaluate(self, w: np.ndarray, p: np.ndarray, T: np.ndarray) -> dict:
        """States and outputs on the collocation polynomials at times T in [0, 1]."""
        T = np.asarray(T, dtype=float)
        x = np.zeros((2, len(T)))
        outputs = np.zeros((len(dynamics.OUTPUTS), len(T)))
        share = np.zeros(len(T))
        for phase, (inside, k, s) in enumerate(self.locate(p, T)):
            if not inside.any():
                continue
            layout = self.layouts[phase]
            _, xs, out = self._mapped(phase, len(s))(s, self.columns(layout, w, k.astype(int)), k, w[0], p)
            xs = np.asarray(xs)
            x[:, inside] = xs[:2]
            outputs[:, inside] = np.asarray(out)
            if phase == 1:
                share[inside] = xs[2]
        return {"T": T, "x": x, "outputs": outputs, "filled_share": share}

    def node_forces(self, w: np.ndarray, p: np.ndarray) -> list[np.ndarray]:
        """Eq 28's force at every interval start, collocation point and phase end, by phase.

        Entry i of a phase's array lies where :meth:`node_position` says.
        """
        forces = np.asarray(self.node_force_function(w, p)).ravel()
        first = self.layouts[0].intervals * len(self.basis.tau) + 1
        return [forces[:first], forces[first:]]

    def node_position(self, phase: int, i: int) -> tuple[int, float]:
        """Interval and local position s of entry ``i`` of a phase's :meth:`node_forces`."""
        k, j = divmod(i, len(self.basis.tau))
        if k == self.layouts[phase].intervals:
            return k - 1, 1.0
        return k, float(self.basis.tau[j])

    def peak(self, w: np.ndarray, p: np.ndarray, phase: int, k: int, s: float) -> Peak:
        """Refine a maximum of the force on its collocation polynomial.

        Newton's method on dF/ds = 0 inside interval ``k`` of ``phase``, started at ``s`` and kept
        in the interval; where it stops at an end of the interval, it goes on in the neighbour.
        """
        layout = self.layouts[phase]
        nodes = layout.nodes(w)
        best = Peak(-np.inf, -np.inf, phase, k, s)
        pending = [(k, s, 0)]
        while pending:
            kk, ss, direction = pending.pop()
            ss, T, F = (float(v) for v in self.newton[phase](ss, nodes[kk].T, kk, w[0], p))
            if F > best.force:
                best = Peak(T, F, phase, kk, ss)
            if ss == 0.0 and kk > 0 and direction <= 0:
                pending.append((kk - 1, 1.0, -1))
            if ss == 1.0 and kk < layout.intervals - 1 and direction >= 0:
                pending.append((kk + 1, 0.0, 1))
        return best

    def block(self, phase: int, k: int) -> slice:
        """Where interval ``k`` of ``phase`` (its start and collocation points) lies in w."""
        layout = self.layouts[phase]
        width = layout.n_points * layout.phase.n_states
        return slice(layout.offset + k * width, layout.offset + (k + 1) * width)

    @functools.cached_property
    def jacobians(self) -> ca.Function:
        """(w, p) -> (dg/dw, dg/dp) of the collocation equations, for the implicit function theorem."""
        w, p = self.nlp["x"], self.nlp["p"]
        g = self.nlp["g"]
        return ca.Function("jacobians", [w, p], [ca.jacobian(g, w), ca.jacobian(g, p)])

    def force_derivatives_mapped(self, phase: int, n: int) -> ca.Function:
        """``force_derivatives`` of a phase mapped over ``n`` samples."""
        key = ("derivatives", phase, n)
        if key not in self._maps:
            self._maps[key] = self._force_functions[phase][0].map(n)
        return self._maps[key]

    def force_gradients(self, phase: int, n: int) -> ca.Function:
        """``force_derivatives``' F_Z, F_tf, F_p and T, mapped over ``n`` samples of a phase."""
        key = ("gradients", phase, n)
        if key not in self._maps:
            self._maps[key] = self._force_functions[phase][1].map(n)
        return self._maps[key]

    @property
    def force_derivatives(self) -> tuple[ca.Function, ca.Function]:
        """Per phase, (s, Z, k, t_f, p) -> the force of Eq 28 on interval k and its derivatives.

        Outputs: F, F_s, F_ss, F_Z, F_tf, F_p, Fs_Z, Fs_tf, Fs_p, T, T_s, T_p (subscripts are
        partial derivatives; Z is the interval's scaled states, flattened point by point).
        """
        return tuple(functions[0] for functions in self._force_functions)

    @functools.cached_property
    def _force_functions(self) -> tuple[tuple[ca.Function, ca.Function], ...]:
        """Per phase: ``force_derivatives``, and the same inputs to F_Z, F_tf, F_p and T."""
        P, p = self._symbols
        out = []
        for layout in self.layouts:
            phase = layout.phase
            inputs, T, _, outputs = self._on_interval(layout, P, p)
            s, Z, _, tf, _ = inputs
            F = outputs[0]
            Fs = ca.jacobian(F, s)
            z = ca.vec(Z)
            outputs = [F, Fs, ca.jacobian(Fs, s)]
            outputs += [ca.jacobian(F, z), ca.jacobian(F, tf), ca.jacobian(F, p)]
            outputs += [ca.jacobian(Fs, z), ca.jacobian(Fs, tf), ca.jacobian(Fs, p)]
            outputs += [T, ca.jacobian(T, s), ca.jacobian(T, p)]
            full = ca.Function(f"force_derivatives_{phase.name}", inputs, outputs)
            gradients = ca.Function(
                f"force_gradients_{phase.name}", inputs, [outputs[i] for i in (3, 4, 5, 9)]
            )
            out.append((full, gradients))
        return tuple(out)

    def columns(
        self, layout: PhaseLayout, w: np.ndarray, k: np.ndarray, case: np.ndarray | None = None
    ) -> np.ndarray:
        """Interval k[i]'s scaled states as columns, one block of points per sample i.

        ``w`` is one decision vector, or a matrix of them (one column per case) with ``case[i]``
        the column of sample i.
        """
        # (samples, points, states)
        nodes = layout.nodes(w)[k] if case is None else layout.nodes(w)[k, :, :, case]
        return nodes.transpose(2, 0, 1).reshape(layout.phase.n_states, -1)

    def _mapped(self, phase: int, n: int) -> ca.Function:
        key = ("values", phase, n)
        if key not in self._maps:
            self._maps[key] = self.values[phase].map(n)
        return self._maps[key]

    def solve(self, p: np.ndarray, verbose: bool = False) -> tuple[np.ndarray, dict]:
        """Solve the NLP for one parameter vector; returns the decision vector and IPOPT's stats."""
        solver = self.solver
        if verbose:
            if self.verbose_solver is None:
                self.verbose_solver = ca.nlpsol(
                    "filling_time", "ipopt", self.nlp, _ipopt_options(verbose=True)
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
        # a case that fails is reported in one line by the caller, not by CasADi's warnings
        "show_eval_warnings": verbose,
        "calc_lam_p": False,
        "ipopt": {
            "print_level": 5 if verbose else 0,
            "sb": "yes",
            "tol": 1e-10,
            "constr_viol_tol": 1e-10,
            "max_iter": 100,
            # The states are scaled already (v / v_s) and the problem is square: with no bounds
            # and a nonsingular Jacobian, the Newton step does not depend on the Hessian, so
            # IPOPT evaluates it once. Both save time and change no answer.
            "nlp_scaling_method": "none",
            "hessian_constant": "yes",
        },
    }


@functools.lru_cache(maxsize=16)
def transcription(collocation: Collocation, n_coefficients: int) -> Transcription:
    """The transcription of a discretisation, built on first use and kept."""
    return Transcription(collocation, n_coefficients)
