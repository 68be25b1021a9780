"""One case of a batch: its results, or why there are none; and a case solved alone as one."""

from __future__ import annotations

from dataclasses import dataclass, field

from casadi_shock.errors import CasadiShockError, ProblemError
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.problem.problem import Problem
from casadi_shock.solver.options import SolveOptions
from casadi_shock.solver.single import solve_case
from casadi_shock.solver.solution import Solution, stage_results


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
    #: "Newton" (the fast path), "IPOPT" (after the fast path did not verify it) or "IPOPT
    #: (single)" (a batch too small to build the fast path for: ``BatchOptions.single_solves_below``)
    solved_by: str = ""
    verified_by: str = ""  # "DOP853" or "CVODES": the integrator that decided the verification
    #: A reefed case's results per stage, named as its sensitivities name them
    #: ("disreef.max_force", "reefed_1.filling_time", ...).
    stages: dict = field(default_factory=dict)

    @property
    def fallback(self) -> bool:
        return self.solved_by == "IPOPT"


def single_result(
    problem: Problem, collocation: Collocation, solved_by: str = "IPOPT", options: SolveOptions | None = None
) -> CaseResult:
    """A case solved alone by IPOPT (:func:`~casadi_shock.solver.single.solve_case`) as a batch's
    result, its failure too."""
    try:
        solution = solve_case(problem, collocation, options)
    except ProblemError as error:  # a reefed case whose cutters fire before its stage has filled
        return CaseResult(status="bad input", reason=str(error))
    except CasadiShockError as error:
        return CaseResult(status="solver failed", reason=str(error))
    except (ArithmeticError, ValueError) as error:  # numbers no case should reach: one case, not the batch
        return CaseResult(status="solver failed", reason=f"{type(error).__name__}: {error}")
    return solution_result(solution, solved_by)


def solution_result(solution: Solution, solved_by: str) -> CaseResult:
    """A verified solution as a batch's result."""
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
