"""Many solves at once: the fast path for sweeps and Monte Carlo batches.

Cases of one structure share a transcription and start from the first-order prediction of an
anchor case near the batch's centre, then take Newton's steps (:mod:`casadi_shock.numerics.newton`),
in CasADi calls mapped over the cases; a reefed opening's cases are verified one by one. A case
the fast path does not verify is solved again by IPOPT. The docs' numerical-method page explains it.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

import numpy as np

from casadi_shock.errors import CasadiShockError, ProblemError
from casadi_shock.memo import built
from casadi_shock.numerics.buffers import evaluate_dense
from casadi_shock.numerics.guess import initial_guess
from casadi_shock.numerics.implicit import Linearised, central_case
from casadi_shock.numerics.mapped import evaluate_columns
from casadi_shock.numerics.mesh import DEFAULT_COLLOCATION, Collocation
from casadi_shock.numerics.newton import NewtonFunctions, newton_functions, solve_cases
from casadi_shock.numerics.peaks import held, locate_peaks
from casadi_shock.numerics.transcription import Transcription, chain_transcription
from casadi_shock.physics.stages import Structure
from casadi_shock.problem.atmosphere import prepare_isa_densities
from casadi_shock.problem.columns import columns
from casadi_shock.problem.problem import Problem
from casadi_shock.solver.case_result import CaseResult, single_result, solution_result
from casadi_shock.solver.options import SolveOptions, solve_options
from casadi_shock.solver.peak_check import (
    PeakVerification,
    peak_step,
    peak_verification_from_march,
    verify_peak,
)
from casadi_shock.solver.single import collocate, solution_of, staged_mesh, verified_solution
from casadi_shock.solver.solution import shock_factor
from casadi_shock.solver.verification import explicit_check, marched_states, verification_from_march


class FastPath:
    """The mapped Functions of one transcription, built once: see the module's docstring."""

    def __init__(self, structure: Structure, collocation: Collocation) -> None:
        tr = chain_transcription(structure, collocation)
        self.transcription = tr
        self.newton: NewtonFunctions = newton_functions(tr)  # compiled where the cache holds them
        self.check = explicit_check(structure.n_coefficients, 1, structure.tethered, merged=True)


def threads(options: SolveOptions | None = None) -> int:
    """The threads of a mapped call: ``options.batch.threads``, else the CPUs this process may use
    (one on a Dask worker, whose own threads solve chunks side by side)."""
    given = solve_options(options).batch.threads
    if given is not None:
        return given
    # a Dask worker has imported distributed; a process that has not is none (importing it is slow)
    distributed = sys.modules.get("distributed")
    if distributed is not None:
        try:
            distributed.get_worker()
            return 1
        except (AttributeError, ValueError):  # not on a Dask worker
            pass
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # no affinity on this platform
        return os.cpu_count() or 1


@built(8)
def fast_path(structure: Structure, collocation: Collocation) -> FastPath:
    """The fast path of an unreefed opening's structure on a mesh, built once per process (by one
    thread: other chunks wait for it)."""
    built = FastPath(structure, collocation)
    _BUILT.add((structure, collocation))
    return built


#: The fast paths this process has built: (structure, mesh), the identity of their transcription.
_BUILT: set[tuple] = set()


@built(8)
def _chain_newton(tr: Transcription) -> NewtonFunctions:
    functions = newton_functions(tr)
    _BUILT.add(tr.identity)
    return functions


