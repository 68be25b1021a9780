"""Independent check of a collocation solution: re-integrate the motion.

At the solved fill times the segments are integrated again by methods that share only the
model's rates with the collocation, and every stage's Eq 27 residual Q(1) - 1 and each segment's
end velocity compared. An unreefed opening: a DOP853 march in fixed steps, its error bounded by the
march of half the steps, passes what is clearly within the tolerance, and CVODES decides the rest;
a reefed opening: CVODES. The docs' verification page explains the tiers and the tolerance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from casadi_shock.memo import built
from casadi_shock.numerics.buffers import evaluate
from casadi_shock.numerics.collocation import speed_scale, speed_scale_of
from casadi_shock.numerics.compiled import compiled
from casadi_shock.numerics.cvodes import march_segment
from casadi_shock.numerics.dop853 import expanded, trail
from casadi_shock.numerics.interpolation import evaluate_times
from casadi_shock.numerics.transcription import Transcription
from casadi_shock.physics.parameters import SCALARS, Parameters, coefficients_of, tethered_of, vector_size
from casadi_shock.physics.phases import phases, phases_of
from casadi_shock.solver.options import VerificationOptions

#: The verification's default tolerance (:class:`~casadi_shock.solver.options.VerificationOptions`).
TOLERANCE = VerificationOptions().tolerance
#: Fixed steps of the explicit march, (drag-only, inflation); the error estimate halves them.
STEPS = (6, 24)
#: Added to the error estimate: under it, the two marches differ by rounding.
BOUND_FLOOR = 1e-9


@dataclass(frozen=True)
class Verification:
    """What the independent integration found at the solver's t_f.

    Attributes
    ----------
    continuity_residual
        Q(1) - 1: Eq 27's imbalance as a share of V_max - V(T_0).
    velocity_error
        |v(1) re-integrated - v(1) of the collocation| / max(v_s, sqrt(g D_o)); of a chained
        opening, the largest of every segment's end (and of each of the open phase's intervals).
    final_velocity
        v(1) re-integrated.
    verified_by
        The integrator that decided: "DOP853" (the explicit march) or "CVODES".
    tolerance
        What both must meet.
    """

    continuity_residual: float
    velocity_error: float
    final_velocity: float
    verified_by: str = "CVODES"
    tolerance: float = TOLERANCE
    #: Per inflation stage, its Q_i(1) - 1 (a reefed opening's; the largest is
    #: ``continuity_residual``); the states re-integrated at every segment's start.
    stage_residuals: tuple[float, ...] = ()
    starts: tuple[np.ndarray, ...] = ()
    #: The open phase, where its velocity mismatch alone exceeds the tolerance (it alone is refined).
    failing: tuple[int, ...] = ()
    #: An unreefed opening's explicit march, every step (:func:`explicit_check`'s output), for
    #: the check of its force maximum.
    march: np.ndarray | None = field(default=None, compare=False, repr=False)

    @property
    def passed(self) -> bool:
        return abs(self.continuity_residual) <= self.tolerance and self.velocity_error <= self.tolerance

    def describe(self) -> str:
        """The residuals in words, for a failure's message."""
        if self.stage_residuals:
            listed = ", ".join(f"{r:.2e}" for r in self.stage_residuals)
            return f"continuity residuals {listed}, velocity mismatch {self.velocity_error:.2e}"
        return f"Eq 27 residual {self.continuity_residual:.2e}, velocity mismatch {self.velocity_error:.2e}"


def integrate(p: np.ndarray, filling_time: float, grid: tuple[float, ...] = (1.0,)) -> np.ndarray:
    """The motion of an unreefed opening (``p``) at ``filling_time`` by CVODES: (v, theta, Q) at
    each position s in (0, 1] of ``grid``, T = T_0 + (1 - T_0) s, one column each."""
    return motion(p, filling_time, (1.0,), grid)[1]


