"""One case, from a problem to a verified solution: transcription, IPOPT, re-integration check,
peak search."""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np

from casadi_shock.errors import ProblemError, SolverError, reason
from casadi_shock.numerics.collocation import speed_scale_of
from casadi_shock.numerics.guess import from_solution, marched_guess, opened_guess
from casadi_shock.numerics.mesh import DEFAULT_COLLOCATION, Collocation
from casadi_shock.numerics.peaks import held, locate_peak
from casadi_shock.numerics.transcription import Transcription, chain_transcription
from casadi_shock.physics.parameters import Parameters
from casadi_shock.physics.stages import Structure
from casadi_shock.problem import units as unit_systems
from casadi_shock.problem import validity
from casadi_shock.problem.checks import check_numbers, check_parameters, inflow_numbers
from casadi_shock.problem.files import as_problem
from casadi_shock.problem.problem import Problem
from casadi_shock.solver import refinement
from casadi_shock.solver.collocated import Collocated, Failure, StagePeak
from casadi_shock.solver.history import Trajectory
from casadi_shock.solver.ipopt import solve_nlp
from casadi_shock.solver.options import SolveOptions, solve_options
from casadi_shock.solver.peak_check import check_peak
from casadi_shock.solver.rescue import scan_filling_time, start_at
from casadi_shock.solver.solution import Solution, SolverReport, Stage, shock_factor
from casadi_shock.solver.verification import verify_chain


def solve(
    problem: Problem | str | os.PathLike,
    collocation: Collocation | None = None,
    verbose: bool = False,
    options: SolveOptions | None = None,
    until: float | None = None,
) -> Solution:
    """Solve a problem for its filling time, force history and peak force.

    Parameters
    ----------
    problem
        The case, or the path of its problem file; see :func:`casadi_shock.load_problem`.
    collocation
        The discretisation; a reefed problem (``[[reefing]]``) takes equal intervals (of each
        kind of segment).
    verbose
        Let IPOPT print its iterations (``options.ipopt.verbose`` too).
    options
        IPOPT's, the verification's and the refinement's (:class:`~casadi_shock.SolveOptions`);
        the defaults where None.
    until
        Run on past full inflation, under the open canopy, to this time after snatch (s);
        ``deployment.until`` of the problem where None. The solution then has an "open" stage.

    Returns
    -------
    Solution
        Verified by an independent re-integration at the t_f found.

    Raises
    ------
    SolverError
        IPOPT did not converge, or the solution failed its verification.
    """
    problem = as_problem(problem)
    if until is not None:
        problem = problem.with_until(until)
    validity.check(problem.parameters(), problem.units)
    return solve_case(problem, collocation, solve_options(options, verbose))


def solve_case(
    problem: Problem, collocation: Collocation | None = None, options: SolveOptions | None = None
) -> Solution:
    """:func:`solve` of a Problem without the validity warning (a batch warns of all at once)."""
    solution = solution_of(collocate_problem(problem, collocation, options), problem.units)
    return dataclasses.replace(
        solution,
        name=problem.name,
        measured_max_force=problem.measured.max_force,
        measured_filling_time=problem.measured.filling_time,
    )


def collocate_problem(
    problem: Problem,
    collocation: Collocation | None = None,
    options: SolveOptions | None = None,
    opening: Collocated | None = None,
) -> Collocated:
    """:func:`collocate` of a problem, reefed or not, run on past full inflation or not;
    ``opening``: see :func:`collocate`."""
    if problem.reefing:
        structure, vector = problem.structure(), problem.staged_vector()
        return collocate(problem.parameters(), staged_mesh(collocation), options, structure, vector)
    if problem.deployment.until is not None:
        structure, vector = problem.structure(), problem.staged_vector()
        return collocate(problem.parameters(), collocation, options, structure, vector, opening)
    return collocate(problem.parameters(), collocation, options)


