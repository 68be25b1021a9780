"""The guess of a staged solve: every stage marched by CVODES, its fill time found to a few
digits by secant steps on its continuity equation (IPOPT takes it from there)."""

from __future__ import annotations

import casadi as ca
import numpy as np

from casadi_shock.errors import ProblemError, SolverError
from casadi_shock.numerics.collocation import speed_scale_of
from casadi_shock.numerics.per_thread import per_thread
from casadi_shock.numerics.transcription import Transcription
from casadi_shock.physics.parameters import SCALARS
from casadi_shock.physics.stages import segment_span, stage_geometry
from casadi_shock.solver.verification import march_segment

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

    The problem's checks hold that the skirt meets its line once (``check_stages``), so the
    first sign change of the gap on a grid brackets T_r, and CasADi's Newton takes it from
    there to rounding. Where Newton's root leaves the bracket, scipy's brentq solves on it (not
    imported otherwise: scipy.optimize alone took 0.6 to 0.9 s of a cold reefed command)."""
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
            raise SolverError(f"staged guess: the skirt of stage {stage + 1} never meets its line")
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


@per_thread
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


def staged_guess(
    tr: Transcription, p: np.ndarray, fill: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The decision vector marched stage after stage, and the fill times it was marched at.

    Each inflation stage's t_f starts from its continuity equation with v held at the stage's
    first speed (or from ``fill``), and secant steps on log Q(1) against log t_f bring Q(1) to 1
    within GUESS_TOLERANCE."""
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
        indices = [i for i, s in enumerate(tr.segments) if s.stage == stage and s.kind != "hold"]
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
            raise SolverError(f"staged guess: no fill time found for stage {stage + 1}")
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
    return w, np.array(fills)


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
        raise SolverError(f"staged guess: {error}") from None
    return np.column_stack([np.asarray(start, dtype=float), found])


def _place(tr, w, index, block, scale) -> None:
    layout = tr.layouts[index]
    scaled = block.copy()
    scaled[0] /= scale
    w[layout.offset : layout.offset + layout.size] = scaled.T.ravel()
