"""The fit's two IPOPT problems, built once per shape and solved for every trace.

A :class:`FitShape` fixes the structure (discretisation, opening, fitted polynomials' sizes,
samples per interval); every number of a fit is a parameter, so a later fit of the same shape
builds nothing. Each NLP is MX calls of small mapped SX Functions, and its exact derivatives are
assembled from theirs (:mod:`casadi_shock.numerics.separable`).

Per interval of each segment the misfit holds ``slots`` samples (t, F_measured, weight; weight 0
leaves a slot empty), each on its interval's polynomial at the local position of
T = (t - origin) / t_f of its stage, outside [0, 1] where the fill times have moved it over an
edge. The guide evaluates the model at fixed positions of every interval against the trace's
spline at t = origin + t_f T.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from casadi_shock.memo import built, per_thread
from casadi_shock.numerics import separable
from casadi_shock.numerics.interpolation import interpolants, sample_positions
from casadi_shock.numerics.mapped_residuals import interval_columns, residual_parts
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.numerics.transcription import Transcription, chain_transcription
from casadi_shock.physics import equations
from casadi_shock.physics.parameters import SCALARS, Parameters, vector_size
from casadi_shock.physics.stages import Structure
from casadi_shock.solver.options import IpoptOptions

#: The guide's points per interval (and each phase's end).
GUIDE_SAMPLES = 8
#: Knots of the guide's spline of the trace, evenly spaced over it, each a run of samples' mean.
SPLINE_POINTS = 50
#: Points on [T_0, 1] at which a fitted area must stay positive (and below a bound).
AREA_CHECKS = 61
SMALLEST_AREA = 1e-4
#: Parameters between the case's vector and the stage's data (:func:`parameter_vector`).
HEAD = ("regularisation", "inverse_scale")


@dataclass(frozen=True)
class FitShape:
    """What fixes a fit's NLP: ``fitted`` pairs each fitted polynomial (the unreefed vector's area
    or inflow) with its number of values; ``slots``: the misfit's samples per interval of each
    segment (None: the guide); ``origin``: the snatch's time on the trace's clock is the last
    unknown."""

    collocation: Collocation
    structure: Structure
    fitted: tuple[tuple[str, int], ...]
    slots: tuple[int, ...] | None = None
    origin: bool = False

    @property
    def transcription(self) -> Transcription:
        return chain_transcription(self.structure, self.collocation)

    @property
    def n_coefficients(self) -> int:
        return self.structure.n_coefficients

    @property
    def n_values(self) -> int:
        return sum(size for _, size in self.fitted)

    @property
    def n_guide(self) -> int:
        """The guide's points (:func:`guide_positions`)."""
        return sum(len(s) for _, s in guide_positions(self.transcription))

    def data_size(self) -> int:
        """Entries of the stage's data in the parameter vector."""
        if self.slots is None:
            return self.n_guide + SPLINE_POINTS + 4
        return slot_data_size(self.transcription, self.slots)


def slot_data_size(tr: Transcription, slots: tuple[int, ...]) -> int:
    """Entries of the misfit's data: (t, F, weight) in every slot of every interval."""
    return sum(3 * layout.intervals * count for layout, count in zip(tr.layouts, slots))


def parameter_vector(case: np.ndarray, regularisation: float, scale: float, data: np.ndarray) -> np.ndarray:
    """The NLP's parameters: the case's vector, the regularisation weight, 1 / the objective's
    scale, then the stage's data."""
    return np.concatenate([case, [regularisation, 1.0 / scale], data])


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
    """A built fit: its IPOPT solver and the objective alone."""

    solver: ca.Function
    objective: ca.Function


def fit_nlp_for(shape: FitShape, options) -> FitNLP:
    """:func:`fit_nlp` with a :class:`.FitOptions`' IPOPT options and constraint tolerance."""
    return fit_nlp(shape, options.ipopt, options.constraint_tolerance)