def staged_mesh(collocation: Collocation | None) -> Collocation:
    """The mesh of a reefed opening: as given (equal intervals), or the default."""
    if collocation is None:
        return DEFAULT_COLLOCATION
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

    A problem's checks are made here too (each number's limits, a positive area, a real canopy
    shape, inflow that fills the canopy); ``units`` names the parameters' units in the solution.
    """
    check_numbers(params)
    if not isinstance(units, str) or units not in unit_systems.GRAVITY:
        raise ProblemError(f"units must be 'imperial' or 'SI', got {units!r}")
    check_parameters(params)
    validity.check(params, units)
    return solution_of(collocate(params, collocation, solve_options(options, verbose)), units)


def collocate(
    params: Parameters,
    collocation: Collocation | None = None,
    options: SolveOptions | None = None,
    structure: Structure | None = None,
    vector: np.ndarray | None = None,
    opening: Collocated | None = None,
) -> Collocated:
    """Solve and verify one case given as model parameters; locate the force's maximum, each
    stage's of a reefed opening (its ``structure`` and staged parameter vector ``vector``).

    A solution that fails verification is refined (:mod:`casadi_shock.solver.refinement`) and
    solved again from the last, as ``options.refinement`` allows; where IPOPT does not converge
    from an unreefed guess, t_f is found by shooting (:mod:`casadi_shock.solver.rescue`). An
    unreefed opening run on past full inflation starts from the report's opening of the same case
    and options, ``opening`` where the caller has solved it already. Raises SolverError, listing
    the meshes tried, where none gives a verified solution.
    """
    collocation = collocation or DEFAULT_COLLOCATION
    if not isinstance(collocation, Collocation):
        raise TypeError(f"collocation: expected a Collocation, got {type(collocation).__name__}")
    options = solve_options(options)
    limits = options.refinement
    n = params.n_coefficients()
    structure = structure or Structure.unreefed(n, bool(params.tethered))
    p = params.vector(n) if vector is None else np.asarray(vector, dtype=float)
    reefed, chained = bool(structure.n_lines), structure.chained
    opening = _opening_of(params, collocation, options, structure, p, opening)
    if opening is not None:
        collocation = opening.transcription.collocation
    tried, previous, scanned, fill = [], None, None, None
    for refinements in range(limits.refinements + 1):
        tr = chain_transcription(structure, collocation)
        start = None
        if opening is not None and _same_opening_mesh(collocation, opening.transcription.collocation):
            start = opened_guess(tr, p, opening.w)
        elif chained:
            start, fill = marched_guess(tr, p, fill)
        elif previous is not None:
            start = from_solution(tr, *previous, p)
        elif scanned is not None:
            start = start_at(tr, p, scanned)
        w, stats, failure = _ipopt(tr, p, options, start)
        if failure and scanned is None and not chained:
            inflow, to_fill = inflow_numbers(n, p)
            # by the states' speed scale: a load snatched near rest fills at the speed gravity gives it
            scanned = scan_filling_time(p, to_fill / (inflow * float(speed_scale_of(p))))
            # a drag-only period many deceleration times long goes straight to a graded mesh
            resolved = refinement.resolving(collocation, params, scanned)
            if resolved != collocation:
                collocation, tr = resolved, chain_transcription(structure, resolved)
            w, stats, failure = _ipopt(tr, p, options, start_at(tr, p, scanned))
        if not failure:
            _check_cutters(tr, w, p)
            found = _verified(tr, params, p, w, stats, refinements, options.tolerance)
            if isinstance(found, Collocated):
                return found
            failure = f"failed verification: {found.message}"
            previous, fill = (tr, w), w[: tr.n_stages]
            finer = refinement.finer(
                collocation, params, tr, w, p, not refinements, limits.split_share, found.segments
            )
        else:
            previous, finer = None, refinement.doubled(tr)
        tried.append(f"{collocation.describe(reefed, structure.after)}: {failure}")
        collocation = finer
        if refinement.largest(tr, collocation) > limits.most_intervals:
            break  # a mesh this fine takes long to build, and has not helped a coarser one
    what = "verified fill times" if reefed else "a verified filling time"
    raise SolverError(f"IPOPT did not find {what} on any mesh tried ({'; '.join(tried)})")


def _opening_of(
    params: Parameters,
    collocation: Collocation,
    options: SolveOptions,
    structure: Structure,
    p: np.ndarray,
    opening: Collocated | None,
) -> Collocated | None:
    """The report's opening an unreefed run past full inflation starts from: ``opening``, or solved
    here with all its means; None for any other chain."""
    if not structure.chained or structure.n_lines:
        return None
    if opening is None:
        plain = Structure.unreefed(structure.n_coefficients, structure.tethered)
        opening = collocate(params, collocation, options, plain, p[: plain.size])
    return opening


def _same_opening_mesh(collocation: Collocation, opening: Collocation) -> bool:
    """Does ``collocation`` give the report's two phases the mesh of ``opening``?"""
    return dataclasses.replace(collocation, open_intervals=opening.open_intervals) == opening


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
) -> Collocated | Failure:
    """The verified solution, or what failed its verification."""
    try:
        check = verify_chain(tr, p, w, tolerance)
        if not check.passed:
            return Failure(check.describe(), check.failing)
        timing = tr.timing_at(w, p)
        stages = []
        for name, kind, indices in tr.result_stages():
            peak = locate_peak(tr, w, p, indices)
            if not (math.isfinite(peak.force) and peak.force > 0):
                raise ProblemError(
                    f"the opening force comes out as {peak.force:.3g}, beyond what double precision"
                    " resolves: the inputs' magnitudes are out of any parachute's range"
                )
            at_end = held(tr, peak.phase, peak.interval, peak.s)
            peak_check = check_peak(tr, p, w, peak, at_end, check)
            if not peak_check.passed:
                where = f"{name}: " if tr.chained else ""
                message = (
                    f"{where}F_max off by {peak_check.force_error:.2e}, its time by"
                    f" {peak_check.time_error:.2e} of t_f"
                )
                return Failure(message, (peak.phase,))
            first, last, index = indices[0], indices[-1], peak.phase
            stages.append(
                StagePeak(
                    name=name,
                    kind=kind,
                    segments=indices,
                    start=float(timing[3, first] + timing[2, first] * timing[0, first]),
                    end=float(timing[3, last] + timing[2, last] * timing[1, last]),
                    filling_time=float(w[tr.segments[first].stage]) if kind == "inflation" else None,
                    peak=peak,
                    time_of_max_force=float(timing[3, index] + timing[2, index] * peak.T),
                    held=at_end,
                    check=peak_check,
                )
            )
    except SolverError as error:
        raise SolverError(f"verification: {error}") from None
    return Collocated(tr, params, p, w, stats, check, tuple(stages), refinements)


