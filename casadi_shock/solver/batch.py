"""Many solves at once: the fast path for sweeps and Monte Carlo batches.

A batch of cases of one polynomial length shares a transcription. One case near the batch's
centre is solved (Newton from the transcription's guess, IPOPT where that fails) and
differentiated, and every case starts from the first-order prediction that gives. Then each
case pays no IPOPT call and no Python loop over its iterations: PLAIN_NEWTON_STEPS Newton steps
on the same collocation equations (sparse QR), CasADi's ``fast_newton`` rootfinder for the few
not yet converged, the verification's explicit march and the peak search are each one CasADi
call mapped over the cases with threads, and the cases' decision vectors stay in CasADi between
the calls.

For the Newton steps the collocation equations are rewritten, once, by CasADi's
``extract_parametric``: the parts that depend on a case's numbers only (the polynomials at the
nodes, V_max, the masses' scales) are evaluated once per case instead of once per iteration.
The equations are the same; only the order of evaluation changes.

A case the fast path does not verify (Newton not converged, or its Eq 27 residual too large) is
solved again by :func:`casadi_shock.solve` (IPOPT, the solver of record); a case that fails there
too, or whose inputs are bad, keeps its status and reason.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from casadi_shock.errors import CasadiShockError, ProblemError
from casadi_shock.numerics.compiled import compiled_together
from casadi_shock.numerics.guess import initial_guess
from casadi_shock.numerics.implicit import implicit_derivatives
from casadi_shock.numerics.mapped import mapped
from casadi_shock.numerics.mesh import Collocation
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
#: Newton's convergence: the collocation equations' largest residual; a case whose residual stays
#: above ACCEPTED goes to IPOPT.
NEWTON_TOLERANCE = 1e-10
ACCEPTED = 1e-8
#: Newton steps every case takes from its prediction before its residual is looked at.
PLAIN_NEWTON_STEPS = 2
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
        # compiled where the cache holds them: then nothing is built here
        identity = (*tr.identity, PLAIN_NEWTON_STEPS, NEWTON_TOLERANCE)
        self.case, self.finish = compiled_together(
            ("case", "finish"), lambda: _newton_functions(tr), *identity
        )
        self.check = explicit_check(n_coefficients, 1, tethered, merged=True)
        self._predictions: dict[int, ca.Function] = {}

    def prediction(self, count: int) -> ca.Function:
        """(P, dw/dp, w_0, p_0) -> w_0 + dw/dp (P - p_0) for ``count`` cases at once."""
        if count not in self._predictions:
            n_w, n_p = self.transcription.n_variables, self.transcription.n_parameters
            P, S = ca.MX.sym("P", n_p, count), ca.MX.sym("S", n_w, n_p)
            w, p = ca.MX.sym("w", n_w), ca.MX.sym("p", n_p)
            predicted = ca.repmat(w, 1, count) + ca.mtimes(S, P - ca.repmat(p, 1, count))
            self._predictions[count] = ca.Function("prediction", [P, S, w, p], [predicted])
        return self._predictions[count]

    def mapped(self, name: str, count: int) -> ca.Function:
        """``case``, ``finish`` or ``check`` mapped over ``count`` cases on :func:`threads` threads."""
        return mapped(getattr(self, name), count, threads())


def _newton_functions(tr: Transcription) -> tuple[ca.Function, ca.Function]:
    """One case's ``case`` and ``finish``: (w_0, p) -> (w, largest residual, sum of |residuals|,
    Eq 28 at the nodes). ``case`` takes PLAIN_NEWTON_STEPS plain steps (a prediction from a near
    case needs no more), ``finish`` iterates to NEWTON_TOLERANCE for the few that do."""
    w, p = tr.nlp["x"], tr.nlp["p"]
    (g, forces), symbols, parametric = ca.extract_parametric(
        ca.cse([tr.residuals(w, p), tr.node_force_function(w, p)]), p, {"extract_trivial": True}
    )
    q = ca.vertcat(*symbols)
    options = {"abstol": NEWTON_TOLERANCE, "abstolStep": 0.0, "max_iter": 20, "error_on_fail": False}
    newton = ca.rootfinder("newton", "fast_newton", {"x": w, "p": q, "g": g}, options)
    # |g|_inf drops NaNs: the sum of |g| says whether every equation is finite
    after = ca.Function("after", [w, q], [ca.norm_inf(g), ca.sum1(ca.fabs(g)), forces])
    step_parts = ca.Function("step_parts", [w, q], ca.cse([g, ca.jacobian(g, w)]))
    w0, pm = ca.MX.sym("w0", w.shape[0]), ca.MX.sym("p", p.shape[0])
    qm = ca.Function("per_case", [p], [ca.cse(ca.vertcat(*parametric))])(pm)
    stepped = w0
    for _ in range(PLAIN_NEWTON_STEPS):
        residual, jacobian = step_parts(stepped, qm)
        stepped = stepped - ca.solve(jacobian, residual, "qr")
    solved = newton(w0, qm)
    return (
        ca.Function("case", [w0, pm], [stepped, *after(stepped, qm)]),
        ca.Function("finish", [w0, pm], [solved, *after(solved, qm)]),
    )


def threads() -> int:
    """How many threads a mapped call uses: see :data:`THREADS`."""
    if THREADS is not None:
        return THREADS
    try:
        from distributed import get_worker

        get_worker()
        return 1
    except (ImportError, ValueError):  # not on a Dask worker
        pass
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # no affinity on this platform
        return os.cpu_count() or 1


@functools.lru_cache(maxsize=8)
def fast_path(collocation: Collocation, n_coefficients: int, tethered: bool = False) -> FastPath:
    """The fast path of a discretisation, polynomial length and kind of load, built once per
    process."""
    built = FastPath(collocation, n_coefficients, tethered)
    _BUILT.add((collocation, n_coefficients, tethered))
    return built


#: The (collocation, n_coefficients, tethered) whose fast path this process has built.
_BUILT: set[tuple[Collocation, int, bool]] = set()


def solve_many(
    problems: list[Problem], collocation: Collocation | None = None, batch: int | None = None
) -> list[CaseResult]:
    """Solve valid problems of a batch; the results in the same order. ``batch``: the size of
    the whole batch these are part of (a chunk of it), by which it is small (default: these)."""
    collocation = collocation or Collocation()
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
            solved = _solve_group(group, collocation, n, tethered)
        for index, result in zip(indices, solved):
            results[index] = result
    return results


def _solve_group(
    problems: list[Problem], collocation: Collocation, n: int, tethered: bool
) -> list[CaseResult]:
    fast = fast_path(collocation, n, tethered)
    tr = fast.transcription
    count = len(problems)
    params = [problem.parameters() for problem in problems]
    P = np.column_stack([par.vector(n) for par in params])
    P_dm = ca.DM(P)
    W, residual, forces = _newton(fast, _predict(fast, params, P, P_dm, collocation), P_dm)
    tf = W[0]
    final = tr.final_velocity(W, P)
    checks = np.asarray(fast.mapped("check", count)(ca.DM(tf).T, P_dm))
    accepted = np.flatnonzero((residual < ACCEPTED) & (tf > 0))
    peaks = np.full((5, count), np.nan)  # T, F_max, phase, interval, s
    if accepted.size:
        peaks[:, accepted] = np.vstack(
            locate_peaks(tr, W[:, accepted], P[:, accepted], forces[:, accepted], threads())
        )
    peak_checks = _peak_checks(tr, P, P_dm, tf, peaks, accepted)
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
    tr: Transcription, P: np.ndarray, P_dm: ca.DM, tf: np.ndarray, peaks: np.ndarray, accepted: np.ndarray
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
        columns = cases.tolist()
        march = mapped(peak_march(n, phase, 1, tr.tethered, merged=True), len(cases), threads())
        found = np.asarray(march(ca.DM(tf[cases]).T, P_dm[:, columns], ca.DM(peaks[0, cases]).T))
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


def _newton(fast: FastPath, W0: ca.DM, P_dm: ca.DM) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every case's solution, its largest residual (inf where anything is not finite) and Eq 28
    at its nodes: PLAIN_NEWTON_STEPS steps for all, then Newton on to NEWTON_TOLERANCE for those not
    there yet. A case whose steps blew up is left so (inf), for IPOPT: Newton again from the
    same start would take the same steps."""
    W_dm, *rest = fast.mapped("case", P_dm.shape[1])(W0, P_dm)
    W = np.asarray(W_dm)
    residual, forces = _residual(W, *rest), np.asarray(rest[2])
    more = np.flatnonzero(np.isfinite(residual) & (residual >= NEWTON_TOLERANCE))
    if more.size:
        found_W, *found = fast.mapped("finish", more.size)(W_dm[:, more.tolist()], P_dm[:, more.tolist()])
        W[:, more] = np.asarray(found_W)
        residual[more], forces[:, more] = _residual(W[:, more], *found), np.asarray(found[2])
    return W, residual, forces