@per_thread(32)
def fit_nlp(shape: FitShape, ipopt: IpoptOptions, constraint_tolerance: float) -> FitNLP:
    """The NLP of a shape with IPOPT's options and ``constr_viol_tol``, built once in each
    thread (an nlpsol keeps its last call's stats): x is (w, the fitted polynomials' values[, the
    origin]); its derivatives are assembled from its terms' (:func:`fit_functions`)."""
    nlp, derivatives = fit_functions(shape)
    options = ipopt.nlpsol(mu_init=1e-4, constr_viol_tol=constraint_tolerance, **_acceptable(shape))
    # every derivative is given, and no multiplier is asked of nlpsol: it builds none
    solver = ca.nlpsol("fit_area", "ipopt", nlp, {**options, **derivatives, "no_nlp_grad": True})
    return FitNLP(solver, ca.Function("objective", [nlp["x"], nlp["p"]], [nlp["f"]]))


def fit_functions(shape: FitShape) -> tuple[dict, dict[str, ca.Function]]:
    """A shape's NLP as nlpsol takes it (x, p, f, g), and its derivatives' Functions as nlpsol's
    options take them (:func:`.separable.nlp`)."""
    tr = shape.transcription
    x = ca.MX.sym("x", tr.n_variables + shape.n_values + int(shape.origin))
    pi = ca.MX.sym("pi", shape.structure.size + len(HEAD) + shape.data_size())
    return separable.nlp(x, pi, *fit_terms(shape, x, pi))


def fit_terms(
    shape: FitShape, x: ca.MX, pi: ca.MX
) -> tuple[list[separable.Term], list[tuple[separable.Term, ca.MX]]]:
    """The NLP's constraints (the collocation equations, the area's checks) and its objective's
    terms with their weights (the misfit or the guide, the curvature), each a :class:`.Term`."""
    tr = shape.transcription
    n, case = shape.n_coefficients, shape.structure.size
    w = x[: tr.n_variables]
    shift = x[-1] if shape.origin else ca.MX(0.0)
    regularisation, inverse_scale = pi[case], pi[case + 1]
    data = pi[case + len(HEAD) :]
    constraints = [_term(shape, x, pi, *part) for part in residual_parts(tr, w)]
    if any(name == "area" for name, _ in shape.fitted):
        constraints.append(_term(shape, x, pi, _area_checks(n, case), []))
    if shape.slots is None:
        parts = _guide_parts(tr, w, data, shift)
    else:
        parts = slot_parts(tr, shape.slots, w, data, shift)
    objective = [(_term(shape, x, pi, *part), inverse_scale) for part in parts]
    objective.append((_term(shape, x, pi, _curvature(n, case), []), inverse_scale * regularisation))
    return constraints, objective


@built(64)
def case_function(shape: FitShape) -> ca.Function:
    """(the fitted polynomials' values, the case's numbers) -> the transcription's p: the fitted
    polynomials' coefficients in the case's vector (a chained opening's lines and the open phase's
    end follow the unreefed vector)."""
    n, size = shape.n_coefficients, shape.structure.size
    values, case = ca.SX.sym("values", shape.n_values), ca.SX.sym("case", size)
    offset, polynomials = 0, {}
    for name, count in shape.fitted:
        polynomials[name] = ca.mtimes(ca.DM(to_coefficients(count)), values[offset : offset + count])
        offset += count
    fixed = Parameters.of_column(case, n)
    base = ca.vertcat(
        case[: len(SCALARS)],
        *(_padded(polynomials.get(name, getattr(fixed, name)), n) for name in ("area", "inflow")),
    )
    p = ca.vertcat(base, case[vector_size(n) :]) if shape.structure.chained else base
    return ca.Function("case", [values, case], [p])


def _term(shape: FitShape, x: ca.MX, pi: ca.MX, function: ca.Function, arguments: list, count: int = 1):
    """A part of the NLP, ``function`` of ``arguments`` and the case's vector p (its last input),
    as a :class:`.Term` of x: p built from the fitted values in x and the case's numbers in pi."""
    values = x[shape.transcription.n_variables : shape.transcription.n_variables + shape.n_values]
    case = separable.Derived(case_function(shape), (values,), (pi[: shape.structure.size],))
    return separable.term(function, [*arguments, case], x, count)


