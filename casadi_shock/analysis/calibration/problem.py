"""Calibration as one IPOPT problem: the unknowns beside every test's collocation and fill time.

x = (u, w_1, ..., w_N, s): u the unknowns scaled to [0, 1] between their bounds, w_j test j's
collocation variables (fill times first; a reefed test's chain of segments), s the positions of
the interior measured maxima. Test j's parameters are affine in the unknowns' values v,
p_j = b_j + D_j v (:mod:`.rounds`). Constraints: each test's collocation equations and Eq 27,
and dF/ds = 0 at each interior measured maximum (one held at a phase's end is the force there).
Objective: half the sum of squared weighted residuals of every measured F_max, t_f and trace
sample, a sample on its interval's polynomial
(:func:`casadi_shock.analysis.fitting.problem.slot_parts`). Built once per thread for each
tuple of :class:`TestShape`; every number is a parameter.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from casadi_shock.analysis.fitting.problem import slot_data_size, slot_parts
from casadi_shock.memo import built, per_thread
from casadi_shock.numerics import separable
from casadi_shock.numerics.interpolation import on_interval
from casadi_shock.numerics.mapped_residuals import residual_parts
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.numerics.transcription import Transcription, chain_transcription
from casadi_shock.physics.stages import Structure
from casadi_shock.solver.options import IpoptOptions

#: A maximum's position may lie this far outside its interval (in intervals).
EXCURSION = 0.25
#: Weight of half the squared distance of the scaled unknowns from their start: it decides a
#: direction of the unknowns that the measurements leave undetermined (IPOPT's steps break down
#: on a singular reduced Hessian there) and moves a determined one by about PULL of its range.
PULL = 1e-8


@dataclass(frozen=True)
class TestShape:
    """What fixes one test's part of the NLP: its discretisation, the entries of p each unknown
    moves (index, rows), its measured F_max and t_f in order, its maximum (phase, interval, and s
    where held at a phase's end, else None), its trace's slots per interval (None: no trace) and
    its trace's snatch instant's index among the unknowns (None: not fitted)."""

    structure: Structure
    collocation: Collocation
    columns: tuple[tuple[int, tuple[int, ...]], ...]
    measures: tuple[str, ...]
    peak: tuple[int, int, float | None] | None
    slots: tuple[int, ...] | None
    origin: int | None = None

    @property
    def transcription(self) -> Transcription:
        return chain_transcription(self.structure, self.collocation)

    @property
    def size(self) -> int:
        """Its parameters: b, D's entries, (measured, sigma) per measurement, the trace's slots."""
        data = 0 if self.slots is None else slot_data_size(self.transcription, self.slots)
        moved = sum(len(rows) for _, rows in self.columns)
        return self.structure.size + moved + 2 * len(self.measures) + data


@dataclass(frozen=True)
class NLP:
    solver: ca.Function
    measures: ca.Function  # (x, parameters) -> per test (t_f, F_max, the maximum's s)
    objective: ca.Function  # (x, parameters) -> f


@per_thread(32)
def calibration_nlp(
    m: int, shapes: tuple[TestShape, ...], ipopt: IpoptOptions, constraint_tolerance: float
) -> NLP:
    """The one problem of m unknowns and tests of these shapes with IPOPT's options and
    ``constr_viol_tol``, built once in each thread: x = (u, w_1, ..., w_N, s), parameters (low,
    width, start of u, then each test's); its derivatives assembled term by term
    (:func:`casadi_shock.numerics.separable.nlp`)."""
    sizes = [shape.transcription.n_variables for shape in shapes]
    held = [shape.peak is not None and shape.peak[2] is None for shape in shapes]
    x = ca.MX.sym("x", m + sum(sizes) + sum(held))
    pi = ca.MX.sym("pi", 3 * m + sum(shape.size for shape in shapes))
    u, bounds = x[:m], (pi[:m], pi[m : 2 * m])
    objective = [(separable.term(_pull(m), [u, pi[2 * m : 3 * m]], x), 1.0)]
    constraints, measures = [], []
    offset, start, position = m, 3 * m, m + sum(sizes)
    for shape, size in zip(shapes, sizes):
        tr = shape.transcription
        w, q = x[offset : offset + size], pi[start : start + shape.size]
        offset += size
        start += shape.size
        k = moved = shape.structure.size + sum(len(rows) for _, rows in shape.columns)
        case = case_function(shape.structure.size, shape.columns, m)
        p = separable.Derived(case, (u,), (*bounds, q[:moved]))
        constraints += [separable.term(f, [*a, p], x, count) for f, a, count in residual_parts(tr, w)]
        s = ca.MX(ca.DM.nan())
        if shape.peak is not None:
            held_at = shape.peak[2]
            s = ca.MX(held_at) if held_at is not None else x[position]
            if held_at is None:
                position += 1
                constraints.append(separable.term(_test_values(shape, "slope"), [w, s, p], x))
        if shape.measures:
            data = q[k : k + 2 * len(shape.measures)]
            objective.append((separable.term(_measured(shape), [w, s, data, p], x), 1.0))
            k += 2 * len(shape.measures)
        if shape.slots is not None:
            shift = ca.MX(0.0)
            if shape.origin is not None:
                shift = separable.Derived(_value_of(m, shape.origin), (u,), bounds)
            parts = slot_parts(tr, shape.slots, w, q[k:], shift)
            objective += [(separable.term(f, [*a, p], x, count), 0.5) for f, a, count in parts]
        values = _test_values(shape, "values")(w, s, case(u, *bounds, q[:moved]))
        measures.append(ca.vertcat(values, s))
    nlp, derivatives = separable.nlp(x, pi, constraints, objective)
    quasi_newton = {}
    if any(shape.slots is not None for shape in shapes):
        # with a trace's samples, IPOPT's steps on the exact Hessian can leave the collocation
        # equations where it cannot return (a reefed drop's trace); its quasi-Newton ones do not
        quasi_newton = {"hessian_approximation": "limited-memory"}
        del derivatives["hess_lag"]
    options = ipopt.nlpsol(
        acceptable_tol=1e-5,
        constr_viol_tol=constraint_tolerance,
        acceptable_iter=3,
        mu_strategy="adaptive",
        **quasi_newton,
    )
    # every derivative is given, and no multiplier is asked of nlpsol: it builds none
    solver = ca.nlpsol("calibrate", "ipopt", nlp, {**options, **derivatives, "no_nlp_grad": True})
    return NLP(
        solver,
        ca.Function("measures", [x, pi], [ca.horzcat(*measures)]),
        ca.Function("objective", [x, pi], [nlp["f"]]),
    )


def _pull(m: int) -> ca.Function:
    """(u, its start) -> PULL |u - start|^2 / 2."""
    u, start = ca.SX.sym("u", m), ca.SX.sym("start", m)
    return ca.Function("pull", [u, start], [PULL * ca.sumsqr(u - start) / 2])


def _value_of(m: int, index: int) -> ca.Function:
    """(u, low, width) -> the value low + width u of unknown ``index``."""
    u, low, width = (ca.SX.sym(name, m) for name in ("u", "low", "width"))
    return ca.Function(f"value_{index}", [u, low, width], [low[index] + width[index] * u[index]])


@built(32)
def case_function(size: int, columns: tuple[tuple[int, tuple[int, ...]], ...], m: int) -> ca.Function:
    """(u, low, width, q) -> a case's p = b + D v of ``size`` numbers, v = low + width u the m
    unknowns' values, q holding b and then D's entries column by column: ``columns`` pairs each
    unknown's index with the rows of p it moves."""
    u, low, width = (ca.SX.sym(name, m) for name in ("u", "low", "width"))
    k = size
    q = ca.SX.sym("q", size + sum(len(rows) for _, rows in columns))
    v, p = low + width * u, q[:size]
    for index, rows in columns:
        spread = ca.DM(ca.Sparsity.triplet(size, len(rows), list(rows), list(range(len(rows)))), 1.0)
        p = p + ca.mtimes(spread, q[k : k + len(rows)]) * v[index]
        k += len(rows)
    return ca.Function("case", [u, low, width, q], [p])


@built(32)
def _test_values(shape: TestShape, which: str) -> ca.Function:
    """(w, s, p) -> a test's (t_f or its opening time, F at its maximum's position s) ("values"),
    or dF/ds there ("slope"); NaN where it has no maximum."""
    tr = shape.transcription
    w, s, p = ca.SX.sym("w", tr.n_variables), ca.SX.sym("s"), ca.SX.sym("p", tr.n_parameters)
    force = slope = ca.SX(ca.DM.nan())
    if shape.peak is not None:
        phase, interval, _ = shape.peak
        layout = tr.layouts[phase]
        Z = ca.reshape(w[layout.block(interval)], layout.phase.n_states, -1)
        force, slope = peak_function(tr, phase)(s, Z, interval, w[: tr.n_head], p)
    outputs = [opening_time(tr, w, p), force] if which == "values" else [slope]
    return ca.Function(f"test_{which}", [w, s, p], [ca.vertcat(*outputs)])


@built(32)
def _measured(shape: TestShape) -> ca.Function:
    """(w, s, data, p) -> half the sum of ((computed - measured) / sigma)^2 over the test's
    measured t_f and F_max, data holding (measured, sigma) of each."""
    tr = shape.transcription
    w, s, p = ca.SX.sym("w", tr.n_variables), ca.SX.sym("s"), ca.SX.sym("p", tr.n_parameters)
    data = ca.SX.sym("data", 2 * len(shape.measures))
    opening, force = ca.vertsplit(_test_values(shape, "values")(w, s, p))
    total = 0
    for i, what in enumerate(shape.measures):
        computed = opening if what == "filling_time" else force
        total += ((computed - data[2 * i]) / data[2 * i + 1]) ** 2 / 2
    return ca.Function("measured", [w, s, data, p], [total])


def opening_time(tr: Transcription, w, p):
    """t_f of the report's opening; a chained one's time from snatch to the end of its last
    inflation (its origin and scale: it ends at T = 1)."""
    if not tr.chained:
        return w[0]
    timing = tr.timing(w, p)
    last = tr.last_inflation
    return timing[3, last] + timing[2, last]


@built(16)
def peak_function(tr: Transcription, phase: int) -> ca.Function:
    """(s, Z, k, head, p) -> (F, dF/ds) of Eq 28 on interval k's polynomial of a segment."""
    inputs, _, _, outputs = on_interval(tr, tr.layouts[phase])
    force = outputs[0]
    return ca.Function(f"peak_{phase}", inputs, [force, ca.jacobian(force, inputs[0])])
