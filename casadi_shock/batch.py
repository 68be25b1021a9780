"""Many solves at once: the fast path for sweeps and Monte Carlo batches.

A batch of cases of one polynomial length shares a transcription. One case near the batch's
centre is solved by IPOPT and differentiated, and every case starts from the first-order
prediction that gives. A Newton rootfinder on the same collocation equations (CasADi
``rootfinder`` with the ``newton`` plugin), the CVODES verification and the peak search are each
one CasADi call mapped over the cases with threads, so a case pays no IPOPT call and no Python
loop over its iterations. A case the fast path does not verify (Newton not converged, or its
Eq 27 residual too large) is solved again by :func:`casadi_shock.solve` (IPOPT, the solver of
record); a case that fails there too, or whose inputs are bad, keeps its status and reason.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from casadi_shock import model
from casadi_shock.collocation import Collocation, Transcription, transcription
from casadi_shock.errors import CasadiShockError
from casadi_shock.parameters import SCALARS
from casadi_shock.problem import Problem
from casadi_shock.sensitivity import state_derivatives
from casadi_shock.solver import PEAK_TIE, collocate, locate_peak, solve
from casadi_shock.verify import TOLERANCE, integrators

#: Columns of a case's results.
RESULTS = ("filling_time", "max_force", "time_of_max_force", "final_velocity", "opening_shock_factor")
#: Threads of the mapped CasADi calls.
THREADS = 2
#: Newton's convergence: the collocation equations' largest residual; a case whose residual stays
#: above ACCEPTED goes to IPOPT.
NEWTON_TOLERANCE = 1e-10
ACCEPTED = 1e-8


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
    fallback: bool = False  # solved by IPOPT after the fast path did not verify it


@functools.lru_cache(maxsize=8)
def _fast(collocation: Collocation, n_coefficients: int) -> tuple[Transcription, ca.Function]:
    tr = transcription(collocation, n_coefficients)
    w, p = tr.nlp["x"], tr.nlp["p"]
    newton = ca.rootfinder(
        "newton",
        "newton",
        {"x": w, "p": p, "g": tr.residuals(w, p)},
        {"linear_solver": "csparse", "abstol": NEWTON_TOLERANCE, "max_iter": 20, "error_on_fail": False},
    )
    return tr, newton


def solve_many(problems: list[Problem], collocation: Collocation | None = None) -> list[CaseResult]:
    """Solve valid problems of a batch; the results in the same order."""
    collocation = collocation or Collocation()
    results: list[CaseResult | None] = [None] * len(problems)
    groups: dict[int, list[int]] = {}
    for index, problem in enumerate(problems):
        groups.setdefault(problem.parameters().n_coefficients(), []).append(index)
    for n, indices in groups.items():
        for index, result in zip(indices, _solve_group([problems[i] for i in indices], collocation, n)):
            results[index] = result
    return results


def _solve_group(problems: list[Problem], collocation: Collocation, n: int) -> list[CaseResult]:
    tr, newton = _fast(collocation, n)
    count = len(problems)
    params = [problem.parameters() for problem in problems]
    P = np.column_stack([par.vector(n) for par in params])
    W = np.asarray(newton.map(count, "thread", THREADS)(_predict(tr, params, P, collocation), P))
    residual = np.max(np.abs(np.asarray(tr.residuals.map(count, "thread", THREADS)(W, P))), axis=0)
    residual[~np.all(np.isfinite(W), axis=0)] = np.inf
    tf = W[0]
    end = tr.layouts[1]
    final = W[end.offset + end.size - end.phase.n_states]  # scaled v at T = 1
    velocity = P[SCALARS.index("velocity")]
    checked = _verify_many(P, n, tf, count)
    peaks = _peaks(tr, W, P)
    out = []
    for i, problem in enumerate(problems):
        good = residual[i] < ACCEPTED and tf[i] > 0 and checked is not None
        if good:
            continuity, v_end = checked[0][i], checked[1][i]
            mismatch = abs(v_end - final[i] * velocity[i]) / velocity[i]
            good = abs(continuity) <= TOLERANCE and mismatch <= TOLERANCE
        if not good:
            out.append(_fallback(problem, collocation))
            continue
        T_peak, force = peaks[i] if peaks[i] is not None else _peak_of(locate_peak(tr, W[:, i], P[:, i]))
        drag = model.steady_drag_area(params[i])
        factor = model.opening_shock_factor(params[i], force) if drag else float("nan")
        out.append(
            CaseResult(
                status="ok",
                filling_time=float(tf[i]),
                max_force=force,
                time_of_max_force=float(tf[i]) * T_peak,
                final_velocity=float(final[i] * velocity[i]),
                opening_shock_factor=float(factor),
            )
        )
    return out


def _peak_of(peak) -> tuple[float, float]:
    return peak.T, peak.force


def _peaks(tr: Transcription, W: np.ndarray, P: np.ndarray) -> list[tuple[float, float] | None]:
    """(T, F_max) of every case, as :func:`locate_peak` finds them, in a few mapped calls.

    The highest node of each case is refined by the mapped Newton steps on its interval. A case
    where another local maximum comes within PEAK_TIE of it, or whose refinement stops at the end
    of an interval inside a phase (the maximum may lie in the next), is left as None, for
    :func:`locate_peak` itself.
    """
    count = W.shape[1]
    forces = np.asarray(tr.node_force_function.map(count, "thread", THREADS)(W, P))
    first = tr.layouts[0].intervals * len(tr.basis.tau) + 1
    ordered = np.sort(forces, axis=0)
    best = np.argmax(forces, axis=0)
    local = (forces >= np.roll(forces, 1, axis=0)) & (forces >= np.roll(forces, -1, axis=0))
    runner_up = np.where(local & (np.arange(len(forces))[:, None] != best), forces, -np.inf).max(axis=0)
    tie = runner_up >= ordered[-1] * (1 - PEAK_TIE)
    out: list[tuple[float, float] | None] = [None] * count
    for phase in (0, 1):
        offset = 0 if phase == 0 else first
        mine = np.flatnonzero(~tie & ((best < first) if phase == 0 else (best >= first)))
        if mine.size == 0:
            continue
        positions = [tr.node_position(phase, int(best[i] - offset)) for i in mine]
        k = np.array([position[0] for position in positions])
        s = np.array([position[1] for position in positions])
        layout = tr.layouts[phase]
        Z = np.hstack([layout.nodes(W[:, i])[kk].T for i, kk in zip(mine, k)])
        s_end, T, F = (
            np.asarray(v).ravel()
            for v in tr.newton[phase].map(mine.size, "thread", THREADS)(s, Z, k, W[0, mine], P[:, mine])
        )
        for j, i in enumerate(mine):
            inner_end = (s_end[j] == 0.0 and k[j] > 0) or (s_end[j] == 1.0 and k[j] < layout.intervals - 1)
            if not inner_end:
                out[i] = (float(T[j]), float(F[j]))
    return out


def _predict(tr: Transcription, params: list, P: np.ndarray, collocation: Collocation) -> np.ndarray:
    """Newton's starting points: a first-order prediction from the case nearest the batch's centre.

    That case is solved (IPOPT) and differentiated (implicit function theorem); every other case
    starts at w_0 + dw/dp (p - p_0), a few Newton steps from its solution. Where the anchor does
    not solve, the transcription's own initial guesses are used.
    """
    scale = np.abs(P).max(axis=1, keepdims=True) + 1e-300
    centre = P.mean(axis=1, keepdims=True)
    anchor = int(np.argmin(np.sum(((P - centre) / scale) ** 2, axis=0)))
    try:
        found = collocate(params[anchor], collocation)
    except CasadiShockError:
        return np.asarray(tr.guess.map(P.shape[1], "thread", THREADS)(P))
    return found.w[:, None] + state_derivatives(found) @ (P - P[:, [anchor]])


def _verify_many(P: np.ndarray, n: int, tf: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray] | None:
    """CVODES at each case's t_f: (Eq 27 residual, v(1)) per case; None if CVODES failed."""
    drag_only, inflation = integrators(n)
    params = np.vstack([tf, P])
    start = P[[SCALARS.index("velocity"), SCALARS.index("angle")]]
    try:
        end_drag = np.asarray(drag_only.map(count, "thread", THREADS)(x0=start, p=params)["xf"])
        x0 = np.vstack([end_drag, np.zeros(count)])
        end = np.asarray(inflation.map(count, "thread", THREADS)(x0=x0, p=params)["xf"])
    except RuntimeError:
        return None
    return end[2] - 1.0, end[0]


def _fallback(problem: Problem, collocation: Collocation) -> CaseResult:
    try:
        solution = solve(problem, collocation)
    except CasadiShockError as error:
        return CaseResult(status="solver failed", reason=str(error))
    factor = solution.opening_shock_factor
    return CaseResult(
        status="ok",
        filling_time=solution.filling_time,
        max_force=solution.max_force,
        time_of_max_force=solution.time_of_max_force,
        final_velocity=solution.final_velocity,
        opening_shock_factor=float("nan") if factor is None else factor,
        fallback=True,
    )
