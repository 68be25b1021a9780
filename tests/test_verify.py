"""The verification's explicit tier (DOP853 in fixed steps) against CVODES, and its hand-over."""

from __future__ import annotations

import numpy as np
import pytest

from casadi_shock import load_problem, solve
from casadi_shock.parameters import SCALARS
from casadi_shock.verify import TOLERANCE, decide, explicit_check, integrate
from tests.conftest import ROOT


@pytest.fixture
def g12d_parameters():
    problem = load_problem(ROOT / "problems" / "g12d-64ft-205fps.toml")
    params = problem.parameters()
    solution = solve(problem)
    return params.vector(), params.n_coefficients(), solution.filling_time, solution.final_velocity


def test_the_explicit_march_agrees_with_cvodes_within_its_bound(problem, combination):
    params = problem.with_combination(combination).parameters()
    n = params.n_coefficients()
    p = params.vector(n)
    tf = solve(problem.with_combination(combination)).filling_time
    continuity, velocity, bound = np.asarray(explicit_check(n)(tf, p)).ravel()
    v, _, Q = integrate(p, n, tf)[:, -1]  # CVODES, Adams, 1e-10
    difference = max(abs(continuity + 1 - Q), abs(velocity - v) / p[SCALARS.index("velocity")])
    assert difference < 1e-8
    # the bound (the gap to half as many steps) covers the finer march's error, and decides
    assert difference <= bound < TOLERANCE / 2


def test_a_march_that_cannot_decide_hands_over_to_cvodes(g12d_parameters):
    p, n, tf, final = g12d_parameters
    continuity, velocity, _ = np.asarray(explicit_check(n)(tf, p)).ravel()
    decided = decide(p, n, tf, final, continuity, velocity, 1e-9)
    assert decided.method == "DOP853" and decided.passed
    # a bound as wide as the tolerance decides nothing: CVODES does, and finds the same
    handed = decide(p, n, tf, final, continuity, velocity, TOLERANCE)
    assert handed.method == "CVODES" and handed.passed
    assert handed.final_velocity == pytest.approx(decided.final_velocity, rel=1e-9)
    # a residual beyond the tolerance by more than the bound is a decided failure
    failed = decide(p, n, tf, final, continuity + 3 * TOLERANCE, velocity, TOLERANCE)
    assert failed.method == "DOP853" and not failed.passed
