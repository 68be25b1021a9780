"""The guesses IPOPT starts from: an unreefed opening's (:func:`initial_guess`), t_f from Eq 27 and
RK4 marches in one Function of p; a chained opening's (:func:`marched_guess`), every stage marched
by CVODES, its fill time by secant steps on its continuity equation, and the open phase after it
(:func:`opened_guess` where the report's opening is solved already).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from casadi_shock.errors import ProblemError, SolverError
from casadi_shock.memo import built, per_thread
from casadi_shock.numerics.collocation import speed_scale_of, state_scale
from casadi_shock.numerics.compiled import compiled
from casadi_shock.numerics.cvodes import march_segment
from casadi_shock.numerics.interpolation import evaluate
from casadi_shock.numerics.parametric import split
from casadi_shock.numerics.transcription import Transcription
from casadi_shock.physics import equations
from casadi_shock.physics.parameters import SCALARS, Parameters
from casadi_shock.physics.stages import segment_span, stage_geometry

#: Secant steps on log Q(1) against log t_f after the coarse one, each on a march of
#: SECANT_MARCH RK4 steps per interval.
SECANT_STEPS = 3
SECANT_MARCH = 3


@built(16)
def initial_guess(tr: Transcription) -> ca.Function:
    """p -> w_0: t_f from Eq 27, and the states marched through the grid by RK4.

    Eq 27 at v = v_s first, then secant steps on log Q(1) against log t_f over RK4 marches (the
    docs' numerics page gives the steps); a rescaled march that breaks down (not finite, or Q(1) not
    positive) is pulled back in log t_f, and a secant step that is not sane keeps the t_f before it.
    Compiled where the cache holds it (then nothing is built here).
    """
    return compiled("guess", lambda: _guess(tr), *tr.identity, SECANT_STEPS, SECANT_MARCH)


def _guess(tr: Transcription) -> ca.Function:
    P, p = tr.symbols.P, tr.symbols.p
    second = tr.layouts[1]
    basis = tr.basis
    T_start, T_end = second.phase.span(p)
    intervals = range(second.intervals)
    position, step = second.ruler(T_start, T_end)
    nodes = [position(k, tau) for k in intervals for tau in basis.tau[1:]]
    weights = [step(k) * weight for k in intervals for weight in basis.weights[1:]]
    tf0 = equations.volume_to_fill(P) / equations.continuity_quadrature(P, nodes, weights, P.velocity)
    _, Q0 = _march(tr, P, p, tf0, np.array([0.0, 1.0]))
    # The first usable of tf0 / Q0, tf0 / Q0^(1/2) and tf0 / Q0^(1/4) (none: tf0 itself).
    tf1, Q1 = tf0, np.nan
    for pull in (0.25, 0.5, 1.0):
        candidate = tf0 / Q0**pull
        _, Q_candidate = _march(tr, P, p, candidate, np.array([0.0, 1.0]))
        usable = ca.logic_and(Q_candidate > 0, Q_candidate < 1e6)  # false for NaN too
        tf1 = ca.if_else(usable, candidate, tf1)
        Q1 = ca.if_else(usable, Q_candidate, Q1)
    slope = (ca.log(Q1) - ca.log(Q0)) / (ca.log(tf1) - ca.log(tf0))
    tf2 = tf1 * ca.exp(-ca.log(Q1) / slope)
    sane = ca.logic_and(ca.logic_and(slope > 0, tf2 > 0), tf2 < 1e6 * tf0)  # false for NaN too
    tf2 = ca.if_else(sane, tf2, ca.if_else(Q1 > 0, tf1, tf0))
    tf_before, Q_before = tf1, Q1
    for _ in range(SECANT_STEPS):
        _, Q2 = _march(tr, P, p, tf2, np.linspace(0.0, 1.0, SECANT_MARCH + 1))
        slope = (ca.log(Q2) - ca.log(Q_before)) / (ca.log(tf2) - ca.log(tf_before))
        tf3 = tf2 * ca.exp(-ca.log(Q2) / slope)
        near = ca.logic_and(tf3 > tf2 / 2, tf3 < 2 * tf2)  # false for NaN too
        sane = ca.logic_and(ca.logic_and(slope > 0, near), ca.logic_and(Q2 > 0, Q2 < 1e6))
        tf_before, Q_before, tf2 = tf2, Q2, ca.if_else(sane, tf3, tf2)
    w2, _ = _march(tr, P, p, tf2, np.append(basis.tau, 1.0))
    return ca.Function("guess", [p], [ca.vertcat(tf2, *w2)])


@built(16)
def guess_at(tr: Transcription) -> ca.Function:
    """(p, t_f) -> w_0: the states marched by RK4 through the grid at a given t_f."""
    P, p = tr.symbols.P, tr.symbols.p
    tf = ca.SX.sym("t_f")
    w, _ = _march(tr, P, p, tf, np.append(tr.basis.tau, 1.0))
    return ca.Function("guess_at", [p, tf], [ca.vertcat(tf, *w)])


def from_solution(tr: Transcription, previous: Transcription, w: np.ndarray, p: np.ndarray) -> np.ndarray:
    """A warm start for ``tr`` from a solution ``w`` of another transcription of the same case: its
    t_f, and its polynomials at ``tr``'s nodes."""
    parts = [w[:1]]
    scale = speed_scale_of(p)
    for phase, layout in enumerate(tr.layouts):
        T_start, T_end = (float(v) for v in layout.phase.span(p))
        found = evaluate(previous, w, p, T_start + (T_end - T_start) * tr.node_positions(phase))
        states = [found["x"][0] / scale, found["x"][1], found["filled_share"]][: layout.phase.n_states]
        parts.append(np.column_stack(states).ravel())
    return np.concatenate(parts)


