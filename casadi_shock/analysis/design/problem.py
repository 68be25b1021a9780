"""A design as one IPOPT problem: the chosen inputs beside the opening's collocation variables.

x = (u, w, z, s): u the chosen inputs scaled to [0, 1] between their bounds, w the collocation
variables (every fill time first), z one epigraph variable per force maximum the design asks for
(the whole opening's, a stage's), in units of the start's F_max, and s the positions of those
maxima that lie inside an interval. The case's p = b + D v is affine in the inputs' values
v = low + width u. Constraints: the collocation equations and every Eq 27; F / F_scale - z <= 0 at
every interval's points and end in the maximum's segments (the force's jumps at each segment's
start among them); where the maximum lies inside an interval, dF/ds = 0 at s and F(s) / F_scale -
z <= 0 there, so that z reaches the polynomial's maximum and not only its points'; and the
results the design bounds. Every derivative is assembled term by term
(:func:`casadi_shock.numerics.separable.nlp`).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from casadi_shock.analysis.calibration.problem import case_function, opening_time, peak_function
from casadi_shock.memo import BUILDING
from casadi_shock.numerics import separable
from casadi_shock.numerics.collocation import speed_scale
from casadi_shock.numerics.interpolation import interpolants
from casadi_shock.numerics.mapped_residuals import interval_columns, residual_parts
from casadi_shock.numerics.transcription import Transcription
from casadi_shock.physics import equations
from casadi_shock.physics.parameters import Parameters

#: A maximum's position may lie this far outside its interval (in intervals).
EXCURSION = 0.25
#: The kinds of constraint: = 0, <= 0, and a bounded result (RESULT + its index).
EQUAL, AT_MOST_ZERO, RESULT = 0, 1, 2


@dataclass(frozen=True)
class Maximum:
    """A force maximum the design asks for: its result's name, its segments, and where the start
    has it: (segment, interval, s), s None where it is held at a segment's end (``at``: there)."""

    name: str
    segments: tuple[int, ...]
    segment: int
    interval: int
    s: float | None
    at: float = 0.0


@dataclass(frozen=True)
class DesignNLP:
    """A design's solver and its results as a Function (x, parameters) -> each result named."""

    solver: ca.Function
    results: ca.Function
    names: tuple[str, ...]
    kinds: np.ndarray  # per constraint: EQUAL, AT_MOST_ZERO, or RESULT + r for result r


def design_nlp(
    tr: Transcription,
    columns: tuple[tuple[int, tuple[int, ...]], ...],
    maxima: tuple[Maximum, ...],
    results: tuple[str, ...],
    stage_heads: dict[str, int],
    objective: str | int,
    ipopt_options: dict,
) -> DesignNLP:
    """The design's NLP on a transcription: the chosen inputs (``columns``: each one's index and
    the rows of p it moves), the epigraphs of ``maxima``, the other ``results`` (each bounded by
    the parameters' rows), and ``objective`` (a result's name, a maximum's, or a chosen input's
    index: its value less its low bound) times the parameters' sign / scale. Parameters: (low,
    width, b and D's entries as :func:`.calibration.problem.case_function` takes them, F_scale,
    objective's sign / scale)."""
    with BUILDING:
        return _build(tr, columns, maxima, results, stage_heads, objective, ipopt_options)


def _build(tr, columns, maxima, results, stage_heads, objective, ipopt_options) -> DesignNLP:
    m, size = len(columns), tr.n_parameters
    moved = size + sum(len(rows) for _, rows in columns)
    positions = [maximum for maximum in maxima if maximum.s is not None]
    x = ca.MX.sym("x", m + tr.n_variables + len(maxima) + len(positions))
    pi = ca.MX.sym("pi", 2 * m + moved + 2)
    u, w = x[:m], x[m : m + tr.n_variables]
    z = x[m + tr.n_variables : m + tr.n_variables + len(maxima)]
    low, width, q = pi[:m], pi[m : 2 * m], pi[2 * m : 2 * m + moved]
    force_scale, objective_scale = pi[-2], pi[-1]
    case = case_function(size, columns, m)
    p = separable.Derived(case, (u,), (low, width, q))
    constraints = [separable.term(f, [*a, p], x, count) for f, a, count in residual_parts(tr, w)]
    kinds = [np.full(tr.n_variables, EQUAL)]
    head = w[: tr.n_head]
    for index, maximum in enumerate(maxima):
        _epigraph(tr, x, w, z[index], force_scale, p, maximum, positions, constraints, kinds)
    names = [maximum.name for maximum in maxima]
    peak = maxima[names.index("max_force")] if "max_force" in names else None
    where = None
    if peak is not None:  # the opening's maximum's position: an unknown, or where it is held
        s = x[x.shape[0] - len(positions) + positions.index(peak)] if peak.s is not None else peak.at
        where = [s, peak.interval, head]

    def result_term(name: str):
        if name == "time_of_max_force":
            return _time_function(tr, peak.segment), [*where, p]
        return _result_function(tr, name, stage_heads), [w, p]

    bounded = [separable.term(*result_term(name), x) for name in results]
    constraints += bounded
    kinds += [np.array([RESULT + r]) for r in range(len(results))]
    if isinstance(objective, int):  # a chosen input's value
        goal = separable.term(_unscaled(), [u[objective], width[objective]], x)
    elif objective in names:
        goal = separable.term(_unscaled(), [z[names.index(objective)], force_scale], x)
    else:
        goal = separable.term(*result_term(objective), x)
    nlp, derivatives = separable.nlp(x, pi, constraints, [(goal, objective_scale)])
    # every derivative is given: nlpsol builds none (the multipliers come from IPOPT itself)
    solver = ca.nlpsol("optimise", "ipopt", nlp, {**ipopt_options, **derivatives, "no_nlp_grad": True})
    outputs = ca.vertcat(*(term.value() for term in bounded), z * force_scale)
    names = (*results, *names)
    results_function = ca.Function("results", [x, pi], [outputs])
    return DesignNLP(solver, results_function, names, np.concatenate(kinds))


