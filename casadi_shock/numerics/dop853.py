"""A phase marched in equal steps of scipy's DOP853 tableau (order 8), as a CasADi expression:
the verification's independent re-integration (:mod:`casadi_shock.solver.verification`)."""

from __future__ import annotations

import functools
import importlib.util
from pathlib import Path

import casadi as ca
import numpy as np

from casadi_shock.memo import built
from casadi_shock.physics.phases import Phase


def expanded(function: ca.Function, merged: bool) -> ca.Function:
    """A march's Function as one SX graph; ``merged``: with its common subexpressions merged
    across steps (slower to build, faster to evaluate: for a batch)."""
    return function.expand(function.name(), {"cse": True} if merged else {})


def trail(phase: Phase, x: ca.MX, steps: int, tf: ca.MX, p: ca.MX) -> ca.MX:
    """The columns [x; T] of a phase marched from ``x`` in ``steps`` equal DOP853 steps, at its start
    and after each step: one step's Function accumulated, for the caller to expand (:func:`expanded`)."""
    T_start, T_end = phase.span(p)
    start = ca.vertcat(x, T_start)
    return ca.horzcat(start, dop853_step(phase).mapaccum(steps)(start, (T_end - T_start) / steps, tf, p))


@built(64)
def dop853_step(phase: Phase) -> ca.Function:
    """([x; T], h, t_f, p) -> [x; T] one DOP853 step of h later."""
    A, B, C = tableau()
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


@functools.lru_cache(maxsize=1)
def tableau() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """DOP853's A, B and C as scipy's ``DOP853`` takes them, from its coefficients' module read by
    path (importing scipy.integrate imports much of scipy); else from ``DOP853`` itself (a test
    checks both agree)."""
    try:
        scipy = importlib.util.find_spec("scipy")
        path = Path(scipy.origin).parent / "integrate" / "_ivp" / "dop853_coefficients.py"
        spec = importlib.util.spec_from_file_location("_casadi_shock_dop853_coefficients", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        n = module.N_STAGES
        A, B, C = (np.asarray(v, dtype=float) for v in (module.A[:n, :n], module.B, module.C[:n]))
        if A.shape == (n, n) and B.shape == (n,) and C.shape == (n,):
            return A, B, C
    except (AttributeError, ImportError, OSError, TypeError, ValueError):
        pass
    from scipy.integrate import DOP853

    return DOP853.A, DOP853.B, DOP853.C
