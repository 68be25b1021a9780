"""Many solves at once: the fast path for sweeps and Monte Carlo batches.

A batch of cases of one polynomial length shares a transcription. One case near the batch's
centre is solved (Newton from the transcription's guess, IPOPT where that fails) and
differentiated, and every case starts from the first-order prediction that gives. Then each
case pays no IPOPT call and no Python loop over its iterations: chord steps with the anchor's
Jacobian and Newton for the few not yet converged (:mod:`casadi_shock.numerics.newton`), the
verification's explicit march and the peak search are each a CasADi call mapped over the cases
with threads, their matrices written straight into numpy arrays.

A case the fast path does not verify (Newton not converged, or its Eq 27 residual too large) is
solved again by :func:`casadi_shock.solve` (IPOPT, the solver of record); a case that fails there
too, or whose inputs are bad, keeps its status and reason.
"""

from __future__ import annotations

import functools
import os
import sys
import threading
from dataclasses import dataclass, field

import numpy as np

from casadi_shock.errors import CasadiShockError, ProblemError
from casadi_shock.numerics.buffers import evaluate_dense
from casadi_shock.numerics.guess import initial_guess
from casadi_shock.numerics.implicit import Linearised
from casadi_shock.numerics.mapped import evaluate_columns
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.numerics.newton import NewtonFunctions, newton_functions, solve_cases
from casadi_shock.numerics.peaks import held, locate_peaks
from casadi_shock.numerics.transcription import Transcription, transcription
from casadi_shock.problem.problem import Problem
from casadi_shock.solver.single import collocate, solve
from casadi_shock.solver.solution import shock_factor
from casadi_shock.solver.staged_results import stage_results
from casadi_shock.solver.verification import (
    PeakVerification,
    explicit_check,
    peak_march,
    peak_verification_from_march,
    verification_from_march,
    verify_peak,
)

#: Threads of the mapped CasADi calls; None: the CPUs this process may use, or one on a Dask
#: worker, whose own threads already solve chunks side by side.
THREADS: int | None = None
#: A case whose collocation equations' largest residual stays above this goes to IPOPT.
ACCEPTED = 1e-8
#: A group of fewer cases than this is solved case by case (``solve``, IPOPT) where this
#: process has not built the group's fast path yet: the build (about 1 s here) costs more than
#: it saves on so few (cold, a sweep of 10 cases took 1.42 s by the fast path and 0.61 s by
#: single solves, of 200 cases 1.60 s and 1.42 s, of 400 cases 1.73 s and 2.36 s).
SINGLE_SOLVES_BELOW = 200


@dataclass(frozen=True)
class CaseResult:
    """One case of a batch: its results, or why there are none."""

    status: str  # "ok", "bad input" or "solver failed"
    reason: str = ""
    filling_time: float = float("nan")
    max_force: float = float("nan")
    time_of_max_force: float = float("nan")
    final_velocity: float = float("nan")
    opening_shock_factor: float = float("nan")
    #: "Newton" (the fast path), "IPOPT" (after the fast path did not verify it), "IPOPT (single)"
    #: (a batch too small to build the fast path for: SINGLE_SOLVES_BELOW) or "IPOPT (reefed)"
    #: (a reefed opening, solved case by case)
    solved_by: str = ""
    verified_by: str = ""  # "DOP853" or "CVODES": the integrator that decided the verification
    #: A reefed case's results per stage, named as its sensitivities name them
    #: ("disreef.max_force", "reefed_1.filling_time", ...).
    stages: dict = field(default_factory=dict)

    @property
    def fallback(self) -> bool:
        return self.solved_by == "IPOPT"  # a reefed case has no fast path to fall back from


class FastPath:
    """The mapped Functions of one transcription, built once: see the module's docstring."""

    def __init__(self, collocation: Collocation, n_coefficients: int, tethered: bool = False) -> None:
        tr = transcription(collocation, n_coefficients, tethered)
        self.transcription = tr
        self.newton: NewtonFunctions = newton_functions(tr)  # compiled where the cache holds them
        self.check = explicit_check(n_coefficients, 1, tethered, merged=True)