def _march(
    tr: Transcription, P: Parameters, p: ca.SX, tf: ca.SX, stops: np.ndarray
) -> tuple[list[ca.SX], ca.SX]:
    """RK4 through each interval from stop to stop (local positions ending with 1): the scaled
    states at every stop but each interval's last, then the phase's end (the layout's order when
    ``stops`` are the collocation points), and Q(1)."""
    x = ca.vertcat(P.velocity, P.angle)
    out = []
    for layout in tr.layouts:
        phase = layout.phase
        if phase.n_states == 3:
            x = ca.vertcat(x[0], x[1], 0)
        scale = state_scale(P, phase)
        T_start, T_end = phase.span(p)
        position, step = layout.ruler(T_start, T_end)
        constants, reduced = split(phase.rates)
        q = constants(p)
        for k in range(layout.intervals):
            h = step(k)
            for j in range(len(stops) - 1):
                out.append(x / scale)
                T = position(k, stops[j])
                x = _rk4_step(reduced)(T, x, h * (stops[j + 1] - stops[j]), tf, q)
        out.append(x / scale)
    return out, x[2]


@built(64)
def _rk4_step(rates: ca.Function) -> ca.Function:
    """(T, x, h, t_f, p) -> x one RK4 step of h later: one Function that each call inlines, far
    cheaper to build than the step written out at every call."""
    T, h, tf = ca.SX.sym("T"), ca.SX.sym("h"), ca.SX.sym("t_f")
    x, p = ca.SX.sym("x", rates.size1_in(1)), ca.SX.sym("p", rates.size1_in(3))
    k1 = rates(T, x, tf, p)
    k2 = rates(T + h / 2, x + h / 2 * k1, tf, p)
    k3 = rates(T + h / 2, x + h / 2 * k2, tf, p)
    k4 = rates(T + h, x + h * k3, tf, p)
    return ca.Function("rk4_step", [T, x, h, tf, p], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])


#: Secant steps of the guess on each stage's continuity equation, and the share of Q(1) - 1 at
#: which it stops.
GUESS_STEPS = 8
GUESS_TOLERANCE = 1e-4

#: CVODES' tolerance for the guess (IPOPT takes it from there); the verification's is 1e-10.
GUESS_CVODES_TOLERANCE = 1e-7


#: Points of the grid on which each reefed stage's kink is bracketed before Newton's steps.
KINK_GRID = 201


