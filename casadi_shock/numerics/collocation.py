"""The collocation equations of one segment, and the scale its states are solved in."""

from __future__ import annotations

import casadi as ca
import numpy as np

from casadi_shock.numerics.basis import Basis
from casadi_shock.numerics.mesh import PhaseLayout
from casadi_shock.physics.parameters import SCALARS, Parameters
from casadi_shock.physics.phases import Phase


def speed_scale(P: Parameters) -> ca.SX:
    """The velocity state's scale max(v_s, sqrt(g D_o)) (why: the docs' numerics page), written
    sqrt(max(v_s^2, g D_o)): finite derivatives at g = 0, and v_s to the last bit where it is larger."""
    return ca.sqrt(ca.fmax(P.velocity * P.velocity, P.gravity * P.diameter))


#: Where v_s, g and D_o lie in the parameter vector.
_SPEED_INPUTS = tuple(SCALARS.index(name) for name in ("velocity", "gravity", "diameter"))


def speed_scale_of(p: np.ndarray) -> np.ndarray:
    """:func:`speed_scale` of a numeric parameter vector (or of each column of a matrix of them)."""
    velocity, gravity, diameter = _SPEED_INPUTS
    v = p[velocity]
    return np.sqrt(np.maximum(v * v, p[gravity] * p[diameter]))


def speed_scale_gradient(p: np.ndarray) -> np.ndarray:
    """d speed_scale / dp of a numeric parameter vector."""
    v, g, D = (float(p[SCALARS.index(name)]) for name in ("velocity", "gravity", "diameter"))
    out = np.zeros(len(p))
    if v * v >= g * D:
        out[SCALARS.index("velocity")] = 1.0
    else:
        scale = float(speed_scale_of(p))
        out[SCALARS.index("gravity")] = D / (2 * scale)
        out[SCALARS.index("diameter")] = g / (2 * scale)
    return out


def state_scale(P: Parameters, phase: Phase) -> ca.SX:
    """States are solved for as (v / speed_scale, theta[, Q])."""
    return ca.vertcat(speed_scale(P), *([1] * (phase.n_states - 1)))


def collocation_equations(
    basis: Basis,
    layout: PhaseLayout,
    w: ca.SX,
    start: ca.SX,
    ruler: tuple,
    rates,
    scale: ca.SX,
) -> tuple[ca.SX, ca.SX]:
    """The collocation equations of one phase laid out in w: first state ``start``, each interval's
    polynomial meeting ``rates(T, x)`` (dx/dT) at its collocation points, intervals joined end to
    start; states scaled by ``scale``, ``ruler`` the layout's (position, step). Returns the final
    (scaled) state and the equations."""
    nx = layout.phase.n_states
    d = len(basis.tau) - 1
    position, step = ruler
    g = []
    nodes = ca.reshape(
        w[layout.offset : layout.offset + layout.intervals * (d + 1) * nx],
        nx,
        layout.intervals * (d + 1),
    )
    final = w[layout.final_index : layout.offset + layout.size]
    g.append(nodes[:, 0] - start)
    for k in range(layout.intervals):
        Z = [nodes[:, k * (d + 1) + j] for j in range(d + 1)]
        following = final if k == layout.intervals - 1 else nodes[:, (k + 1) * (d + 1)]
        g += interval_equations(basis, Z, following, lambda tau, k=k: position(k, tau), step(k), rates, scale)
    return final, ca.vertcat(*g)


def interval_equations(basis: Basis, Z: list, following, position, h, rates, scale) -> list:
    """One interval's collocation equations: its polynomial through the scaled states ``Z`` (one
    per point) meeting ``rates(T, x)`` (dx/dT) at its collocation points, T = ``position(tau)``
    and ``h`` its width in T, then its end against the ``following`` interval's start."""
    d = len(basis.tau) - 1
    g = []
    for r in range(1, d + 1):
        slope = sum(basis.derivative[j, r] * Z[j] for j in range(d + 1))
        T = position(basis.tau[r])
        g.append(slope - h * rates(T, Z[r] * scale) / scale)
    end = sum(basis.end[j] * Z[j] for j in range(d + 1))
    g.append(following - end)
    return g
