"""One case, from a problem to a verified solution: transcription, IPOPT, re-integration check,
peak search."""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from casadi_shock.errors import ProblemError, SolverError, reason
from casadi_shock.numerics.defects import interval_defects
from casadi_shock.numerics.guess import from_solution
from casadi_shock.numerics.mesh import MOST_GRADING, Collocation
from casadi_shock.numerics.peaks import Peak, held, locate_peak
from casadi_shock.numerics.transcription import Transcription, speed_scale_of, transcription
from casadi_shock.physics import equations
from casadi_shock.physics.parameters import Parameters
from casadi_shock.problem import units as unit_systems
from casadi_shock.problem import validity
from casadi_shock.problem.checks import check_numbers, check_parameters, inflow_numbers
from casadi_shock.problem.files import as_problem
from casadi_shock.problem.problem import Problem
from casadi_shock.solver.history import Trajectory
from casadi_shock.solver.ipopt import solve_nlp
from casadi_shock.solver.rescue import scan_filling_time, start_at
from casadi_shock.solver.solution import Solution, SolverReport, shock_factor
from casadi_shock.solver.verification import PeakVerification, Verification, verify, verify_peak

if TYPE_CHECKING:
    from casadi_shock.numerics.staged import StagedMesh


def solve(
    problem: Problem | str | os.PathLike,
    collocation: Collocation | StagedMesh | None = None,
    verbose: bool = False,
) -> Solution:
    """Solve a problem for its filling time, force history and peak force.

    Parameters
    ----------
    problem
        The case, or the path of its problem file; see :func:`casadi_shock.load_problem`.
    collocation
        The discretisation; the default meets a relative 1e-7 on t_f and F_max. A reefed
        problem (``[[reefing]]``) takes a :class:`~casadi_shock.numerics.staged.StagedMesh`, or a
        Collocation's degree, scheme and intervals; its every stage's fill time is solved for at
        once (:mod:`casadi_shock.solver.staged`).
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
    problem = as_problem(problem)
    validity.check(problem.parameters(), problem.units)
    return solve_case(problem, collocation, verbose)


def solve_case(
    problem: Problem, collocation: Collocation | StagedMesh | None = None, verbose: bool = False
) -> Solution:
    """:func:`solve` of a Problem without the validity warning (a batch warns of all its cases
    at once)."""
    if problem.reefing:  # the staged modules imported here: an unreefed command has no use for them
        from casadi_shock.solver.staged import collocate_staged
        from casadi_shock.solver.staged_results import staged_solution

        mesh = staged_mesh(collocation)
        found = collocate_staged(problem.structure(), problem.staged_vector(), mesh, verbose)
        solution = staged_solution(found, problem.parameters(), problem.units)
    else:
        solution = _solution(collocate(problem.parameters(), collocation, verbose), problem.units)
    return dataclasses.replace(
        solution,
        name=problem.name,
        measured_max_force=problem.measured.max_force,
        measured_filling_time=problem.measured.filling_time,
    )


def staged_mesh(collocation: Collocation | StagedMesh | None) -> StagedMesh:
    """The mesh of a reefed opening: as given, or the default's with a Collocation's degree,
    scheme and intervals (drag-only, and inflation for the disreef stage)."""
    from casadi_shock.numerics.staged import StagedMesh

    if collocation is None or isinstance(collocation, StagedMesh):
        return collocation or StagedMesh()
    if not isinstance(collocation, Collocation):
        raise TypeError(
            f"collocation: expected a Collocation or a StagedMesh, got {type(collocation).__name__}"
        )
    if collocation.edges != (None, None) or collocation.drag_only_grading != 1:
        raise ProblemError(
            "a reefed opening takes equal intervals: give a StagedMesh or a Collocation without edges"
        )
    return StagedMesh(
        drag_only=collocation.drag_only_intervals,
        disreef=collocation.inflation_intervals,
        degree=collocation.degree,
        scheme=collocation.scheme,
    )


def solve_parameters(
    params: Parameters,
    collocation: Collocation | None = None,
    verbose: bool = False,
    units: str = "imperial",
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
    return _solution(collocate(params, collocation, verbose), units)


#: A mesh that fails verification is refined at most this many times, each refined solve
#: starting from the coarser solution: the intervals whose defect is at least SPLIT_SHARE of the
#: largest are split in two (twice the intervals in both phases where IPOPT found no solution).
REFINEMENTS = 8
SPLIT_SHARE = 0.1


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
    params: Parameters, collocation: Collocation | None = None, verbose: bool = False
) -> Collocated:
    """Solve and verify one case given as model parameters; locate the force's maximum.

    A solution whose t_f (Eq 27), v(1), F_max or time of F_max fails its check against the
    re-integrated motion is not returned: the mesh is refined up to REFINEMENTS times, each solve
    warm-started from the last. Where IPOPT does not converge from the transcription's guess, t_f
    is found by shooting first (:mod:`casadi_shock.solver.rescue`, which says why where no filling
    time exists) and IPOPT starts again from there. A SolverError says what was tried if no mesh
    gives a verified solution.
    """
    collocation = collocation or Collocation()
    if not isinstance(collocation, Collocation):
        raise TypeError(f"collocation: expected a Collocation, got {type(collocation).__name__}")
    n = params.n_coefficients()
    p = params.vector(n)
    tried, previous, scanned = [], None, None
    for refinements in range(REFINEMENTS + 1):
        tr = transcription(collocation, n, bool(params.tethered))
        start = None
        if previous is not None:
            start = from_solution(tr, *previous, p)
        elif scanned is not None:
            start = start_at(tr, p, scanned)
        w, stats, failure = _ipopt(tr, p, verbose, start)
        if failure and scanned is None:
            # IPOPT did not converge from the guess: find t_f by shooting first, then start again
            inflow, to_fill = inflow_numbers(n, p)
            # centred on the states' speed scale: a load snatched at 0.001 ft/s fills its canopy
            # at the speed gravity gives it, and a scan about the snatch speed's t_f of 1e9 s missed it
            scanned = scan_filling_time(p, n, to_fill / (inflow * float(speed_scale_of(p))))
            # a drag-only period many deceleration times long goes straight to a graded mesh
            resolved = _resolving(collocation, params, scanned)
            if resolved != collocation:
                collocation, tr = resolved, transcription(resolved, n, bool(params.tethered))
            w, stats, failure = _ipopt(tr, p, verbose, start_at(tr, p, scanned))
        if not failure:
            found = _verified(tr, params, p, w, stats, refinements)
            if not isinstance(found, str):
                return found
            failure = f"failed verification: {found}"
            previous = (tr, w)
            finer = _resolving(collocation, params, float(w[0])) if not refinements else collocation
            if finer == collocation:  # graded where the drag-only period asks, else split
                finer = _split_worst(tr, w, p)
        else:
            previous, finer = None, collocation.refined()
        tried.append(f"{collocation.describe()}: {failure}")
        collocation = finer
        if max(collocation.intervals) > MOST_INTERVALS:
            break  # a mesh this fine takes long to build, and has not helped a coarser one
    raise SolverError(f"IPOPT did not find a verified filling time on any mesh tried ({'; '.join(tried)})")


#: A drag-only period longer than this many deceleration times tau per interval is graded: its
#: intervals (at least GRADED_INTERVALS) grow geometrically from a first one no wider than tau,
#: the grading a power of ten so that few transcriptions are built. A mesh takes at most
#: MOST_INTERVALS intervals in a phase.
TAUS_PER_INTERVAL = 32
GRADED_INTERVALS = 16
MOST_INTERVALS = 128


def _resolving(collocation: Collocation, params: Parameters, filling_time: float) -> Collocation:
    """The mesh graded to follow the drag-only period where it is many deceleration or turning
    times long: a light load with a large drag area loses most of its speed in the first few
    tau (v = v_s / (1 + t / tau) without gravity), and a load snatched near rest across gravity
    is turned to the vertical in the first few v_s / (g sin theta_s), which equal intervals
    cannot follow; geometric intervals, their widths growing as t does, can."""
    if params.tethered:  # the speed is held: nothing to follow
        return collocation
    tau, turning = float(equations.deceleration_time(params)), equations.turning_time(params)
    taus = params.drag_only_until * filling_time / min(tau, turning)
    if taus <= TAUS_PER_INTERVAL * collocation.drag_only_intervals:
        return collocation
    intervals = max(GRADED_INTERVALS, collocation.drag_only_intervals)
    grading = max(10.0, collocation.drag_only_grading)
    while grading < MOST_GRADING and _first_width(intervals, grading) * taus > 1:
        grading *= 10
    if _first_width(intervals, min(grading, MOST_GRADING)) * taus > 1:
        how = (
            f"gravity turns the load's path in v_s / (g sin theta_s) = {turning:.3g} s"
            if turning < tau
            else f"drag decelerates the load in tau = {tau:.3g} s"
        )
        raise SolverError(
            f"no verified filling time: {how}, {1 / taus:.2g} of its drag-only period (t_f about"
            f" {filling_time:.4g} s), less than the first interval of a mesh graded 1:{MOST_GRADING:g}"
            " follows"
        )
    # a drag-only phase split where its error was largest gives way to the graded one
    return dataclasses.replace(
        collocation,
        drag_only_intervals=intervals,
        drag_only_grading=min(grading, MOST_GRADING),
        edges=(None, collocation.edges[1]),
    )


def _first_width(intervals: int, grading: float) -> float:
    """The first interval's share of a drag-only phase of ``intervals`` intervals graded 1:``grading``."""
    return Collocation(drag_only_intervals=intervals, drag_only_grading=grading).phase_edges(0)[1]


