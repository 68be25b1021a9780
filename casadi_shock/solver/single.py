"""One case, from a problem to a verified solution: transcription, IPOPT, re-integration check,
peak search."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from casadi_shock.errors import SolverError
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.numerics.peaks import Peak, locate_peak
from casadi_shock.numerics.transcription import Transcription, transcription
from casadi_shock.physics.parameters import Parameters
from casadi_shock.problem.checks import check_parameters
from casadi_shock.problem.problem import Problem
from casadi_shock.solver.ipopt import solve_nlp
from casadi_shock.solver.solution import Solution, SolverReport, Trajectory, shock_factor
from casadi_shock.solver.verification import TOLERANCE, Verification, verify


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
        Verified by an independent re-integration at the t_f found (:mod:`casadi_shock.solver.verification`).

    Raises
    ------
    SolverError
        IPOPT did not converge, or the solution failed its verification.
    """
    solution = _solution(collocate(problem.parameters(), collocation, verbose), problem.units)
    return dataclasses.replace(
        solution,
        name=problem.name,
        measured_max_force=problem.measured.max_force,
        measured_filling_time=problem.measured.filling_time,
    )


def solve_parameters(
    params: Parameters,
    collocation: Collocation | None = None,
    verbose: bool = False,
    units: str = "imperial",
) -> Solution:
    """Solve one case given as model parameters in consistent units.

    The checks of a problem that need the model (a positive area, a real canopy shape, inflow
    that fills the canopy) are made here too; the parameters' units are the caller's to keep.
    """
    check_parameters(params)
    return _solution(collocate(params, collocation, verbose), units)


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

    @property
    def final_velocity(self) -> float:
        return float(self.transcription.final_velocity(self.w, self.p))


def collocate(
    params: Parameters, collocation: Collocation | None = None, verbose: bool = False
) -> Collocated:
    """Solve and verify one case given as model parameters; locate the force's maximum."""
    collocation = collocation or Collocation()
    n = params.n_coefficients()
    tr = transcription(collocation, n)
    p = params.vector(n)
    try:
        w, stats = solve_nlp(tr, p, verbose)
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
    try:
        check = verify(p, n, float(w[0]), float(tr.final_velocity(w, p)))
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


def _solution(found: Collocated, units: str) -> Solution:
    filling_time = float(found.w[0])
    tr = found.transcription
    return Solution(
        filling_time=filling_time,
        max_force=found.peak.force,
        time_of_max_force=filling_time * found.peak.T,
        final_velocity=found.final_velocity,
        opening_shock_factor=shock_factor(found.params, found.peak.force),
        units=units,
        solver=SolverReport(
            status=found.stats["return_status"],
            iterations=int(found.stats["iter_count"]),
            continuity_residual=found.check.continuity_residual,
            velocity_error=found.check.velocity_error,
            verified_by=found.check.verified_by,
        ),
        _trajectory=Trajectory(tr.collocation, tr.n_coefficients, found.p, found.w),
    )