def threads() -> int:
    """How many threads a mapped call uses: see :data:`THREADS`."""
    if THREADS is not None:
        return THREADS
    # a Dask worker has imported distributed; importing it to ask took 0.8 s of a cold sweep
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


def fast_path(collocation: Collocation, n_coefficients: int, tethered: bool = False) -> FastPath:
    """The fast path of a discretisation, polynomial length and kind of load, built once per
    process (by one thread: chunks solved side by side wait for it)."""
    with _BUILDING:
        return _fast_path(collocation, n_coefficients, tethered)


@functools.lru_cache(maxsize=8)
def _fast_path(collocation: Collocation, n_coefficients: int, tethered: bool) -> FastPath:
    built = FastPath(collocation, n_coefficients, tethered)
    _BUILT.add((collocation, n_coefficients, tethered))
    return built


_BUILDING = threading.Lock()


#: The (collocation, n_coefficients, tethered) whose fast path this process has built.
_BUILT: set[tuple[Collocation, int, bool]] = set()


def solve_many(
    problems: list[Problem],
    collocation: Collocation | None = None,
    batch: int | None = None,
    n_threads: int | None = None,
) -> list[CaseResult]:
    """Solve valid problems of a batch; the results in the same order. ``batch``: the size of
    the whole batch these are part of (a chunk of it), by which it is small (default: these);
    ``n_threads``: the threads of its mapped calls (default: :func:`threads`)."""
    collocation = collocation or Collocation()
    n_threads = threads() if n_threads is None else n_threads
    results: list[CaseResult | None] = [None] * len(problems)
    groups: dict[tuple[int, bool], list[int]] = {}
    for index, problem in enumerate(problems):
        if problem.reefing:  # a reefed opening has no fast path: each case is a single solve
            results[index] = _fallback(problem, collocation, solved_by="IPOPT (reefed)")
            continue
        groups.setdefault((problem.parameters().n_coefficients(), problem.load.tethered), []).append(index)
    for (n, tethered), indices in groups.items():
        group = [problems[i] for i in indices]
        small = (len(group) if batch is None else batch) < SINGLE_SOLVES_BELOW
        if small and (collocation, n, tethered) not in _BUILT:
            solved = [_fallback(problem, collocation, solved_by="IPOPT (single)") for problem in group]
        else:
            solved = _solve_group(group, collocation, n, tethered, n_threads)
        for index, result in zip(indices, solved):
            results[index] = result
    return results


def _solve_group(
    problems: list[Problem], collocation: Collocation, n: int, tethered: bool, n_threads: int
) -> list[CaseResult]:
    fast = fast_path(collocation, n, tethered)
    tr = fast.transcription
    count = len(problems)
    params = [problem.parameters() for problem in problems]
    P = np.column_stack([par.vector(n) for par in params])
    (Q,) = evaluate_columns(fast.newton.per_case, n_threads, P)
    W0, linearised = _predict(fast, params, P, Q, collocation, n_threads)
    W, residual, forces = solve_cases(fast.newton, W0, Q, linearised, n_threads)
    tf = W[0]
    final = tr.final_velocity(W, P)
    (checks,) = evaluate_columns(fast.check, n_threads, tf, P)
    accepted = np.flatnonzero((residual < ACCEPTED) & (tf > 0))
    peaks = np.full((5, count), np.nan)  # T, F_max, phase, interval, s
    if accepted.size:
        peaks[:, accepted] = np.vstack(
            locate_peaks(tr, W[:, accepted], P[:, accepted], forces[:, accepted], n_threads)
        )
    peak_checks = _peak_checks(tr, P, tf, peaks, accepted, n_threads)
    out = []
    for i, problem in enumerate(problems):
        check = None
        if residual[i] < ACCEPTED and tf[i] > 0:  # the accepted cases
            try:
                check = verification_from_march(P[:, i], n, float(tf[i]), float(final[i]), *checks[:, i])
            except RuntimeError:  # CVODES failed where the explicit march was not decisive
                pass
        if check is None or not check.passed or not peak_checks[i].passed:
            out.append(_fallback(problem, collocation))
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
    tr: Transcription, P: np.ndarray, tf: np.ndarray, peaks: np.ndarray, accepted: np.ndarray, n_threads: int
) -> dict[int, PeakVerification]:
    """Each accepted case's check of F_max and its time against the re-integrated motion, by the
    rules of a single solve: the marches mapped over the cases, and a case they leave undecided
    checked again on its own."""
    n = tr.n_coefficients
    out = {}
    for phase in (0, 1):
        cases = accepted[peaks[2, accepted] == phase]
        if not cases.size:
            continue
        march = peak_march(n, phase, 1, tr.tethered, merged=True)
        (found,) = evaluate_columns(march, n_threads, tf[cases], P[:, cases], peaks[0, cases])
        for column, i in enumerate(cases):
            T, force, _, interval, s = peaks[:, i]
            at_end = held(tr, phase, int(interval), float(s))
            check = peak_verification_from_march(force, at_end, *found[:, column])
            if check is None:
                try:
                    check = verify_peak(P[:, i], n, float(tf[i]), float(T), phase, float(force), at_end)
                except RuntimeError:  # CVODES failed: the case goes to IPOPT like any other failure
                    check = PeakVerification(float("inf"), float("inf"))
            out[int(i)] = check
    return out


