"""A phase marched in equal steps of scipy's DOP853 tableau (order 8), as a CasADi expression:
the verification's independent re-integration (:mod:`casadi_shock.solver.verification`)."""

from __future__ import annotations

import functools

import casadi as ca

from casadi_shock.physics.phases import Phase


def expanded(function: ca.Function, merged: bool) -> ca.Function:
    """A march's Function as one SX graph; ``merged``: with its common subexpressions merged
    across steps (a second or so to find, a third of the evaluation saved: for a batch)."""
    return function.expand(function.name(), {"cse": True} if merged else {})


def march(phase: Phase, x: ca.MX, steps: int, tf: ca.MX, p: ca.MX, T_end: ca.MX | None = None) -> ca.MX:
    """The state at the end of a phase (or at ``T_end`` within it) after ``steps`` equal DOP853
    steps from its start ``x``: one step's Function (its common subexpressions merged) folded
    ``steps`` times. The caller expands the result into one SX graph: built in a tenth of a
    second, where the march written out step by step took seconds to build and to simplify, and
    evaluated within 10-15% of that one's time (the same with its subexpressions merged:
    :func:`expanded`)."""
    T_start, phase_end = phase.span(p)
    h = ((phase_end if T_end is None else T_end) - T_start) / steps
    end = _dop853_step(phase).fold(steps)(ca.vertcat(x, T_start), h, tf, p)
    return end[: phase.n_states]


@functools.lru_cache(maxsize=None)
def _dop853_step(phase: Phase) -> ca.Function:
    """([x; T], h, t_f, p) -> [x; T] one DOP853 step of h later."""
    # not at import: scipy.integrate (with scipy.optimize) takes half a cold command, whose
    # marches may all come from the compiled cache
    from scipy.integrate import DOP853

    A, B, C = DOP853.A, DOP853.B, DOP853.C
    state = ca.SX.sym("state", phase.n_states + 1)
    h, tf = ca.SX.sym("h"), ca.SX.sym("t_f")
    p = ca.SX.sym("p", phase.rates.size1_in(3))
    x, T = state[: phase.n_states], state[phase.n_states]
    K = []
    for stage in range(len(C)):
        increment = sum(A[stage, j] * K[j] for j in range(stage) if A[stage, j] != 0)
        K.append(phase.rates(T + C[stage] * h, x + h * increment, tf, p))
    x = x + h * sum(B[stage] * K[stage] for stage in range(len(C)) if B[stage] != 0)
    return ca.Function("dop853_step", [state, h, tf, p], [ca.vertcat(x, T + h)], {"cse": True})
