"""The fit's two IPOPT problems, built once per shape and solved for every trace.

A shape (:class:`FitShape`) is what fixes the problem's structure: the discretisation, the
polynomial length, a free load or a tethered canopy, which polynomials are fitted and with how
many values, and how many of the trace's samples an interval can hold. Every number of a fit (the
case's scalars, the polynomial kept, the regularisation, the trace's samples and their weights)
is a parameter, so a second fit of the same shape does no symbolic work and builds no solver:
the NLPs are MX graphs of small SX Functions (one per interval, mapped), which CasADi
differentiates once.

Per interval of each phase, the misfit holds ``slots`` samples: (t, F_measured, weight), a weight
0 leaving a slot empty. A sample is evaluated on the polynomial of its interval, at the local
position its time has at the current t_f, and so outside [0, 1] when t_f has moved it over an
edge (the polynomial extends smoothly). The guide instead evaluates the model at fixed positions
of every interval and the trace's spline at t = t_f T.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.interpolate import CubicSpline

from casadi_shock.numerics.interpolation import interpolants
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.numerics.per_thread import per_thread
from casadi_shock.numerics.transcription import Transcription, transcription
from casadi_shock.physics import equations
from casadi_shock.physics.parameters import SCALARS, Parameters, vector_size

#: Points of the trace's spline in the guide (its knots, evenly spaced over the trace).
SPLINE_POINTS = 100
#: Points on [T_0, 1] at which a fitted area must stay positive (and below a bound).
AREA_CHECKS = 61
SMALLEST_AREA = 1e-4
#: Entries of the parameter vector before the stage's data: the case's vector, the
#: regularisation weight and the objective's scale.
HEAD = ("regularisation", "inverse_scale")


@dataclass(frozen=True)
class FitShape:
    """What fixes a fit's NLP: ``fitted`` pairs each fitted polynomial with its number of
    values; ``slots`` is the misfit's samples per interval of each phase (None: the guide)."""

    collocation: Collocation
    n_coefficients: int
    tethered: bool
    fitted: tuple[tuple[str, int], ...]
    slots: tuple[int, int] | None = None

    @property
    def transcription(self) -> Transcription:
        return transcription(self.collocation, self.n_coefficients, self.tethered)

    @property
    def n_values(self) -> int:
        return sum(size for _, size in self.fitted)

    @property
    def n_nodes(self) -> int:
        """The guide's points: every node of the collocation (its forces)."""
        return len(self.transcription.node_force_function.sparsity_out(0).row())

    def data_size(self) -> int:
        """Entries of the stage's data in the parameter vector."""
        if self.slots is None:
            return 2 * self.n_nodes + SPLINE_POINTS + 3
        layouts = self.transcription.layouts
        return sum(3 * layout.intervals * slots for layout, slots in zip(layouts, self.slots))


def chebyshev(degree: int) -> np.ndarray:
    """degree + 1 Chebyshev-Lobatto points of [0, 1]: where the fitted polynomials' values are
    the unknowns (well scaled, where monomial coefficients of degree 7 reach 1e5 and cancel)."""
    return (1 - np.cos(np.pi * np.arange(degree + 1) / degree)) / 2


def to_coefficients(size: int) -> np.ndarray:
    """The matrix from a polynomial's values at the Chebyshev points to its coefficients."""
    return np.linalg.inv(np.vander(chebyshev(size - 1), increasing=True))


def curvature(area, T0):
    """The integral of a''(T)^2 over [T_0, 1], by Gauss-Legendre quadrature."""
    second = ca.vertcat(*[(j + 2) * (j + 1) * area[j + 2] for j in range(area.shape[0] - 2)])
    points, weights = np.polynomial.legendre.leggauss(20)
    T = [T0 + (1 - T0) * (u + 1) / 2 for u in points]
    return sum(wt * (1 - T0) / 2 * equations.polynomial(second, t) ** 2 for t, wt in zip(T, weights))