def solve_many(
    problems: list[Problem],
    collocation: Collocation | None = None,
    batch: int | None = None,
    n_threads: int | None = None,
    options: SolveOptions | None = None,
) -> list[CaseResult]:
    """Solve valid problems of a batch, the results in their order. ``batch``: the size of the
    whole batch (these may be a chunk), by which it is small; ``n_threads``: default :func:`threads`;
    ``options``: :func:`~casadi_shock.solve`'s, with the batch's (:class:`~casadi_shock.BatchOptions`)."""
    collocation = collocation or DEFAULT_COLLOCATION
    options = solve_options(options)
    n_threads = threads(options) if n_threads is None else n_threads
    results: list[CaseResult | None] = [None] * len(problems)
    groups: dict[Structure, list[int]] = {}
    chains: dict[Structure, list[int]] = {}
    for index, problem in enumerate(problems):
        if problem.chained:
            chains.setdefault(problem.structure(), []).append(index)
            continue
        n = problem.parameters().n_coefficients()
        groups.setdefault(Structure.unreefed(n, problem.load.tethered), []).append(index)
    try:
        reefed_mesh, refused = staged_mesh(collocation), None
    except ProblemError as error:  # a graded mesh: each reefed case's reason, not the batch's
        reefed_mesh, refused = None, CaseResult(status="bad input", reason=str(error))
    for structure, indices in chains.items():
        group = [problems[i] for i in indices]
        mesh = reefed_mesh if structure.n_lines else collocation
        if mesh is None:
            for index in indices:
                results[index] = refused
            continue
        if _small(len(group) if batch is None else batch, (structure, mesh), options):
            solved = [single_result(problem, mesh, "IPOPT (single)", options) for problem in group]
        else:
            solved = _solve_chains(group, structure, mesh, n_threads, options)
        for index, result in zip(indices, solved):
            results[index] = result
    for structure, indices in groups.items():
        group = [problems[i] for i in indices]
        if _small(len(group) if batch is None else batch, (structure, collocation), options):
            solved = [single_result(problem, collocation, "IPOPT (single)", options) for problem in group]
        else:
            params = [problem.parameters() for problem in group]
            P = np.column_stack([par.vector(structure.n_coefficients) for par in params])
            solved = _solve_group(P, params, group.__getitem__, collocation, structure, n_threads, options)
        for index, result in zip(indices, solved):
            results[index] = result
    return results


def solve_varied(
    problem: Problem,
    values: dict[str, np.ndarray],
    collocation: Collocation | None = None,
    batch: int | None = None,
    n_threads: int | None = None,
    options: SolveOptions | None = None,
) -> list[CaseResult]:
    """The cases of one problem with the inputs named by dotted keys set, case i to each key's
    value i, solved in order (``batch``, ``n_threads`` as :func:`solve_many`'s). Where the keys
    allow, the cases are columns of parameter vectors (:func:`~casadi_shock.problem.columns.columns`),
    a Problem (:meth:`~casadi_shock.problem.problem.Problem.with_values`) made only for a case
    refused (its reason its result) or solved again alone."""
    if len({len(column) for column in values.values()}) != 1:
        raise ProblemError("name at least one input to vary, each with a column of values of one length")
    collocation = collocation or DEFAULT_COLLOCATION
    options = solve_options(options)
    n_threads = threads(options) if n_threads is None else n_threads

    def case(i: int) -> Problem:
        return problem.with_values({key: float(column[i]) for key, column in values.items()})

    built = columns(problem, values)
    count = len(next(iter(values.values())))
    if built is None:  # a Problem per case
        if "deployment.altitude" in values:
            prepare_isa_densities(problem.altitude_in_metres(np.asarray(values["deployment.altitude"])))
        made = [_made(case, i) for i in range(count)]
        valid = [c for c in made if isinstance(c, Problem)]
        solved = iter(solve_many(valid, collocation, batch, n_threads, options) if valid else [])
        return [next(solved) if isinstance(c, Problem) else c for c in made]
    results: list[CaseResult | None] = [None] * count
    for i in np.flatnonzero(~built.taken).tolist():
        made = _made(case, i)  # its reason, in with_values' words
        # none known that the columns refuse and with_values takes (a property test holds them
        # to the same verdicts); such a case would be solved alone, not lost
        results[i] = single_result(made, collocation, options=options) if isinstance(made, Problem) else made
    taken = np.flatnonzero(built.taken)
    params = [built.parameters[i] for i in taken.tolist()]
    if params:
        structure = Structure.unreefed(params[0].n_coefficients(), problem.load.tethered)
        if _small(len(params) if batch is None else batch, (structure, collocation), options):
            solved = [single_result(case(i), collocation, "IPOPT (single)", options) for i in taken.tolist()]
        else:
            P = np.ascontiguousarray(built.vectors[:, taken])  # as solve_many's: sums in one order
            solved = _solve_group(
                P, params, lambda j: case(int(taken[j])), collocation, structure, n_threads, options
            )
        for i, result in zip(taken.tolist(), solved):
            results[i] = result
    return results


