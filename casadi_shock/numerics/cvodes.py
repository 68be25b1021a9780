"""CVODES over one segment of any opening: the independent integrator of the verification, and
the march of a reefed opening's guess."""

from __future__ import annotations

import casadi as ca
import numpy as np

from casadi_shock.errors import SolverError, reason
from casadi_shock.memo import per_thread
from casadi_shock.physics.phases import Phase

#: Adaptive Adams, the motion not being stiff; a failure is reported by the caller in one line,
#: not by CVODES' warnings.
CVODES_OPTIONS = {
    "abstol": 1e-10,
    "reltol": 1e-10,
    "max_num_steps": 100000,
    "linear_multistep_method": "adams",
    "disable_internal_warnings": True,
    "show_eval_warnings": False,
}


@per_thread(32)
def segment_integrator(phase: Phase, grid: tuple[float, ...], tolerance: float) -> ca.Function:
    """CVODES over a segment, s in [0, 1] mapped to [T_start, T_end], per thread (an integrator's
    memory is not to be shared). Parameters (T_start, T_end, scale, p); outputs at ``grid``."""
    s = ca.SX.sym("s")
    bounds = ca.SX.sym("bounds", 3)
    x = ca.SX.sym("x", phase.n_states)
    p = ca.SX.sym("p", phase.rates.size1_in(3))
    T = bounds[0] + (bounds[1] - bounds[0]) * s
    ode = (bounds[1] - bounds[0]) * phase.rates(T, x, bounds[2], p)
    dae = {"t": s, "x": x, "p": ca.vertcat(bounds, p), "ode": ode}
    options = {**CVODES_OPTIONS, "abstol": tolerance, "reltol": tolerance}
    return ca.integrator(f"cvodes_{phase.name}", "cvodes", dae, 0.0, list(grid), options)


def march_segment(
    phase: Phase,
    start: np.ndarray,
    bounds: np.ndarray,
    p: np.ndarray,
    grid: tuple[float, ...] = (1.0,),
    tolerance: float = CVODES_OPTIONS["reltol"],
) -> np.ndarray:
    """A segment's states at every share of ``grid`` of its span, columns, by CVODES from
    ``start``; ``bounds`` (T_start, T_end, scale)."""
    integrator = segment_integrator(phase, tuple(grid), tolerance)
    try:
        found = integrator(x0=start, p=np.concatenate([np.asarray(bounds, dtype=float), p]))["xf"]
    except RuntimeError as error:
        raise SolverError(f"CVODES failed in the {phase.kind} segment: {reason(error)}") from None
    return np.asarray(found)