def _kinks(tr: Transcription, p: np.ndarray) -> list[float]:
    """T_r of each reefed stage: where Eq 18's skirt along a_i meets the line's circle.

    The skirt meets its line once (``check_stages``): the gap's first sign change on a grid
    brackets T_r, CasADi's Newton refines it, scipy's brentq where Newton leaves the bracket
    (imported only then: slow to import)."""
    geometry = stage_geometry(tr.structure)
    out = []
    for stage in range(tr.structure.n_lines):
        low = float(p[SCALARS.index("drag_only_until")]) if stage == 0 else 0.0
        if tr.structure.taut_from_start(stage):
            out.append(low)
            continue
        T = np.linspace(low, 1.0, KINK_GRID)
        gap = np.asarray(geometry(ca.DM(T).T, p))[2 * stage]
        changes = np.flatnonzero(np.sign(gap[:-1]) * np.sign(gap[1:]) <= 0)
        if not changes.size:  # the checks refuse such a case; the guess's own words, should one pass
            raise SolverError(f"the reefed guess: the skirt of stage {stage + 1} never meets its line")
        j = int(changes[0])
        a, b = T[j], T[j + 1]
        start = a if gap[j] == 0 else a - gap[j] * (b - a) / (gap[j + 1] - gap[j])
        found = float(_kink_newton(tr.structure, stage)(start, p))
        left = abs(float(geometry(found, p)[2 * stage]))
        if not (a <= found <= b and left <= KINK_GAP * (1 + abs(gap[j]))):
            from scipy.optimize import brentq

            found = brentq(lambda T_r: float(geometry(T_r, p)[2 * stage]), a, b, xtol=1e-14)
        out.append(found)
    return out


#: The largest gap (in the diameters' unit, relative to the bracket's) a kink may leave.
KINK_GAP = 1e-10


@per_thread(32)
def _kink_newton(structure, stage: int) -> ca.Function:
    """(T_start, p) -> T_r: CasADi's Newton on the gap of :func:`_kinks`, to rounding."""
    geometry = stage_geometry(structure)
    T, p = ca.SX.sym("T"), ca.SX.sym("p", geometry.size1_in(1))
    problem = {"x": T, "p": p, "g": geometry(T, p)[2 * stage]}
    options = {"abstol": 0.0, "abstolStep": 1e-15, "max_iter": 50, "error_on_fail": False}
    return ca.rootfinder("kink", "newton", problem, options)


