"""The verification's explicit tier (DOP853 in fixed steps) against CVODES, and its hand-over."""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np
import pytest

import casadi_shock as cs
from casadi_shock import solve
from casadi_shock.numerics.dop853 import trail
from casadi_shock.physics import phases
from casadi_shock.physics.parameters import SCALARS, Parameters
from casadi_shock.solver.verification import (
    STEPS,
    TOLERANCE,
    explicit_check,
    integrate,
    verification_from_march,
)
from tests.conftest import ROOT, reference_case
from tests.reference_solver import reference_solve


@pytest.fixture
def g12d_parameters(g12d_problem):
    problem = g12d_problem
    params = problem.parameters()
    solution = solve(problem)
    return params.vector(), params.n_coefficients(), solution.filling_time, solution.final_velocity


def test_the_explicit_march_agrees_with_cvodes_and_its_bound_covers_its_error(problem, combination):
    params = problem.with_combination(combination).parameters()
    n = params.n_coefficients()
    p = params.vector(n)
    tf = solve(problem.with_combination(combination)).filling_time
    continuity, velocity, bound = np.asarray(explicit_check(n)(tf, p)).ravel()[:3]
    snatch = p[SCALARS.index("velocity")]
    v, _, Q = integrate(p, tf)[:, -1]  # CVODES, Adams, 1e-10
    assert max(abs(continuity + 1 - Q), abs(velocity - v) / snatch) < 1e-8
    # against a march with four times the steps (whose own error is 4^8 times smaller)
    v_fine, Q_fine = _fine_march(n)(tf, p)
    error = max(abs(continuity + 1 - float(Q_fine)), abs(velocity - float(v_fine)) / snatch)
    assert error <= bound < TOLERANCE / 2


@functools.lru_cache(maxsize=None)
def _fine_march(n: int) -> ca.Function:
    _, p = Parameters.symbolic(n)
    tf = ca.SX.sym("t_f")
    x = ca.vertcat(p[SCALARS.index("velocity")], p[SCALARS.index("angle")])
    for phase, steps in zip(phases.phases(n), STEPS):
        start = x if phase.n_states == 2 else ca.vertcat(x, 0)
        x = trail(phase, start, 4 * steps, tf, p)[: phase.n_states, -1]
    return ca.Function("fine", [tf, p], [x[0], x[2]])


def test_anything_not_finite_goes_to_cvodes(g12d_parameters):
    p, n, tf, final = g12d_parameters
    continuity, velocity, bound = np.asarray(explicit_check(n)(tf, p)).ravel()[:3]
    for spoilt in ((np.nan, velocity, bound), (continuity, np.nan, bound), (continuity, velocity, np.nan)):
        check = verification_from_march(p, tf, final, *spoilt)
        assert check.verified_by == "CVODES" and check.passed


def test_a_march_that_cannot_decide_hands_over_to_cvodes(g12d_parameters):
    p, n, tf, final = g12d_parameters
    continuity, velocity, _ = np.asarray(explicit_check(n)(tf, p)).ravel()[:3]
    decided = verification_from_march(p, tf, final, continuity, velocity, 1e-9)
    assert decided.verified_by == "DOP853" and decided.passed
    # a bound as wide as the tolerance decides nothing: CVODES does, and finds the same
    handed = verification_from_march(p, tf, final, continuity, velocity, TOLERANCE)
    assert handed.verified_by == "CVODES" and handed.passed
    assert handed.final_velocity == pytest.approx(decided.final_velocity, rel=1e-9)
    # a march that says "fail" is not believed alone: CVODES decides, here from the true motion
    failed = verification_from_march(p, tf, final, continuity + 3 * TOLERANCE, velocity, TOLERANCE)
    assert failed.verified_by == "CVODES" and failed.passed
    # and a solution that is truly off fails by CVODES too
    off = verification_from_march(p, tf * (1 + 1e-4), final, continuity, velocity, TOLERANCE)
    assert off.verified_by == "CVODES" and not off.passed


def test_a_march_whose_bound_understates_its_error_does_not_fail_a_true_solution():
    """A heavy-drag load thrown slowly upward: the fixed-step march is off by 5e-4 in Eq 27 with a
    bound of 3e-4, while the collocation and CVODES agree with the reference solver."""
    problem = cs.Problem(
        parachute=cs.Parachute(diameter=128.0, line_length=128.0),
        load=cs.Load(weight=4021.238596594935, drag_area=8042.47719318987),
        deployment=cs.Deployment(velocity=20.0, angle=165.0, density=0.0007011823213330204),
        inflation=cs.Inflation(combination=4),
    )
    solution = cs.solve(problem)
    reference = reference_solve(reference_case(problem.parameters()), rtol=1e-11)
    assert solution.solver.verified_by == "CVODES"
    assert solution.filling_time == pytest.approx(reference["filling_time"], rel=1e-6)
    assert solution.max_force == pytest.approx(reference["max_force"], rel=1e-6)


def test_the_dop853_tableau_read_by_its_path_is_scipys_and_leaves_scipy_integrate_unimported():
    import subprocess
    import sys

    from scipy.integrate import DOP853

    from casadi_shock.numerics.dop853 import tableau

    for ours, scipys in zip(tableau(), (DOP853.A, DOP853.B, DOP853.C)):
        np.testing.assert_array_equal(ours, scipys)
    script = (
        "import sys; from casadi_shock.solver.verification import explicit_check; explicit_check(6);"
        "print(sorted(m for m in ('scipy.integrate', 'scipy.optimize') if m in sys.modules))"
    )
    found = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=True, cwd=ROOT
    )
    assert found.stdout.strip() == "[]"  # a march built: neither imported
