"""The collocation against an independent solver (scipy's DOP853 and a root finder on t_f).

Every problem file of ``problems/`` with every published combination: t_f and F_max agree to a
relative 1e-7, as do the time of F_max (relative to t_f) and v at T = 1.
"""

from __future__ import annotations

import functools

import pytest

from casadi_shock import load_problem, solve
from tests.conftest import PROBLEM_FILES, reference_case
from tests.reference_solver import reference_solve

RELATIVE = 1e-7


@functools.lru_cache(maxsize=None)
def reference(path, combination):
    params = load_problem(path).with_combination(combination).parameters()
    return reference_solve(reference_case(params))


@pytest.mark.parametrize("path", PROBLEM_FILES, ids=[p.stem for p in PROBLEM_FILES])
def test_collocation_matches_the_reference_solver(path, combination):
    expected = reference(path, combination)
    solution = solve(load_problem(path).with_combination(combination))
    assert solution.filling_time == pytest.approx(expected["filling_time"], rel=RELATIVE)
    assert solution.max_force == pytest.approx(expected["max_force"], rel=RELATIVE)
    assert solution.final_velocity == pytest.approx(expected["final_velocity"], rel=RELATIVE)
    assert solution.opening_shock_factor == pytest.approx(expected["opening_shock_factor"], rel=RELATIVE)
    lag = abs(solution.time_of_max_force - expected["time_of_max_force"]) / expected["filling_time"]
    assert lag < 10 * RELATIVE


def test_force_history_matches_the_reference_between_nodes(g12d_path):
    path = g12d_path
    expected = reference(path, 11)["history"]
    history = solve(load_problem(path)).history
    inflating = history.T > 0.15
    for T, force, velocity in zip(
        history.T[inflating], history.force[inflating], history.velocity[inflating]
    ):
        truth = expected(T)
        assert force == pytest.approx(truth["force"], rel=RELATIVE)
        assert velocity == pytest.approx(truth["v"], rel=RELATIVE)