def _fluxes(tr: Transcription, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per stage: the continuity integral at unit speed (through the skirt) and the volume to fill."""
    structure = tr.structure
    T = np.linspace(0.0, 1.0, 801)
    values = np.asarray(stage_geometry(structure)(ca.DM(T).T, p))
    lines = structure.n_lines
    stages = values[2 * lines :].reshape(lines + 1, 5, -1)
    flux, to_fill = [], []
    for stage in range(lines + 1):
        _, inflow, inlet_area, volume, start = stages[stage]
        if stage < lines:
            d_r = p[structure.line_index(stage, "line_length")] / np.pi
            d = values[2 * stage] + d_r
            inlet_area = np.pi * np.minimum(d, d_r) ** 2 / 4
        inside = T >= start[0]
        flux.append(np.trapezoid((inlet_area * inflow)[inside], T[inside]))
        to_fill.append(volume[0])
    return np.array(flux), np.array(to_fill)


def marched_guess(
    tr: Transcription, p: np.ndarray, fill: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The decision vector marched stage after stage, and the fill times it was marched at.

    Each stage's t_f starts from its continuity equation at its first speed (or from ``fill``);
    secant steps on log Q(1) against log t_f bring Q(1) to 1 within GUESS_TOLERANCE."""
    structure = tr.structure
    speed = speed_scale_of(p)  # the states' scale
    kinks = _kinks(tr, p)
    flux, to_fill = _fluxes(tr, p)
    w = np.zeros(tr.n_variables)
    w[tr.n_stages : tr.n_stages + structure.n_lines] = kinks
    state = np.array([p[SCALARS.index("velocity")], p[SCALARS.index("angle")]])
    origin = 0.0
    fills = []
    for stage in range(tr.n_stages):
        indices = [
            i for i, s in enumerate(tr.segments) if s.stage == stage and s.kind not in ("hold", "open")
        ]
        tf = fill[stage] if fill is not None else to_fill[stage] / (state[0] * flux[stage])
        history = []
        for _ in range(GUESS_STEPS):
            blocks, end = _march_stage(tr, indices, state, tf, kinks, p)
            Q = end[2]
            history.append((tf, Q))
            if fill is not None or abs(Q - 1) < GUESS_TOLERANCE or not np.isfinite(Q) or Q <= 0:
                break
            if len(history) == 1:
                tf = tf / Q
            else:
                (t0, q0), (t1, q1) = history[-2:]
                slope = (np.log(q1) - np.log(q0)) / (np.log(t1) - np.log(t0))
                tf = t1 * np.exp(-np.log(q1) / slope) if slope > 0 else t1 / q1
        if not np.isfinite(tf) or tf <= 0:
            raise SolverError(f"the reefed guess: no fill time found for stage {stage + 1}")
        fills.append(tf)
        w[stage] = tf
        for index, block in blocks.items():
            _place(tr, w, index, block, speed)
        state = end[:2]
        if stage < structure.n_lines:
            hold = next(i for i, s in enumerate(tr.segments) if s.kind == "hold" and s.stage == stage)
            cutter = p[structure.line_index(stage, "cutter_time")]
            length = cutter - (origin + tf)
            if length < 0:
                raise ProblemError(
                    f"reefing.{stage + 1}.cutter_time: the cutters fire at {cutter:.4g} s, before the"
                    f" reefed inflation ends at about {origin + tf:.4g} s"
                )
            block = _march_nodes(tr, hold, state, [0.0, 1.0, length], p)
            _place(tr, w, hold, block, speed)
            state = block[:, -1]
            origin = cutter
    if structure.after:
        _march_open(tr, w, state, origin + fills[-1], p)
    return w, np.array(fills)


def opened_guess(tr: Transcription, p: np.ndarray, w_opening: np.ndarray) -> np.ndarray:
    """A guess for an unreefed opening run on past full inflation: the report's opening solved on
    the same mesh (``w_opening``), then the open phase marched from its end."""
    w = np.zeros(tr.n_variables)
    w[: len(w_opening)] = w_opening
    end = tr.layouts[tr.last_inflation].final(w_opening)[:2] * np.array([speed_scale_of(p), 1.0])
    _march_open(tr, w, end, float(w_opening[0]), p)
    return w


def _march_open(tr: Transcription, w: np.ndarray, state: np.ndarray, start: float, p: np.ndarray) -> None:
    """March the open phase from the last inflation's end (``state`` at ``start`` s) into w."""
    until = float(p[tr.structure.until_index])  # before ``start``: refused once solved
    index = len(tr.segments) - 1
    block = _march_nodes(tr, index, np.asarray(state, dtype=float)[:2], [0.0, 1.0, until - start], p)
    _place(tr, w, index, block, speed_scale_of(p))


def _march_stage(tr, indices, state, tf, kinks, p):
    """March a stage's inflation segments at t_f: their node states, and the state at its end."""
    blocks = {}
    T_0 = p[SCALARS.index("drag_only_until")]
    current = np.asarray(state, dtype=float)
    for index in indices:
        segment = tr.segments[index]
        bounds = segment_span(segment, T_0, kinks)
        if segment.fills:
            Q = current[2] if segment.kind == "taut" else 0.0
            current = np.array([current[0], current[1], Q])
        block = _march_nodes(tr, index, current[: segment.n_states], [*bounds, tf], p)
        blocks[index] = block
        current = block[:, -1]
    return blocks, current


def _march_nodes(tr, index, start, bounds, p) -> np.ndarray:
    grid = tuple(float(s) for s in tr.node_positions(index)[1:])
    try:
        found = march_segment(tr.segments[index], start, bounds, p, grid, GUESS_CVODES_TOLERANCE)
    except SolverError as error:
        raise SolverError(f"the reefed guess: {error}") from None
    return np.column_stack([np.asarray(start, dtype=float), found])


def _place(tr, w, index, block, scale) -> None:
    layout = tr.layouts[index]
    scaled = block.copy()
    scaled[0] /= scale
    w[layout.offset : layout.offset + layout.size] = scaled.T.ravel()
