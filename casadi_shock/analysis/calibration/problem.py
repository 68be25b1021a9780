"""Calibration as one IPOPT problem: the unknowns beside every test's collocation and fill time.

x = (u, w_1, ..., w_N, s): u the unknowns scaled to [0, 1] between their bounds, w_j test j's
collocation variables (fill times first; a reefed test's chain of segments), s the positions of
the interior measured maxima. Test j's parameters are affine in the unknowns' values v,
p_j = b_j + D_j v (:mod:`.rounds`). Constraints: each test's collocation equations and Eq 27,
and dF/ds = 0 at each interior measured maximum (one held at a phase's end is the force there).
Objective: half the sum of squared weighted residuals of every measured F_max, t_f and trace
sample, a sample on its interval's polynomial
(:func:`casadi_shock.analysis.fitting.problem.slot_misfit`). Built once per thread for each
tuple of :class:`TestShape`; every number is a parameter.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from casadi_shock.analysis.fitting.problem import slot_data_size, slot_misfit
from casadi_shock.memo import built, per_thread
from casadi_shock.numerics.interpolation import on_interval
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
    width, start of u, then each test's)."""
    u = ca.MX.sym("u", m)
    pi = ca.MX.sym("pi", 3 * m + sum(shape.size for shape in shapes))
    v = pi[:m] + pi[m : 2 * m] * u
    f = PULL * ca.sumsqr(u - pi[2 * m : 3 * m]) / 2
    variables, positions, g, measures, offset = [u], [], [], [], 3 * m
    for shape in shapes:
        tr = shape.transcription
        w = ca.MX.sym("w", tr.n_variables)
        variables.append(w)
        q = pi[offset : offset + shape.size]
        offset += shape.size
        size = k = shape.structure.size
        p = q[:k]
        for index, rows in shape.columns:
            spread = ca.DM(ca.Sparsity.triplet(size, len(rows), list(rows), list(range(len(rows)))), 1.0)
            p = p + ca.mtimes(spread, q[k : k + len(rows)]) * v[index]
            k += len(rows)
        g.append(tr.residuals(w, p))
        peak_force, s = ca.DM.nan(), ca.DM.nan()
        if shape.peak is not None:
            phase, interval, held_at = shape.peak
            s = ca.DM(held_at) if held_at is not None else ca.MX.sym("s")
            layout = tr.layouts[phase]
            Z = ca.reshape(w[layout.block(interval)], layout.phase.n_states, -1)
            peak_force, slope = _peak_function(tr, phase)(s, Z, interval, w[: tr.n_head], p)
            if held_at is None:
                positions.append(s)
                g.append(slope)
        opening = _opening_time(tr, w, p)
        for what in shape.measures:
            computed = opening if what == "filling_time" else peak_force
            f += ((computed - q[k]) / q[k + 1]) ** 2 / 2
            k += 2
        if shape.slots is not None:
            shift = 0.0 if shape.origin is None else v[shape.origin]
            f += slot_misfit(tr, shape.slots, w, p, q[k:], shift) / 2
        measures.append(ca.vertcat(opening, peak_force, s))
    x = ca.vertcat(*variables, *positions)
    traced = any(shape.slots is not None for shape in shapes)
    options = ipopt.nlpsol(
        acceptable_tol=1e-5,
        constr_viol_tol=constraint_tolerance,
        acceptable_iter=3,
        mu_strategy="adaptive",
        **({"hessian_approximation": "limited-memory"} if traced else {}),
    )
    solver = ca.nlpsol("calibrate", "ipopt", {"x": x, "p": pi, "f": f, "g": ca.vertcat(*g)}, options)
    return NLP(
        solver,
        ca.Function("measures", [x, pi], [ca.horzcat(*measures)]),
        ca.Function("objective", [x, pi], [f]),
    )


def _opening_time(tr: Transcription, w, p):
    """t_f of the report's opening; a chained one's time from snatch to the end of its last
    inflation (its origin and scale: it ends at T = 1)."""
    if not tr.chained:
        return w[0]
    timing = tr.timing(w, p)
    last = tr.last_inflation
    return timing[3, last] + timing[2, last]


@built(16)
def _peak_function(tr: Transcription, phase: int) -> ca.Function:
    """(s, Z, k, head, p) -> (F, dF/ds) of Eq 28 on interval k's polynomial of a segment."""
    inputs, _, _, outputs = on_interval(tr, tr.layouts[phase])
    force = outputs[0]
    return ca.Function(f"peak_{phase}", inputs, [force, ca.jacobian(force, inputs[0])])