def _acceptable(shape: FitShape) -> dict:
    """The misfit's stopping rule: a noisy trace's misfit seldom reaches IPOPT's tolerance, so three
    iterations within the acceptable level (1e-6) end it (1e-8 can lead an inflow fit astray)."""
    return {} if shape.slots is None else {"acceptable_iter": 3}


def _padded(c, n: int):
    return ca.vertcat(c, ca.DM.zeros(n - c.shape[0]))


def _area_checks(n: int, size: int) -> ca.Function:
    """p -> (a(1) - k, a(T) at AREA_CHECKS points of [T_0, 1]), p of ``size`` numbers."""
    p = ca.SX.sym("p", size)
    P = Parameters.of_column(p, n)
    T = [P.drag_only_until + (1 - P.drag_only_until) * u for u in np.linspace(0.0, 1.0, AREA_CHECKS)]
    end = equations.area_ratio(P, 1.0) - P.steady_area_ratio
    return ca.Function("area_checks", [p], [ca.vertcat(end, *[equations.area_ratio(P, t) for t in T])])


def _curvature(n: int, size: int) -> ca.Function:
    """p -> the integral of a''(T)^2 over [T_0, 1], p of ``size`` numbers."""
    p = ca.SX.sym("p", size)
    P = Parameters.of_column(p, n)
    return ca.Function("curvature", [p], [curvature(P.area, P.drag_only_until)])


def slot_parts(tr: Transcription, slots: tuple[int, ...], w, data, shift) -> list:
    """The misfit per segment as (function, its inputs but p, intervals): each interval's slots."""
    parts, start, head = [], 0, w[: tr.n_head]
    for segment, (layout, count) in enumerate(zip(tr.layouts, slots)):
        size = layout.intervals * count
        t, force, weight = (
            ca.reshape(data[start + j * size : start + (j + 1) * size], count, layout.intervals)
            for j in range(3)
        )
        start += 3 * size
        Z, k = interval_columns(tr, segment, w)
        parts.append(
            (_slot_function(tr, segment, count), [Z, k, head, t, force, weight, shift], layout.intervals)
        )
    return parts


def _slot_function(tr: Transcription, segment: int, count: int) -> ca.Function:
    """(Z, k, head, t, F, weight, shift, p) -> the interval's share of the misfit (``head``: the
    fill times and T_r that lead the decision vector)."""
    layout = tr.layouts[segment]
    Z = ca.SX.sym("Z", layout.phase.n_states, layout.n_points)
    k, head, p = ca.SX.sym("k"), ca.SX.sym("head", tr.n_head), tr.symbols.p
    t, force, weight = (ca.SX.sym(name, count) for name in ("t", "F", "weight"))
    shift = ca.SX.sym("shift")
    T_start, T_end, scale, origin = tr.spans(head)[segment]
    s = layout.local((t - shift - origin) / scale, T_start, T_end, k)
    _, _, outputs = interpolants(tr)[segment].map(count)(s.T, Z, k, head, p)
    total = ca.dot(weight, (outputs[0, :].T - force) ** 2)
    return ca.Function(f"misfit_{layout.phase.name}", [Z, k, head, t, force, weight, shift, p], [total])


def natural_spline(u, coefficients) -> ca.SX:
    """At each entry of the column u in [0, count - 3], the cubic spline sum_i c_i B3(u - i + 1) on
    the knots u = -3, -2, ..., B3 the centred cardinal cubic B-spline: the trace's interpolant with
    its coefficients as parameters (CasADi's parametric B-splines are MX only). Only the four
    coefficients of u's knot span are taken, by comparisons that carry no derivative, so the
    derivatives are the span's cubic's alone."""
    count = coefficients.shape[0]
    i = ca.fmin(ca.floor(u), count - 4)
    f = u - i
    spans = ca.repmat(ca.DM(np.arange(count)).T, u.shape[0], 1) == ca.repmat(i, 1, count)
    # the span [i, i + 1) meets the B-splines centred at i - 1 ... i + 2 (coefficients i ... i + 3)
    weights = [(1 - f) ** 3, (2 - f) ** 3 - 4 * (1 - f) ** 3, (1 + f) ** 3 - 4 * f**3, f**3]
    total = 0
    for m, weight in enumerate(weights):
        selected = ca.mtimes(spans[:, : count - m], coefficients[m:])
        total += selected * weight / 6
    return total