def _small(batch: int, key: tuple, options: SolveOptions) -> bool:
    """Whether a batch of so many cases is solved case by case (``options.batch``'s
    ``single_solves_below``); ``key`` says which fast path it would take (see :data:`_BUILT`)."""
    return batch < options.batch.smallest_fast and key not in _BUILT


def _made(case: Callable[[int], Problem], i: int) -> Problem | CaseResult:
    """Case ``i`` as a Problem, or its refusal as a result."""
    try:
        return case(i)
    except ProblemError as error:
        return CaseResult(status="bad input", reason=str(error))


def _solve_group(
    P: np.ndarray,
    params: list,
    problem_of: Callable[[int], Problem],
    collocation: Collocation,
    structure: Structure,
    n_threads: int,
    options: SolveOptions,
) -> list[CaseResult]:
    """Cases of one unreefed structure by the fast path: their parameter
    vectors (columns of ``P``) and Parameters; ``problem_of(i)``: case i's Problem, made only
    for a case solved again alone."""
    fast = fast_path(structure, collocation)
    tr = fast.transcription
    count = P.shape[1]
    (Q,) = evaluate_columns(fast.newton.per_case, n_threads, P)
    W0, linearised = _predict(fast, params, P, Q, collocation, n_threads, options)
    W, residual, forces = solve_cases(fast.newton, W0, Q, linearised, n_threads)
    tf = W[0]
    final = tr.final_velocity(W, P)
    (checks,) = evaluate_columns(fast.check, n_threads, tf, P)
    accepted = np.flatnonzero((residual < options.batch.accepted) & (tf > 0))
    tolerance = options.tolerance
    peaks = np.full((5, count), np.nan)  # T, F_max, phase, interval, s
    if accepted.size:
        peaks[:, accepted] = np.vstack(
            locate_peaks(tr, W[:, accepted], P[:, accepted], forces[:, accepted], n_threads)
        )
    peak_checks = _peak_checks(tr, P, tf, peaks, accepted, checks, n_threads, tolerance)
    out = []
    for i in range(count):
        check = None
        if residual[i] < options.batch.accepted and tf[i] > 0:  # the accepted cases
            try:
                check = verification_from_march(
                    P[:, i], float(tf[i]), float(final[i]), *checks[:3, i], tolerance
                )
            except RuntimeError:  # CVODES failed where the explicit march was not decisive
                pass
        if check is None or not check.passed or not peak_checks[i].passed:
            out.append(single_result(problem_of(i), collocation, options=options))
            continue
        T_peak, force = float(peaks[0][i]), float(peaks[1][i])
        factor = shock_factor(params[i], force)
        out.append(
            CaseResult(
                status="ok",
                filling_time=float(tf[i]),
                max_force=force,
                time_of_max_force=float(tf[i]) * T_peak,
                final_velocity=float(final[i]),
                opening_shock_factor=float("nan") if factor is None else factor,
                solved_by="Newton",
                verified_by=check.verified_by,
            )
        )
    return out