def _predict(
    fast: FastPath, params: list, P: np.ndarray, Q: np.ndarray, collocation: Collocation, n_threads: int
) -> tuple[np.ndarray, Linearised | None]:
    """Newton's starting points, a first-order prediction from the case nearest the batch's
    centre, and the equations linearised at that case (the Jacobian of Broyden's steps).

    That case is solved (Newton from the transcription's guess, or IPOPT where Newton does not
    get there) and differentiated (implicit function theorem); every other case starts at
    w_0 + dw/dp (p - p_0), a few steps from its solution. Where the anchor does not solve, the
    transcription's own initial guesses are used, and there is no linearisation.
    """
    tr = fast.transcription
    scale = np.abs(P).max(axis=1, keepdims=True) + 1e-300
    centre = P.mean(axis=1, keepdims=True)
    anchor = int(np.argmin(np.sum(((P - centre) / scale) ** 2, axis=0)))
    p, q = P[:, anchor], Q[:, anchor : anchor + 1]
    (guess,) = evaluate_dense(initial_guess(tr), p)
    w, residual, _ = solve_cases(fast.newton, guess, q, None, n_threads)
    w = w.ravel()
    if not (residual[0] < ACCEPTED and w[0] > 0):
        try:
            w = collocate(params[anchor], collocation).w
        except CasadiShockError:
            (W0,) = evaluate_columns(initial_guess(tr), n_threads, P)
            return W0, None
    linearised = Linearised(tr, w, p)
    # not P @ S: numpy's BLAS would wake threads that spin on into the batch's own (Linearised)
    return w[:, None] + np.einsum("ij,jk->ik", linearised.derivatives(), P - p[:, None]), linearised


def _fallback(problem: Problem, collocation: Collocation, solved_by: str = "IPOPT") -> CaseResult:
    try:
        solution = solve(problem, collocation)
    except ProblemError as error:  # a reefed case whose cutters fire before its stage has filled
        return CaseResult(status="bad input", reason=str(error))
    except CasadiShockError as error:
        return CaseResult(status="solver failed", reason=str(error))
    except (ArithmeticError, ValueError) as error:  # numbers no case should reach: one case, not the batch
        return CaseResult(status="solver failed", reason=f"{type(error).__name__}: {error}")
    factor = solution.opening_shock_factor
    return CaseResult(
        status="ok",
        filling_time=solution.filling_time,
        max_force=solution.max_force,
        time_of_max_force=solution.time_of_max_force,
        final_velocity=solution.final_velocity,
        opening_shock_factor=float("nan") if factor is None else factor,
        solved_by=solved_by,
        verified_by=solution.solver.verified_by,
        stages=stage_results(solution.stages),
    )