@dataclass(frozen=True)
class FitNLP:
    """A built fit: its IPOPT solver, the objective alone and how many constraints it has."""

    solver: ca.Function
    objective: ca.Function
    n_constraints: int


@per_thread
def fit_nlp(shape: FitShape) -> FitNLP:
    """The NLP of a shape, built once in each thread (an nlpsol keeps its last call's stats):
    x is (w, the fitted polynomials' values)."""
    tr = shape.transcription
    n = shape.n_coefficients
    x = ca.MX.sym("x", tr.n_variables + shape.n_values)
    head = vector_size(n) + len(HEAD)
    pi = ca.MX.sym("pi", head + shape.data_size())
    w, tf = x[: tr.n_variables], x[0]
    offset, polynomials = tr.n_variables, {}
    for name, size in shape.fitted:
        values = x[offset : offset + size]
        polynomials[name] = ca.mtimes(ca.DM(to_coefficients(size)), values)
        offset += size
    fixed = Parameters.of_column(pi, n)
    p = ca.vertcat(
        pi[: len(SCALARS)],
        *(_padded(polynomials.get(name, getattr(fixed, name)), n) for name in ("area", "inflow")),
    )
    regularisation, inverse_scale = pi[vector_size(n)], pi[vector_size(n) + 1]
    g = [tr.residuals(w, p)]
    if any(name == "area" for name, _ in shape.fitted):
        g.append(_area_checks(n)(p))
    data = pi[head:]
    if shape.slots is None:
        misfit = _guide(tr, w, tf, p, data, shape.n_nodes)
    else:
        misfit = _misfit(tr, shape.slots, w, tf, p, data)
    f = inverse_scale * (misfit + regularisation * _curvature(n)(p))
    g = ca.vertcat(*g)
    solver = ca.nlpsol(
        "fit_area",
        "ipopt",
        {"x": x, "p": pi, "f": f, "g": g},
        {
            "expand": True,  # the SX Hessian evaluates in a fraction of the MX one's time
            "print_time": False,
            "show_eval_warnings": False,  # IPOPT backs off steps that leave the canopy's shape
            "calc_lam_p": False,
            "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-10, "mu_init": 1e-4, "max_iter": 500},
        },
    )
    return FitNLP(solver, ca.Function("objective", [x, pi], [f]), g.shape[0])


def _padded(c, n: int):
    return ca.vertcat(c, ca.DM.zeros(n - c.shape[0])) if c.shape[0] < n else c[:n]


def _area_checks(n: int) -> ca.Function:
    """p -> (a(1) - k, a(T) at AREA_CHECKS points of [T_0, 1])."""
    P, p = Parameters.symbolic(n)
    T = [P.drag_only_until + (1 - P.drag_only_until) * u for u in np.linspace(0.0, 1.0, AREA_CHECKS)]
    end = equations.area_ratio(P, 1.0) - P.steady_area_ratio
    return ca.Function("area_checks", [p], [ca.vertcat(end, *[equations.area_ratio(P, t) for t in T])])


def _curvature(n: int) -> ca.Function:
    P, p = Parameters.symbolic(n)
    return ca.Function("curvature", [p], [curvature(P.area, P.drag_only_until)])


def _intervals(tr: Transcription, phase: int, w):
    """Every interval's scaled states of a phase side by side, and their indices, for a map."""
    layout = tr.layouts[phase]
    nx, points = layout.phase.n_states, layout.n_points
    block = w[layout.offset : layout.offset + layout.intervals * points * nx]
    return ca.reshape(block, nx, points * layout.intervals), ca.DM(range(layout.intervals)).T


def _misfit(tr: Transcription, slots: tuple[int, int], w, tf, p, data):
    """Sum of weight (F(t / t_f) - F_measured)^2 over every interval's slots."""
    total, start = 0, 0
    for phase, (layout, count) in enumerate(zip(tr.layouts, slots)):
        size = layout.intervals * count
        t, force, weight = (
            ca.reshape(data[start + j * size : start + (j + 1) * size], count, layout.intervals)
            for j in range(3)
        )
        start += 3 * size
        Z, k = _intervals(tr, phase, w)
        function = _slot_function(tr, phase, count).map(layout.intervals)
        total += ca.sum2(function(Z, k, tf, p, t, force, weight))
    return total


