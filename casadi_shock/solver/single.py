"""From a problem to a verified solution: transcription, IPOPT, post-processing, re-integration check."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from casadi_shock import model
from casadi_shock.collocation import Collocation, Peak, Transcription, transcription
from casadi_shock.dynamics import OUTPUTS
from casadi_shock.errors import SolverError
from casadi_shock.parameters import Parameters
from casadi_shock.problem import Problem
from casadi_shock.solution import History, Solution, SolverReport, finite_or_none
from casadi_shock.verify import TOLERANCE, Verification, verify

#: Samples per phase for the histories (the drag-only phase is short and smooth).
HISTORY_SAMPLES = (40, 200)
#: Sampled local maxima within this share of the highest are refined too, at most PEAKS_REFINED.
PEAK_TIE = 0.02
PEAKS_REFINED = 3


def solve(
    problem: Problem,
    collocation: Collocation | None = None,
    verbose: bool = False,
) -> Solution:
    """Solve a problem for its filling time, force history and peak force.

    Parameters
    ----------
    problem
        The case; see :func:`casadi_shock.load_problem`.
    collocation
        The discretisation; the default meets a relative 1e-7 on t_f and F_max.
    verbose
        Let IPOPT print its iterations.

    Returns
    -------
    Solution
        Verified by an independent re-integration at the t_f found (:mod:`casadi_shock.verify`).

    Raises
    ------
    SolverError
        IPOPT did not converge, or the solution failed its verification.
    """
    solution = solve_parameters(problem.parameters(), collocation, verbose, units=problem.units)
    return dataclasses.replace(
        solution,
        name=problem.name,
        measured_max_force=problem.measured.max_force,
        measured_filling_time=problem.measured.filling_time,
    )


@dataclass(frozen=True)
class Collocated:
    """A verified collocation solution with what sensitivities need of it."""

    transcription: Transcription
    params: Parameters
    p: np.ndarray
    w: np.ndarray
    stats: dict
    check: Verification
    peak: Peak


def collocate(
    params: Parameters, collocation: Collocation | None = None, verbose: bool = False
) -> Collocated:
    """Solve and verify one case given as model parameters; locate the force's maximum."""
    collocation = collocation or Collocation()
    n = params.n_coefficients()
    tr = transcription(collocation, n)
    p = params.vector(n)
    try:
        w, stats = tr.solve(p, verbose)
    except RuntimeError as error:
        raise SolverError(f"IPOPT failed: {error}") from None
    if not stats["success"] or not np.all(np.isfinite(w)) or w[0] <= 0:
        hint = ""
        if stats["return_status"] == "Invalid_Number_Detected":
            hint = (
                " (the equations are not finite at the start or along the way: the speed may reach"
                " zero before the canopy fills, as in a slow deployment pointing upward)"
            )
        raise SolverError(
            f"IPOPT did not find the filling time: {stats['return_status']}"
            f" after {stats['iter_count']} iterations{hint}"
        )
    final_velocity = float(tr.layouts[1].final(w)[0] * params.velocity)
    try:
        check = verify(p, n, float(w[0]), final_velocity)
    except RuntimeError as error:
        raise SolverError(f"verification: CVODES failed: {error}") from None
    if not check.passed:
        raise SolverError(
            "the collocation solution failed verification by re-integration:"
            f" Eq 27 residual {check.continuity_residual:.2e},"
            f" velocity mismatch {check.velocity_error:.2e} (tolerance {TOLERANCE:.0e});"
            " try more collocation intervals"
        )
    return Collocated(tr, params, p, w, stats, check, locate_peak(tr, w, p))


def solve_parameters(
    params: Parameters,
    collocation: Collocation | None = None,
    verbose: bool = False,
    units: str = "imperial",
) -> Solution:
    """Solve one case given as model parameters in consistent units (no input checks)."""
    found = collocate(params, collocation, verbose)
    tr, w, p = found.transcription, found.w, found.p
    filling_time = float(w[0])
    max_force = found.peak.force
    factor = model.opening_shock_factor(params, max_force) if model.steady_drag_area(params) else math.inf

    def history(T: np.ndarray | None) -> History:
        if T is None:
            phases = tr.sample(w, p, history_samples(tr.collocation))
            return _history(phases, filling_time)
        found = tr.evaluate(w, p, T)
        return _history_of(T, found["x"], found["outputs"], found["filled_share"], filling_time)

    return Solution(
        filling_time=filling_time,
        max_force=max_force,
        time_of_max_force=filling_time * found.peak.T,
        final_velocity=float(tr.layouts[1].final(w)[0] * params.velocity),
        opening_shock_factor=finite_or_none(float(factor)),
        units=units,
        history_source=history,
        solver=SolverReport(
            status=found.stats["return_status"],
            iterations=int(found.stats["iter_count"]),
            continuity_residual=found.check.continuity_residual,
            velocity_error=found.check.velocity_error,
            verified_by=found.check.method,
        ),
    )


def locate_peak(tr: Transcription, w: np.ndarray, p: np.ndarray) -> Peak:
    """The force's maximum over both phases: the highest local maxima among the nodes, refined."""
    candidates = []
    for phase, force in enumerate(tr.node_forces(w, p)):
        higher_than_neighbours = np.r_[True, force[1:] >= force[:-1]] & np.r_[force[:-1] >= force[1:], True]
        for i in np.flatnonzero(higher_than_neighbours):
            candidates.append((force[i], phase, i))
    candidates.sort(reverse=True)
    # Refine the highest, and any other within a whisker of it: a near tie between two peaks.
    close = [c for c in candidates if c[0] >= candidates[0][0] * (1 - PEAK_TIE)]
    peaks = [tr.peak(w, p, phase, *tr.node_position(phase, i)) for _, phase, i in close[:PEAKS_REFINED]]
    return max(peaks, key=lambda peak: peak.force)


def history_samples(collocation: Collocation) -> tuple[int, int]:
    """Samples per interval, by phase, of the histories' grid."""
    intervals = (collocation.drag_only_intervals, collocation.inflation_intervals)
    return tuple(max(4, math.ceil(total / n)) for total, n in zip(HISTORY_SAMPLES, intervals))


def _history(phases: list[dict], filling_time: float) -> History:
    T = np.concatenate([phase["T"] for phase in phases])
    states = [phase["x"] for phase in phases]
    x = np.concatenate([states[0], states[1][:2]], axis=1)
    outputs = np.concatenate([phase["outputs"] for phase in phases], axis=1)
    share = np.concatenate([np.zeros(states[0].shape[1]), states[1][2]])
    return _history_of(T, x, outputs, share, filling_time)


def _history_of(
    T: np.ndarray, x: np.ndarray, outputs: np.ndarray, share: np.ndarray, filling_time: float
) -> History:
    return History(
        time=filling_time * T,
        T=T,
        velocity=x[0],
        angle=np.degrees(x[1]),
        filled_share=share,
        **dict(zip(OUTPUTS, outputs)),
    )