def motion(
    p: np.ndarray, filling_time: float, drag_grid: tuple[float, ...], grid: tuple[float, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """The motion of an unreefed opening at ``filling_time`` by CVODES: the drag-only phase's
    states (v, theta) at the positions ``drag_grid`` in (0, 1] of its span (ending with 1), and
    the inflation phase's (v, theta, Q) at ``grid``. Raises SolverError where CVODES fails."""
    drag, inflation = phases_of(p)
    T_0 = float(p[SCALARS.index("drag_only_until")])
    start = [p[SCALARS.index("velocity")], p[SCALARS.index("angle")]]
    drag_states = march_segment(drag, start, [0.0, T_0, filling_time], p, tuple(drag_grid))
    end = drag_states[:, -1]
    states = march_segment(inflation, [end[0], end[1], 0.0], [T_0, 1.0, filling_time], p, tuple(grid))
    return drag_states, states


def verify(
    p: np.ndarray, filling_time: float, final_velocity: float, tolerance: float = TOLERANCE
) -> Verification:
    """Integrate both phases of an unreefed opening (its parameter vector ``p``) at
    ``filling_time`` and compare with the collocation's v(1)."""
    check = explicit_check(coefficients_of(p), 1, tethered_of(p))
    (explicit,) = evaluate(check, filling_time, p)  # no DMs
    return verification_from_march(p, filling_time, final_velocity, *explicit[:3], tolerance, explicit)


def verify_chain(
    tr: Transcription, p: np.ndarray, w: np.ndarray, tolerance: float = TOLERANCE
) -> Verification:
    """Integrate every segment of a solution ``w`` again at its fill times and compare each
    stage's Q_i(1) and every segment's end velocity: by :func:`verify` where unreefed, else by
    CVODES from segment to segment, the open phase's velocity at each of its intervals' middle and
    end too (its histories are what a record is compared with). Raises SolverError where CVODES fails."""
    if not tr.chained:
        return verify(p, float(w[0]), float(tr.final_velocity(w, p)), tolerance)
    timing = tr.timing_at(w, p)
    speed = speed_scale_of(p)  # the states' scale
    state = np.array([p[SCALARS.index("velocity")], p[SCALARS.index("angle")]])
    starts, residuals, worst, failing = [], [], 0.0, []
    for index, (segment, layout) in enumerate(zip(tr.segments, tr.layouts)):
        if segment.fills:
            state = np.array([state[0], state[1], state[2] if segment.kind == "taut" else 0.0])
        state = state[: segment.n_states]
        starts.append(state)
        opened = segment.kind == "open"
        shares = _checked_shares(tr, index) if opened else (1.0,)
        marched = march_segment(segment, state, timing[:3, index], p, shares)
        if opened:  # on the polynomials, at the real times of the shares
            collocated = evaluate_times(tr, w, p, timing[3, index] + timing[2, index] * np.array(shares))[
                "x"
            ][0]
        else:
            collocated = layout.final(w)[:1] * speed
        mismatch = float(np.max(np.abs(marched[0] - collocated))) / speed
        rest_passed = worst <= tolerance and all(abs(r) <= tolerance for r in residuals)  # the last segment
        if opened and rest_passed and not mismatch <= tolerance:  # NaN too
            failing.append(index)
        worst = mismatch if not np.isfinite(mismatch) else max(worst, mismatch)
        end = marched[:, -1]
        if segment.kind in ("taut", "inflation"):
            residuals.append(float(end[2] - 1))
        state = end
    largest = max(residuals, key=lambda r: abs(r) if np.isfinite(r) else np.inf)
    return Verification(
        float(largest),
        float(worst),
        float(state[0]),
        "CVODES",
        tolerance,
        tuple(residuals),
        tuple(starts),
        tuple(failing),
    )


def _checked_shares(tr: Transcription, index: int) -> tuple[float, ...]:
    """Each interval's middle and end in a segment, as shares of its span."""
    edges = tr.node_positions(index)[:: len(tr.basis.tau)]  # every interval's start, then 1
    middles = (edges[:-1] + edges[1:]) / 2
    return tuple(float(s) for s in np.column_stack([middles, edges[1:]]).ravel())


def verification_from_march(
    p: np.ndarray,
    filling_time: float,
    final_velocity: float,
    continuity: float,
    velocity: float,
    bound: float,
    tolerance: float = TOLERANCE,
    march: np.ndarray | None = None,
) -> Verification:
    """The check from the explicit march's (Q(1) - 1, v(1), error bound) where it passes with
    its bound to spare; CVODES decides the rest, failures too (the bound can understate the
    march's error far from its asymptotic regime). ``march``: the march's whole output, kept
    for the force maximum's check."""
    scale = float(speed_scale_of(p))  # v_s, or sqrt(g D_o) for a load snatched near rest
    error = abs(velocity - final_velocity) / scale
    worst = max(abs(continuity), error)
    finite = all(math.isfinite(v) for v in (continuity, velocity, final_velocity, bound))
    if finite and worst + bound <= tolerance:
        return Verification(
            float(continuity), float(error), float(velocity), "DOP853", tolerance, march=march
        )
    end = integrate(p, filling_time)[:, -1]
    return Verification(
        continuity_residual=float(end[2] - 1.0),
        velocity_error=float(abs(end[0] - final_velocity) / scale),
        final_velocity=float(end[0]),
        tolerance=tolerance,
        march=march,
    )


@built(32)
def explicit_check(
    n_coefficients: int, multiplier: int = 1, tethered: bool = False, merged: bool = False
) -> ca.Function:
    """(t_f, p) -> (Q(1) - 1, v(1), bound, the marches' steps): the DOP853 march in
    ``multiplier`` times :data:`STEPS` fixed steps.

    ``bound`` is max(|Q(1) - Q_half(1)|, |v(1) - v_half(1)| / v_s) + BOUND_FLOOR, the half march
    taking half the steps; then every step of both, as :func:`marched_states` reads them.
    Compiled where the cache holds it.
    """
    identity = (n_coefficients, multiplier, tethered, merged, STEPS, BOUND_FLOOR)
    return compiled("explicit_check", lambda: _explicit_check(*identity[:4]), *identity)


def _explicit_check(n_coefficients: int, multiplier: int, tethered: bool, merged: bool) -> ca.Function:
    p, tf = ca.MX.sym("p", vector_size(n_coefficients)), ca.MX.sym("t_f")
    ends, steps_kept = [], []
    for steps in _march_steps(multiplier):
        x = ca.vertcat(p[SCALARS.index("velocity")], p[SCALARS.index("angle")])
        for phase, count in zip(phases(n_coefficients, tethered), steps):
            kept = trail(phase, x if phase.n_states == 2 else ca.vertcat(x, 0), count, tf, p)
            steps_kept.append(ca.vec(kept))
            x = kept[: phase.n_states, -1]
        ends.append(x)
    (v, _, Q), (v_half, _, Q_half) = (ca.vertsplit(end) for end in ends)
    scale = speed_scale(Parameters.of_column(p, n_coefficients))
    gap = ca.fmax(ca.fabs(Q - Q_half), ca.fabs(v - v_half) / scale)
    bound = gap + BOUND_FLOOR  # a sum, not fmax, so that a NaN stays a NaN
    outputs = ca.vertcat(Q - 1, v, bound, *steps_kept)
    return expanded(ca.Function("explicit_check", [tf, p], [outputs]), merged)


def _march_steps(multiplier: int) -> tuple[tuple[int, int], tuple[int, int]]:
    """The steps of the march and of the half march, per phase (drag-only, inflation)."""
    return tuple(multiplier * k for k in STEPS), tuple(multiplier * max(1, k // 2) for k in STEPS)


def marched_states(
    march: np.ndarray, multiplier: int, phase: int, T: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """From :func:`explicit_check`'s output (a column per case), each case's last state [x; T]
    at or before its T in ``phase`` (0: drag only, 1: inflation), of the march and the half march."""
    march = np.asarray(march, dtype=float).reshape(len(march), -1)
    T = np.asarray(T, dtype=float).ravel()
    full, half = _march_steps(multiplier)
    # after the three scalars, the steps of the drag-only and inflation marches, then the halves'
    sizes = (3 * (full[0] + 1), 4 * (full[1] + 1), 3 * (half[0] + 1), 4 * (half[1] + 1))
    rows, cases, out = 3 + phase, np.arange(len(T)), []
    for part, count in ((phase, full[phase]), (2 + phase, half[phase])):
        at = 3 + sum(sizes[:part])
        kept = march[at : at + sizes[part]].reshape(rows, count + 1, -1, order="F")
        k = np.maximum(np.count_nonzero(kept[-1] <= T, axis=0) - 1, 0)
        out.append(kept[:, k, cases])
    return out[0], out[1]
