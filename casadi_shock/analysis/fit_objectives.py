"""The pieces of a fit's IPOPT problem: the misfit of the calculated force to the trace, the
first stage's smooth guide, the constraints on the area, and the assignment of the trace's
samples to collocation intervals."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from casadi_shock.errors import ProblemError
from casadi_shock.numerics.interpolation import interpolants, locate, sample_positions
from casadi_shock.numerics.transcription import Transcription
from casadi_shock.physics import equations
from casadi_shock.physics.parameters import Parameters
from casadi_shock.problem.measurements import Trace

#: The first stage's samples per collocation interval.
GUIDE_SAMPLES = 8
#: Points on [T_0, 1] at which the fitted area must stay positive (and below a bound).
AREA_CHECKS = 61
SMALLEST_AREA = 1e-4


def curvature(area: ca.SX, T0: float) -> ca.SX:
    """The integral of a''(T)^2 over [T_0, 1], by Gauss-Legendre quadrature."""
    if area.shape[0] <= 2:
        return ca.SX(0)
    second = ca.vertcat(*[(j + 2) * (j + 1) * area[j + 2] for j in range(area.shape[0] - 2)])
    points, weights = np.polynomial.legendre.leggauss(20)
    T = T0 + (1 - T0) * (points + 1) / 2
    return sum(wt * (1 - T0) / 2 * equations.polynomial(second, t) ** 2 for t, wt in zip(T, weights))


def constraints(
    tr: Transcription,
    w: ca.SX,
    p: ca.SX,
    P: Parameters,
    area_fitted: bool,
    steady_end: bool,
    max_area: float | None,
) -> tuple[ca.SX, np.ndarray, np.ndarray]:
    """The collocation equations with Eq 27; for a fitted area, a(1) = k and its bounds."""
    g = [tr.residuals(w, p)]
    lbg, ubg = [np.zeros(tr.n_variables)], [np.zeros(tr.n_variables)]
    if area_fitted:
        if steady_end:
            g.append(equations.area_ratio(P, 1.0) - P.steady_area_ratio)
            lbg.append([0.0])
            ubg.append([0.0])
        checks = np.linspace(P.drag_only_until, 1, AREA_CHECKS)
        g.append(ca.vertcat(*[equations.area_ratio(P, t) for t in checks]))
        lbg.append(np.full(AREA_CHECKS, SMALLEST_AREA))
        ubg.append(np.full(AREA_CHECKS, np.inf if max_area is None else max_area))
    return ca.vertcat(*g), np.concatenate(lbg), np.concatenate(ubg)


def chebyshev(degree: int) -> np.ndarray:
    """degree + 1 Chebyshev-Lobatto points of [0, 1]."""
    return (1 - np.cos(np.pi * np.arange(degree + 1) / degree)) / 2


def pad(c, n: int):
    return ca.vertcat(c, ca.DM.zeros(n - c.shape[0]))


def guide(
    tr: Transcription, w: ca.SX, p: ca.SX, coarse: tuple[np.ndarray, np.ndarray], T0: float, window: float
) -> ca.SX:
    """Mean square of (calculated - spline of the trace at t_f T) / max|trace| on the history grid."""
    times, forces = coarse
    spline = ca.interpolant("trace", "bspline", [times], forces)
    scale = float(np.max(np.abs(forces)))
    total, count = 0, 0
    for phase, layout in enumerate(tr.layouts):
        for k, s in zip(*sample_positions(tr, phase, GUIDE_SAMPLES)):
            Z = ca.reshape(w[layout.block(int(k))], layout.phase.n_states, layout.n_points)
            T, _, outputs = interpolants(tr)[phase](s, Z, k, w[0], p)
            if abs(float(ca.evalf(T)) - T0) < window:
                continue
            total += ((outputs[0] - spline(w[0] * T)) / scale) ** 2
            count += 1
    return total / count


def binned(trace: Trace, most: int) -> tuple[np.ndarray, np.ndarray]:
    """The trace, averaged over runs of consecutive samples where it has more than ``most``."""
    group = math.ceil(len(trace.time) / most)
    usable = len(trace.time) // group * group
    if group == 1:
        return trace.time, trace.force
    shape = (-1, group)
    return trace.time[:usable].reshape(shape).mean(axis=1), trace.force[:usable].reshape(shape).mean(axis=1)


def assign(
    tr: Transcription, params: Parameters, times: np.ndarray, filling_time: float, window: float
) -> np.ndarray:
    """Each sample's phase and interval at this t_f (-1: outside the opening or near T_0)."""
    T0 = params.drag_only_until
    T = times / filling_time
    out = np.full((len(times), 2), -1)
    for phase, (inside, k, _) in enumerate(locate(tr, params.vector(tr.n_coefficients), np.minimum(T, 1.0))):
        chosen = np.flatnonzero(inside)
        out[chosen, 0] = phase
        out[chosen, 1] = k
    out[(T > 1) | (np.abs(T - T0) < window)] = -1
    return out


def excursion(
    tr: Transcription, spans: list, times: np.ndarray, filling_time: float, assignment: np.ndarray
) -> float:
    """How far (in intervals) any sample now lies outside the interval it was assigned to."""
    worst = 0.0
    for (phase, k), time in zip(assignment, times):
        if phase < 0:
            continue
        start, end = spans[phase]
        s = tr.layouts[phase].local(time / filling_time, start, end, k)
        worst = max(worst, -s, s - 1)
    return worst


def misfit(
    tr: Transcription,
    w: ca.SX,
    p: ca.SX,
    spans: list,
    times: np.ndarray,
    forces: np.ndarray,
    assignment: np.ndarray,
) -> ca.SX:
    """Mean square of (calculated - measured) / max|measured| over the assigned samples.

    A sample is evaluated on the polynomial of the interval it was assigned to at the last t_f;
    as t_f moves in between it may lie a little outside it, where the polynomial extends smoothly.
    """
    scale = float(np.max(np.abs(forces)))
    total, count = 0, 0
    for (phase, k), time, force in zip(assignment, times, forces):
        if phase < 0:
            continue
        layout = tr.layouts[phase]
        start, end = spans[phase]
        s = layout.local(time / w[0], start, end, k)
        block = w[layout.block(int(k))]
        Z = ca.reshape(block, layout.phase.n_states, layout.n_points)
        _, _, outputs = interpolants(tr)[phase](s, Z, k, w[0], p)
        total += ((outputs[0] - force) / scale) ** 2
        count += 1
    if count == 0:
        raise ProblemError("trace: no samples within the opening")
    return total / count