def _split_worst(tr: Transcription, w: np.ndarray, p: np.ndarray) -> Collocation:
    """The mesh with its intervals split where the solution's defect is largest."""
    defects = interval_defects(tr, w, p)
    worst = max(float(np.nanmax(d)) for d in defects)
    if not np.isfinite(worst) or worst == 0:
        return tr.collocation.refined()
    return tr.collocation.split(tuple(~(d < SPLIT_SHARE * worst) for d in defects))


def _ipopt(
    tr: Transcription, p: np.ndarray, verbose: bool, start: np.ndarray | None
) -> tuple[np.ndarray, dict, str]:
    """IPOPT's solution and stats, and why it is none ("" where it is one)."""
    try:
        w, stats = solve_nlp(tr, p, verbose, start)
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
    tr: Transcription, params: Parameters, p: np.ndarray, w: np.ndarray, stats: dict, refinements: int
) -> Collocated | str:
    """The verified solution, or what failed its verification."""
    n = tr.n_coefficients
    try:
        check = verify(p, n, float(w[0]), float(tr.final_velocity(w, p)))
        if not check.passed:
            residual, mismatch = check.continuity_residual, check.velocity_error
            return f"Eq 27 residual {residual:.2e}, velocity mismatch {mismatch:.2e}"
        peak = locate_peak(tr, w, p)
        if not (math.isfinite(peak.force) and peak.force > 0):
            raise ProblemError(
                f"the opening force comes out as {peak.force:.3g}, beyond what double precision"
                " resolves: the inputs' magnitudes are out of any parachute's range"
            )
        at_end = held(tr, peak.phase, peak.interval, peak.s)
        peak_check = verify_peak(p, n, float(w[0]), peak.T, peak.phase, peak.force, at_end)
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
        _trajectory=Trajectory(tr.collocation, tr.n_coefficients, found.p, found.w),
    )
