"""One case, from a problem to a verified solution: transcription, IPOPT, re-integration check,
peak search."""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass

import numpy as np

from casadi_shock.errors import ProblemError, SolverError, reason
from casadi_shock.numerics.collocation import speed_scale_of
from casadi_shock.numerics.guess import from_solution
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.numerics.peaks import Peak, held, locate_peak
from casadi_shock.numerics.transcription import Transcription, transcription
from casadi_shock.physics.parameters import Parameters
from casadi_shock.problem import units as unit_systems
from casadi_shock.problem import validity
from casadi_shock.problem.checks import check_numbers, check_parameters, inflow_numbers
from casadi_shock.problem.files import as_problem
from casadi_shock.problem.problem import Problem
from casadi_shock.solver import refinement
from casadi_shock.solver.history import Trajectory
from casadi_shock.solver.ipopt import solve_nlp
from casadi_shock.solver.options import SolveOptions, solve_options
from casadi_shock.solver.peak_check import PeakVerification, verify_peak
from casadi_shock.solver.rescue import scan_filling_time, start_at
from casadi_shock.solver.solution import Solution, SolverReport, shock_factor
from casadi_shock.solver.verification import Verification, verify


def solve(
    problem: Problem | str | os.PathLike,
    collocation: Collocation | None = None,
    verbose: bool = False,
    options: SolveOptions | None = None,
) -> Solution:
    """Solve a problem for its filling time, force history and peak force.

    Parameters
    ----------
    problem
        The case, or the path of its problem file; see :func:`casadi_shock.load_problem`.
    collocation
        The discretisation; the default meets a relative 1e-7 on t_f and F_max. A reefed
        problem (``[[reefing]]``) takes equal intervals, its every stage's fill time solved for
        at once (:mod:`casadi_shock.solver.staged`).
    verbose
        Let IPOPT print its iterations (``options.ipopt.verbose`` too).
    options
        IPOPT's options, the verification's tolerance and the refinement's limits
        (:class:`~casadi_shock.SolveOptions`); the defaults where None.

    Returns
    -------
    Solution
        Verified by an independent re-integration at the t_f found (:mod:`casadi_shock.solver.verification`).

    Raises
    ------
    SolverError
        IPOPT did not converge, or the solution failed its verification.
    """
    problem = as_problem(problem)
    validity.check(problem.parameters(), problem.units)
    return solve_case(problem, collocation, solve_options(options, verbose))


def solve_case(
    problem: Problem, collocation: Collocation | None = None, options: SolveOptions | None = None
) -> Solution:
    """:func:`solve` of a Problem without the validity warning (a batch warns of all its cases
    at once)."""
    if problem.reefing:  # the staged modules imported here: an unreefed command has no use for them
        from casadi_shock.solver.staged import collocate_staged, staged_solution

        mesh = staged_mesh(collocation)
        found = collocate_staged(problem.structure(), problem.staged_vector(), mesh, options)
        solution = staged_solution(found, problem.parameters(), problem.units)
    else:
        solution = _solution(collocate(problem.parameters(), collocation, options), problem.units)
    return dataclasses.replace(
        solution,
        name=problem.name,
        measured_max_force=problem.measured.max_force,
        measured_filling_time=problem.measured.filling_time,
    )


def staged_mesh(collocation: Collocation | None) -> Collocation:
    """The mesh of a reefed opening: as given (equal intervals), or the default."""
    if collocation is None:
        return Collocation()
    if not isinstance(collocation, Collocation):
        raise TypeError(f"collocation: expected a Collocation, got {type(collocation).__name__}")
    if not collocation.equal:
        raise ProblemError(
            "a reefed opening takes equal intervals: give a Collocation without edges or grading"
        )
    return collocation


def solve_parameters(
    params: Parameters,
    collocation: Collocation | None = None,
    verbose: bool = False,
    units: str = "imperial",
    options: SolveOptions | None = None,
) -> Solution:
    """Solve one case given as model parameters in consistent units.

    The checks of a problem are made here too: each number's limits, and those that need the
    model (a positive area, a real canopy shape, inflow that fills the canopy). The parameters'
    units are the caller's to keep; ``units`` names them in the solution.
    """
    check_numbers(params)
    if not isinstance(units, str) or units not in unit_systems.GRAVITY:
        raise ProblemError(f"units must be 'imperial' or 'SI', got {units!r}")
    check_parameters(params)
    validity.check(params, units)
    return _solution(collocate(params, collocation, solve_options(options, verbose)), units)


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
    peak_check: PeakVerification
    refinements: int = 0

    @property
    def final_velocity(self) -> float:
        return float(self.transcription.final_velocity(self.w, self.p))