def _peak_checks(
    tr: Transcription,
    P: np.ndarray,
    tf: np.ndarray,
    peaks: np.ndarray,
    accepted: np.ndarray,
    checks: np.ndarray,
    n_threads: int,
    tolerance: float,
) -> dict[int, PeakVerification]:
    """Each accepted case's check of F_max and its time, by a single solve's rules: a mapped step
    from the verification's march (``checks``) to its time of F_max; a case left undecided alone."""
    n = tr.n_coefficients
    out = {}
    for phase in (0, 1):
        cases = accepted[peaks[2, accepted] == phase]
        if not cases.size:
            continue
        starts = marched_states(checks[:, cases], 1, phase, peaks[0, cases])
        step = peak_step(n, phase, tr.tethered, merged=True)
        (found,) = evaluate_columns(step, n_threads, tf[cases], P[:, cases], peaks[0, cases], *starts)
        for column, i in enumerate(cases):
            T, force, _, interval, s = peaks[:, i]
            at_end = held(tr, phase, int(interval), float(s))
            check = peak_verification_from_march(force, at_end, *found[:, column], tolerance)
            if check is None:
                try:
                    found_at = (float(tf[i]), float(T), phase, float(force), at_end)
                    check = verify_peak(P[:, i], *found_at, tolerance, checks[:, i])
                except RuntimeError:  # CVODES failed: the case goes to IPOPT like any other failure
                    check = PeakVerification(float("inf"), float("inf"))
            out[int(i)] = check
    return out


def _solve_chains(
    problems: list[Problem], structure: Structure, mesh: Collocation, n_threads: int, options: SolveOptions
) -> list[CaseResult]:
    """Chained cases of one structure (reefed, or run past full inflation) by the fast path:
    Newton's steps from the anchor's prediction, each case verified as a single solve is; a case
    that fails solved alone by IPOPT."""
    tr = chain_transcription(structure, mesh)
    P = np.column_stack([problem.staged_vector() for problem in problems])
    params = [problem.parameters() for problem in problems]
    newton = _chain_newton(tr)
    (Q,) = evaluate_columns(newton.per_case, n_threads, P)
    anchor = central_case(P)
    try:
        found = collocate(params[anchor], mesh, options, structure, P[:, anchor])
    except CasadiShockError:
        found = None
    if found is None or found.transcription.identity != tr.identity:  # no anchor on this mesh
        return [single_result(problem, mesh, options=options) for problem in problems]
    linearised = Linearised(tr, found.w, P[:, anchor])
    W0 = linearised.predict(P)
    W, residual, _ = solve_cases(newton, W0, Q, linearised, n_threads)
    out = []
    for i, problem in enumerate(problems):
        verified = None
        if residual[i] < options.batch.accepted and np.all(W[: tr.n_stages, i] > 0):
            try:
                verified = verified_solution(tr, params[i], P[:, i], W[:, i], options.tolerance)
            except CasadiShockError:  # CVODES failed, or the cutters fire too early: alone, in its words
                verified = None
        if verified is None:
            out.append(single_result(problem, mesh, options=options))
        else:
            out.append(solution_result(solution_of(verified, problem.units), "Newton"))
    return out


def _predict(
    fast: FastPath,
    params: list,
    P: np.ndarray,
    Q: np.ndarray,
    collocation: Collocation,
    n_threads: int,
    options: SolveOptions,
) -> tuple[np.ndarray, Linearised | None]:
    """Newton's starts w_0 + dw/dp (p - p_0) from the case nearest the batch's centre (solved by
    Newton from the guess, else IPOPT), and the equations linearised there (Broyden's Jacobian);
    where that case does not solve on this mesh, the transcription's guesses and no linearisation."""
    tr = fast.transcription
    anchor = central_case(P)
    p, q = P[:, anchor], Q[:, anchor : anchor + 1]
    (guess,) = evaluate_dense(initial_guess(tr), p)
    w, residual, _ = solve_cases(fast.newton, guess, q, None, n_threads)
    w = w.ravel()
    if not (residual[0] < options.batch.accepted and w[0] > 0):
        try:
            found = collocate(params[anchor], collocation, options)
        except CasadiShockError:
            found = None
        if found is None or found.transcription.identity != tr.identity:  # no anchor on this mesh
            (W0,) = evaluate_columns(initial_guess(tr), n_threads, P)
            return W0, None
        w = found.w
    linearised = Linearised(tr, w, p)
    return linearised.predict(P), linearised