def _residual(W: np.ndarray, largest: ca.DM, total: ca.DM, forces: ca.DM) -> np.ndarray:
    """The largest residual of each case, inf where W, a residual or a node force is not finite."""
    residual = np.asarray(largest).ravel()
    finite = np.isfinite(np.asarray(total).ravel()) & np.all(np.isfinite(W), axis=0)
    residual[~(finite & np.all(np.isfinite(np.asarray(forces)), axis=0))] = np.inf
    return residual


def _predict(fast: FastPath, params: list, P: np.ndarray, P_dm: ca.DM, collocation: Collocation) -> ca.DM:
    """Newton's starting points: a first-order prediction from the case nearest the batch's centre.

    That case is solved (Newton from the transcription's guess, or IPOPT where Newton does not
    get there) and differentiated (implicit function theorem); every other case starts at
    w_0 + dw/dp (p - p_0), a few Newton steps from its solution. Where the anchor does not solve,
    the transcription's own initial guesses are used.
    """
    tr = fast.transcription
    count = P.shape[1]
    scale = np.abs(P).max(axis=1, keepdims=True) + 1e-300
    centre = P.mean(axis=1, keepdims=True)
    anchor = int(np.argmin(np.sum(((P - centre) / scale) ** 2, axis=0)))
    p = P[:, anchor]
    w, *rest = fast.mapped("finish", 1)(initial_guess(tr)(p), p)
    w = np.asarray(w)
    residual = _residual(w, *rest)[0]
    w = w.ravel()
    if not (residual < ACCEPTED and w[0] > 0):
        try:
            w = collocate(params[anchor], collocation).w
        except CasadiShockError:
            return mapped(initial_guess(tr), count, threads())(P_dm)
    return fast.prediction(count)(P_dm, implicit_derivatives(tr, w, p), w, p)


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