def _slot_function(tr: Transcription, phase: int, count: int) -> ca.Function:
    """(Z, k, t_f, p, t, F, weight) -> the interval's share of the misfit."""
    layout = tr.layouts[phase]
    Z = ca.SX.sym("Z", layout.phase.n_states, layout.n_points)
    k, tf = ca.SX.sym("k"), ca.SX.sym("t_f")
    p = ca.SX.sym("p", vector_size(tr.n_coefficients))
    t, force, weight = (ca.SX.sym(name, count) for name in ("t", "F", "weight"))
    T_start, T_end = layout.phase.span(p)
    s = layout.local(t / tf, T_start, T_end, k)
    _, _, outputs = interpolants(tr)[phase].map(count)(s.T, Z, k, tf, p)
    total = ca.dot(weight, (outputs[0, :].T - force) ** 2)
    return ca.Function(f"misfit_{layout.phase.name}", [Z, k, tf, p, t, force, weight], [total])


def natural_spline(u, coefficients) -> ca.SX:
    """At each entry of the column u, the cubic spline c_0 + c_1 u + sum_i c_(i+2) (u - i)_+^3
    with knots at u = 0, 1, ..., (its truncated-power form): the trace's interpolant with its
    coefficients as parameters (CasADi's own parametric B-splines are MX only, and this form
    is the cheapest to differentiate: one cube a knot). Written as whole matrices, so that the
    graph is built in a few calls."""
    knots = coefficients.shape[0] - 2
    shift = ca.repmat(ca.DM(np.arange(knots, dtype=float)).T, u.shape[0], 1)
    powers = ca.fmax(ca.repmat(u, 1, knots) - shift, 0) ** 3
    return coefficients[0] + coefficients[1] * u + ca.mtimes(powers, coefficients[2:])


def truncated_power_coefficients(values: np.ndarray) -> np.ndarray:
    """The coefficients of :func:`natural_spline` interpolating ``values`` at u = 0, 1, ...,
    the natural cubic spline (scipy's), converted from its piecewise-polynomial form: the jump of
    the third derivative at each knot, over 6."""
    spline = CubicSpline(np.arange(len(values), dtype=float), values, bc_type="natural")
    third = 6 * spline.c[0]  # the constant third derivative on each piece
    jumps = np.diff(np.concatenate([[0.0], third, [0.0]])) / 6
    c0, c1 = spline.c[3, 0], spline.c[2, 0]
    # the curvature at u = 0 is 0 (natural), so the cubic's own start is the first jump
    return np.concatenate([[c0, c1], jumps[:-1]])


def _guide(tr: Transcription, w, tf, p, data, n_nodes: int):
    """Sum of weight (F - spline(t_f T))^2 over the collocation's nodes, at their T."""
    weight, T = data[:n_nodes], data[n_nodes : 2 * n_nodes]
    coefficients = data[2 * n_nodes : 2 * n_nodes + SPLINE_POINTS + 1]
    lo, hi = data[2 * n_nodes + SPLINE_POINTS + 1], data[2 * n_nodes + SPLINE_POINTS + 2]
    tf_, T_, c_, lo_, hi_ = (
        ca.SX.sym("t_f"),
        ca.SX.sym("T", n_nodes),
        ca.SX.sym("c", SPLINE_POINTS + 1),
        ca.SX.sym("lo"),
        ca.SX.sym("hi"),
    )
    spline = ca.Function(
        "spline",
        [tf_, T_, c_, lo_, hi_],
        [natural_spline((tf_ * T_ - lo_) / ((hi_ - lo_) / (SPLINE_POINTS - 1)), c_)],
    )
    measured = spline(tf, T, coefficients, lo, hi)
    return ca.dot(weight, (tr.node_force_function(w, p) - measured) ** 2)