def spline_coefficients(values: np.ndarray) -> np.ndarray:
    """The coefficients of :func:`natural_spline` interpolating ``values`` at u = 0, 1, ...:
    scipy's natural cubic spline on those knots, in the B-spline basis."""
    from scipy.interpolate import make_interp_spline  # imported here: a tenth of a second

    n = len(values)
    knots = np.arange(-3.0, n + 3.0)
    return make_interp_spline(np.arange(float(n)), values, k=3, t=knots, bc_type="natural").c


def guide_positions(tr: Transcription) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per segment, the guide's points: interval k and local position s of GUIDE_SAMPLES even
    steps per interval, and the segment's end."""
    return [sample_positions(tr, segment, GUIDE_SAMPLES) for segment in range(len(tr.layouts))]


def _guide_parts(tr: Transcription, w, data, shift) -> list:
    """The guide per segment as (function, its inputs but p, copies): every interval's
    GUIDE_SAMPLES points by one map, then the segment's end (``shift``: where the snatch lies on
    the trace's clock)."""
    head, parts, start = w[: tr.n_head], [], 0
    spline = [data[-(SPLINE_POINTS + 4) : -2], data[-2], data[-1], shift]
    for segment, layout in enumerate(tr.layouts):
        Z, k = interval_columns(tr, segment, w)
        size = layout.intervals * GUIDE_SAMPLES
        weight = ca.reshape(data[start : start + size], GUIDE_SAMPLES, layout.intervals)
        parts.append(
            (_guide_function(tr, segment, GUIDE_SAMPLES), [Z, k, head, weight, *spline], layout.intervals)
        )
        last = layout.intervals - 1
        end = ca.reshape(w[layout.block(last)], layout.phase.n_states, -1)
        parts.append(
            (_guide_function(tr, segment, 1), [end, ca.DM(last), head, data[start + size], *spline], 1)
        )
        start += size + 1
    return parts


def _guide_function(tr: Transcription, segment: int, count: int) -> ca.Function:
    """(Z, k, head, weight, spline coefficients, lo, hi, shift, p) -> an interval's share of the
    guide: at ``count`` even steps of it (1: its end), weight (F - spline(t + shift))^2, the
    spline 0 before the trace's start ``lo`` (a fitted origin may not slide the model's start
    where no sample is; a load cell reads 0 there) and held at its value after its end ``hi``."""
    layout = tr.layouts[segment]
    Z = ca.SX.sym("Z", layout.phase.n_states, layout.n_points)
    k, head, p = ca.SX.sym("k"), ca.SX.sym("head", tr.n_head), tr.symbols.p
    weight, c = ca.SX.sym("weight", count), ca.SX.sym("c", SPLINE_POINTS + 2)
    lo, hi, shift = ca.SX.sym("lo"), ca.SX.sym("hi"), ca.SX.sym("shift")
    s = ca.DM(np.linspace(0.0, 1.0, count + 1)[:-1] if count > 1 else [1.0]).T
    T, _, outputs = interpolants(tr)[segment].map(count)(s, Z, k, head, p)
    _, _, scale, origin = tr.spans(head)[segment]
    u = (origin + scale * T.T + shift - lo) / ((hi - lo) / (SPLINE_POINTS - 1))
    held = natural_spline(ca.fmin(ca.fmax(u, 0), SPLINE_POINTS - 1), c)
    measured = ca.if_else(u < 0, 0, held)  # before the trace, the snatch's zero; after, its last value
    total = ca.dot(weight, (outputs[0, :].T - measured) ** 2)
    return ca.Function(
        f"guide_{layout.phase.name}_{count}", [Z, k, head, weight, c, lo, hi, shift, p], [total]
    )
