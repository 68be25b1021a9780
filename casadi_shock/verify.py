"""Independent check of a collocation solution: re-integrate the motion with CVODES.

At the filling time that IPOPT found, the two phases are integrated by CasADi's CVODES (an
adaptive BDF/Adams integrator, nothing shared with the collocation but the model's rates). The
Eq 27 residual Q(1) - 1 and the velocity at T = 1 then say whether the discretised answer is the
true one (as dymos' ``simulate()`` does for its solutions).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from casadi_shock import dynamics
from casadi_shock.parameters import SCALARS, Parameters

#: A solution whose Eq 27 residual or velocity mismatch exceeds this is not returned.
TOLERANCE = 1e-6


@dataclass(frozen=True)
class Verification:
    """What the independent integration found at the solver's t_f.

    Attributes
    ----------
    continuity_residual
        Q(1) - 1: Eq 27's imbalance as a share of V_max - V(T_0).
    velocity_error
        |v(1) of CVODES - v(1) of the collocation| / v_s.
    final_velocity
        v(1) by CVODES.
    """

    continuity_residual: float
    velocity_error: float
    final_velocity: float

    @property
    def passed(self) -> bool:
        return abs(self.continuity_residual) <= TOLERANCE and self.velocity_error <= TOLERANCE


@functools.lru_cache(maxsize=32)
def integrators(n_coefficients: int, grid: tuple[float, ...] = (1.0,)) -> tuple[ca.Function, ca.Function]:
    """One CVODES integrator per phase over its span, time scaled to s in [0, 1].

    The drag-only phase reports its end; the inflation phase reports every s of ``grid``.
    """
    out = []
    for phase, outputs in zip(dynamics.phases(n_coefficients), ((1.0,), grid)):
        _, p = Parameters.symbolic(n_coefficients)
        s = ca.SX.sym("s")
        tf = ca.SX.sym("t_f")
        x = ca.SX.sym("x", phase.n_states)
        T_start, T_end = phase.span(p)
        T = T_start + (T_end - T_start) * s
        ode = (T_end - T_start) * phase.rates(T, x, tf, p)
        dae = {"t": s, "x": x, "p": ca.vertcat(tf, p), "ode": ode}
        # Adams: the motion is not stiff; it is about twice as fast as BDF here and as accurate.
        options = {
            "abstol": 1e-10,
            "reltol": 1e-10,
            "max_num_steps": 100000,
            "linear_multistep_method": "adams",
        }
        out.append(ca.integrator(f"cvodes_{phase.name}", "cvodes", dae, 0.0, list(outputs), options))
    return out[0], out[1]


def integrate(
    p: np.ndarray, n_coefficients: int, filling_time: float, grid: tuple[float, ...] = (1.0,)
) -> np.ndarray:
    """The motion at ``filling_time`` by CVODES: the inflation phase's states at ``grid``.

    ``grid`` holds positions s in (0, 1] of the inflation phase, T = T_0 + (1 - T_0) s; the
    result has one column (v, theta, Q) per position. ``p`` is the parameter vector of
    :meth:`Parameters.vector` with ``n_coefficients`` terms.
    """
    drag_only, inflation = integrators(n_coefficients, tuple(grid))
    params = np.concatenate([[filling_time], p])
    start = [p[SCALARS.index("velocity")], p[SCALARS.index("angle")]]
    end_drag = np.asarray(drag_only(x0=start, p=params)["xf"]).ravel()
    return np.asarray(inflation(x0=[end_drag[0], end_drag[1], 0.0], p=params)["xf"])


def verify(p: np.ndarray, n_coefficients: int, filling_time: float, final_velocity: float) -> Verification:
    """Integrate both phases at ``filling_time`` and compare with the collocation's v(1).

    ``p`` is the parameter vector of :meth:`Parameters.vector` with ``n_coefficients`` terms.
    """
    end = integrate(p, n_coefficients, filling_time)[:, -1]
    velocity = p[SCALARS.index("velocity")]
    return Verification(
        continuity_residual=float(end[2] - 1.0),
        velocity_error=float(abs(end[0] - final_velocity) / velocity),
        final_velocity=float(end[0]),
    )