def verified_solution(
    tr: Transcription, params: Parameters, p: np.ndarray, w: np.ndarray, tolerance: float
) -> Collocated | None:
    """A solution found without IPOPT (a batch's Newton steps) verified as :func:`collocate`'s
    are; None where it fails its verification."""
    _check_cutters(tr, w, p)
    found = _verified(tr, params, p, w, {"return_status": "Newton", "iter_count": 0}, 0, tolerance)
    return found if isinstance(found, Collocated) else None


def _check_cutters(tr: Transcription, w: np.ndarray, p: np.ndarray) -> None:
    """Refuse a solution whose cutters fire before its reefed inflation ends, or whose open phase
    ends before the opening does."""
    if not tr.chained:
        return
    timing = tr.timing_at(w, p)
    for index, segment in enumerate(tr.segments):
        if segment.kind not in ("hold", "open") or timing[2, index] >= 0:
            continue
        end, asked = timing[3, index], timing[3, index] + timing[2, index]
        if segment.kind == "open":
            raise ProblemError(
                f"deployment.until: {asked:.4g} s is before the opening ends, at {end:.4g} s:"
                " ask for a later time"
            )
        raise ProblemError(
            f"reefing.{segment.stage + 1}.cutter_time: the cutters fire at"
            f" {asked:.4g} s, before the reefed inflation ends at {end:.4g} s"
        )


def solution_of(found: Collocated, units: str) -> Solution:
    """The Solution of a verified case, its numbers in ``units``."""
    tr, stage = found.transcription, found.peak_stage
    return Solution(
        filling_time=found.full_inflation,
        max_force=stage.max_force,
        time_of_max_force=stage.time_of_max_force,
        final_velocity=found.final_velocity,
        opening_shock_factor=shock_factor(found.params, stage.max_force),
        units=units,
        solver=SolverReport(
            status=found.stats["return_status"],
            iterations=int(found.stats["iter_count"]),
            continuity_residual=found.check.continuity_residual,
            velocity_error=found.check.velocity_error,
            verified_by=found.check.verified_by,
            max_force_error=stage.check.force_error,
            time_of_max_force_error=stage.check.time_error,
            mesh=tr.collocation.describe(bool(tr.n_lines), tr.structure.after),
            refinements=found.refinements,
        ),
        _trajectory=Trajectory(tr, found.p, found.w),
        stages=tuple(
            Stage(s.name, s.kind, s.start, s.end, s.filling_time, s.max_force, s.time_of_max_force)
            for s in found.stages
        )
        if tr.chained
        else (),
    )
