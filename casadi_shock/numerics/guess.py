"""The initial guess of a transcription: t_f from Eq 27, and the states marched by RK4."""

from __future__ import annotations

import casadi as ca
import numpy as np

from casadi_shock.memo import built
from casadi_shock.numerics.collocation import speed_scale_of, state_scale
from casadi_shock.numerics.compiled import compiled
from casadi_shock.numerics.interpolation import evaluate
from casadi_shock.numerics.parametric import split
from casadi_shock.numerics.transcription import Transcription
from casadi_shock.physics import equations
from casadi_shock.physics.parameters import Parameters

#: Secant steps on log Q(1) against log t_f after the coarse one, each on a march of
#: SECANT_MARCH RK4 steps per interval.
SECANT_STEPS = 3
SECANT_MARCH = 3


@built(16)
def initial_guess(tr: Transcription) -> ca.Function:
    """p -> w_0: t_f from Eq 27, and the states marched through the grid by RK4.

    With v held at v_s, Eq 27 gives t_f in closed form (by the collocation's own quadrature).
    Coarse marches (one RK4 step per interval) then say how much of Eq 27's volume comes in at
    that t_f and at a rescaled one, and one secant step on log Q(1) against log t_f aims at
    Q(1) = 1. Where the speed falls so much that the rescaled march breaks down (not finite, or
    Q(1) not positive), the rescaling is halved in log t_f, once and again. SECANT_STEPS more
    secant steps on finer marches (SECANT_MARCH RK4 steps per interval) take t_f to within
    about 1e-5 of the collocation's (a step that is not sane keeps the t_f before it), and the
    states are marched point by point at that t_f: IPOPT then needs one iteration where it
    needed two or three (the report's cases; the t_f of the coarse secant step was 0.5% to 15%
    off). Compiled where the cache holds it (then nothing is built here).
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
    """A start for ``tr`` from a solution ``w`` of another transcription of the same case: its
    t_f, and its polynomials evaluated at ``tr``'s nodes (a warm start for a refined mesh)."""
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
    """RK4 through each interval from stop to stop (local positions ending with 1).

    Returns the scaled states at every stop but the last of each interval, then the
    phase's end (the layout order when ``stops`` are the collocation points), and Q(1).
    """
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
    """(T, x, h, t_f, p) -> x one RK4 step of h later: one Function, inlined by each call in a
    single step (writing the step's operations out in Python at every call took most of the
    guess's build)."""
    T, h, tf = ca.SX.sym("T"), ca.SX.sym("h"), ca.SX.sym("t_f")
    x, p = ca.SX.sym("x", rates.size1_in(1)), ca.SX.sym("p", rates.size1_in(3))
    k1 = rates(T, x, tf, p)
    k2 = rates(T + h / 2, x + h / 2 * k1, tf, p)
    k3 = rates(T + h / 2, x + h / 2 * k2, tf, p)
    k4 = rates(T + h, x + h * k3, tf, p)
    return ca.Function("rk4_step", [T, x, h, tf, p], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