def _epigraph(tr, x, w, z, force_scale, p, maximum: Maximum, positions: list, constraints: list, kinds: list):
    """A maximum's constraints, added to ``constraints`` (their kinds to ``kinds``): the force at
    every interval's points and end of its segments at or below z, and where it lies inside an
    interval, dF/ds = 0 at its position and the force there at or below z."""
    head = w[: tr.n_head]
    for segment in maximum.segments:
        Z, k = interval_columns(tr, segment, w)
        intervals = tr.layouts[segment].intervals
        arguments = [Z, k, head, z, force_scale, p]
        constraints.append(separable.term(_nodes_function(tr, segment), arguments, x, intervals))
        kinds.append(np.full(constraints[-1].function.size1_out(0) * intervals, AT_MOST_ZERO))
    if maximum.s is not None:
        layout = tr.layouts[maximum.segment]
        Z = ca.reshape(w[layout.block(maximum.interval)], layout.phase.n_states, -1)
        s = x[x.shape[0] - len(positions) + positions.index(maximum)]
        arguments = [s, Z, maximum.interval, head, z, force_scale, p]
        constraints.append(separable.term(_peak_function(tr, maximum.segment), arguments, x))
        kinds.append(np.array([EQUAL, AT_MOST_ZERO]))


def _unscaled() -> ca.Function:
    """(z, scale) -> z scale: the force maximum z stands for, or a chosen input's value over its
    low bound."""
    z, scale = ca.SX.sym("z"), ca.SX.sym("scale")
    return ca.Function("epigraph", [z, scale], [z * scale])


def _nodes_function(tr: Transcription, segment: int) -> ca.Function:
    """(Z, k, head, z, F_scale, p) -> F / F_scale - z at interval k's points and its end."""
    tau = sorted({*map(float, tr.basis.tau), 1.0})
    Z = ca.SX.sym("Z", tr.layouts[segment].phase.n_states, tr.layouts[segment].n_points)
    k, head, p = ca.SX.sym("k"), ca.SX.sym("head", tr.n_head), ca.SX.sym("p", tr.n_parameters)
    z, scale = ca.SX.sym("z"), ca.SX.sym("scale")
    _, _, outputs = interpolants(tr)[segment].map(len(tau))(ca.DM(tau).T, Z, k, head, p)
    return ca.Function(f"nodes_{segment}", [Z, k, head, z, scale, p], [outputs[0, :].T / scale - z])


def _peak_function(tr: Transcription, segment: int) -> ca.Function:
    """(s, Z, k, head, z, F_scale, p) -> (dF/ds / F_scale, F(s) / F_scale - z) on interval k."""
    s, k, head, p = (
        ca.SX.sym("s"),
        ca.SX.sym("k"),
        ca.SX.sym("head", tr.n_head),
        ca.SX.sym("p", tr.n_parameters),
    )
    Z = ca.SX.sym("Z", tr.layouts[segment].phase.n_states, tr.layouts[segment].n_points)
    z, scale = ca.SX.sym("z"), ca.SX.sym("scale")
    force, slope = peak_function(tr, segment)(s, Z, k, head, p)
    return ca.Function(
        f"peak_{segment}", [s, Z, k, head, z, scale, p], [ca.vertcat(slope / scale, force / scale - z)]
    )


def _time_function(tr: Transcription, segment: int) -> ca.Function:
    """(s, k, head, p) -> the time after snatch of local position s of interval k of a segment."""
    s, k, head, p = ca.SX.sym("s"), ca.SX.sym("k"), ca.SX.sym("head", tr.n_head), tr.symbols.p
    T_start, T_end, scale, origin = tr.spans(head)[segment]  # of the case's own symbols
    time = origin + scale * tr.layouts[segment].position(T_start, T_end, k, s)
    return ca.Function(f"time_{segment}", [s, k, head, p], [time])


def _result_function(tr: Transcription, name: str, stage_heads: dict[str, int]) -> ca.Function:
    """(w, p) -> a result: filling_time (the opening's), final_velocity, descent_speed or an
    inflation stage's ``<stage>.filling_time``."""
    w, p = ca.SX.sym("w", tr.n_variables), ca.SX.sym("p", tr.n_parameters)
    if name == "filling_time":
        value = opening_time(tr, w, p)
    elif name == "final_velocity":
        final = tr.layouts[tr.last_inflation].final(w)[0]
        value = final * speed_scale(Parameters.of_column(p, tr.n_coefficients))
    elif name == "descent_speed":
        value = equations.descent_speed(Parameters.of_column(p, tr.n_coefficients))
    else:
        value = w[stage_heads[name]]
    return ca.Function("result", [w, p], [value])


def bounds_of(tr: Transcription, m: int, start_w: np.ndarray, n_groups: int, n_positions: int):
    """lbx and ubx: u in [0, 1], every fill time at least a thousandth of its start, the maxima's
    positions within EXCURSION of their intervals."""
    lbx = np.concatenate([np.zeros(m), np.full(tr.n_variables, -np.inf), np.full(n_groups, -np.inf)])
    ubx = np.concatenate([np.ones(m), np.full(tr.n_variables + n_groups, np.inf)])
    lbx[m : m + tr.n_stages] = 1e-3 * start_w[: tr.n_stages]
    lbx = np.concatenate([lbx, np.full(n_positions, -EXCURSION)])
    ubx = np.concatenate([ubx, np.full(n_positions, 1 + EXCURSION)])
    return lbx, ubx