def collocate(
    params: Parameters, collocation: Collocation | None = None, options: SolveOptions | None = None
) -> Collocated:
    """Solve and verify one case given as model parameters; locate the force's maximum.

    A solution whose t_f (Eq 27), v(1), F_max or time of F_max fails its check against the
    re-integrated motion is not returned: the mesh is refined (:mod:`casadi_shock.solver.refinement`)
    as ``options.refinement`` allows, each solve warm-started from the last. Where IPOPT does not
    converge from the transcription's guess, t_f is found by shooting first
    (:mod:`casadi_shock.solver.rescue`, which says why where no filling time exists) and IPOPT
    starts again from there. A SolverError says what was tried if no mesh gives a verified solution.
    """
    collocation = collocation or Collocation()
    if not isinstance(collocation, Collocation):
        raise TypeError(f"collocation: expected a Collocation, got {type(collocation).__name__}")
    options = solve_options(options)
    limits = options.refinement
    n = params.n_coefficients()
    p = params.vector(n)
    tried, previous, scanned = [], None, None
    for refinements in range(limits.refinements + 1):
        tr = transcription(collocation, n, bool(params.tethered))
        start = None
        if previous is not None:
            start = from_solution(tr, *previous, p)
        elif scanned is not None:
            start = start_at(tr, p, scanned)
        w, stats, failure = _ipopt(tr, p, options, start)
        if failure and scanned is None:
            # IPOPT did not converge from the guess: find t_f by shooting first, then start again
            inflow, to_fill = inflow_numbers(n, p)
            # centred on the states' speed scale: a load snatched near rest fills its canopy at
            # the speed gravity gives it, far from the snatch speed's t_f
            scanned = scan_filling_time(p, n, to_fill / (inflow * float(speed_scale_of(p))))
            # a drag-only period many deceleration times long goes straight to a graded mesh
            resolved = refinement.resolving(collocation, params, scanned)
            if resolved != collocation:
                collocation, tr = resolved, transcription(resolved, n, bool(params.tethered))
            w, stats, failure = _ipopt(tr, p, options, start_at(tr, p, scanned))
        if not failure:
            found = _verified(tr, params, p, w, stats, refinements, options.tolerance)
            if not isinstance(found, str):
                return found
            failure = f"failed verification: {found}"
            previous = (tr, w)
            finer = refinement.finer(collocation, params, tr, w, p, not refinements, limits.split_share)
        else:
            previous, finer = None, collocation.refined()
        tried.append(f"{collocation.describe()}: {failure}")
        collocation = finer
        if max(collocation.intervals) > limits.most_intervals:
            break  # a mesh this fine takes long to build, and has not helped a coarser one
    raise SolverError(f"IPOPT did not find a verified filling time on any mesh tried ({'; '.join(tried)})")


def _ipopt(
    tr: Transcription, p: np.ndarray, options: SolveOptions, start: np.ndarray | None
) -> tuple[np.ndarray, dict, str]:
    """IPOPT's solution and stats, and why it is none ("" where it is one)."""
    try:
        w, stats = solve_nlp(tr, p, options.ipopt, start)
    except RuntimeError as error:
        return np.full(tr.n_variables, np.nan), {}, f"IPOPT failed: {reason(error)}"
    if not stats["success"] or not np.all(np.isfinite(w)) or w[0] <= 0:
        hint = ""
        if stats["return_status"] == "Invalid_Number_Detected":
            hint = " (the equations are not finite at its start or along its way)"
        return (
            w,
            stats,
            f"IPOPT stopped with {stats['return_status']} after {stats['iter_count']} iterations{hint}",
        )
    return w, stats, ""


def _verified(
    tr: Transcription,
    params: Parameters,
    p: np.ndarray,
    w: np.ndarray,
    stats: dict,
    refinements: int,
    tolerance: float,
) -> Collocated | str:
    """The verified solution, or what failed its verification."""
    n = tr.n_coefficients
    try:
        check = verify(p, n, float(w[0]), float(tr.final_velocity(w, p)), tolerance)
        if not check.passed:
            residual, mismatch = check.continuity_residual, check.velocity_error
            return f"Eq 27 residual {residual:.2e}, velocity mismatch {mismatch:.2e}"
        peak = locate_peak(tr, w, p, end_tie=tolerance)
        if not (math.isfinite(peak.force) and peak.force > 0):
            raise ProblemError(
                f"the opening force comes out as {peak.force:.3g}, beyond what double precision"
                " resolves: the inputs' magnitudes are out of any parachute's range"
            )
        at_end = held(tr, peak.phase, peak.interval, peak.s)
        peak_check = verify_peak(p, n, float(w[0]), peak.T, peak.phase, peak.force, at_end, tolerance)
    except RuntimeError as error:
        raise SolverError(f"verification: CVODES failed: {reason(error)}") from None
    if not peak_check.passed:
        return f"F_max off by {peak_check.force_error:.2e}, its time by {peak_check.time_error:.2e} of t_f"
    return Collocated(tr, params, p, w, stats, check, peak, peak_check, refinements)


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
            max_force_error=found.peak_check.force_error,
            time_of_max_force_error=found.peak_check.time_error,
            mesh=tr.collocation.describe(),
            refinements=found.refinements,
        ),
        _trajectory=Trajectory(tr.structure, tr.collocation, found.p, found.w),
    )
