"""Compiling the Functions that the solves, batches and sensitivities of some problems evaluate:
see :mod:`casadi_shock.numerics.compiled`."""

from __future__ import annotations

import os

from casadi_shock.analysis.sensitivity import sensitivities
from casadi_shock.numerics import compiled
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.problem.problem import Problem
from casadi_shock.solver import batch
from casadi_shock.solver.single import as_problem, solve


def compile_solvers(
    problems: list[Problem | str | os.PathLike] | Problem | str | os.PathLike,
    collocation: Collocation | None = None,
    jobs: int | None = None,
) -> list[tuple[str, float]]:
    """Compile, into the cache, the Functions that a single solve, a batch and the sensitivities
    of each problem (or of the one given) evaluate most (IPOPT's equations, the guess, the
    verification's marches, the peak search, a batch's Newton steps, the implicit function
    theorem's Jacobians); the Functions compiled with the seconds each took (none where all were
    there).

    Each problem is solved once, twice as a batch and once for its sensitivities, to find which
    Functions those are, and they are compiled before the next problem's. Later processes load
    them; see :mod:`casadi_shock.numerics.compiled`. Raises RuntimeError (before any solve) where
    there is no cache folder or C compiler, or where a compile fails, and what a solve raises."""
    if isinstance(problems, (Problem, str, os.PathLike)):  # one problem, not its path's letters
        problems = [problems]
    compiled.check_compilable()
    done = []
    for given in problems:
        problem = as_problem(given)
        solve(problem, collocation)
        if not problem.reefing:  # a reefed batch is single solves
            batch.solve_many([problem, problem], collocation, batch=batch.SINGLE_SOLVES_BELOW)
            sensitivities(problem, collocation=collocation).force_history  # and the history's
        done += compiled.compile_wanted(jobs)
    return done
