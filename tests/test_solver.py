"""The solve as a user sees it: units, problems built in code, and the results' consistency."""

from __future__ import annotations

import numpy as np
import pytest

import casadi_shock as cs
from casadi_shock.physics import equations
from casadi_shock.problem.units import FOOT

POUND = 0.45359237  # kg
POUND_FORCE = POUND * 9.80665  # N


def test_si_and_imperial_give_the_same_opening(g12d_problem):
    imperial = g12d_problem
    si = cs.Problem(
        units="SI",
        parachute=cs.Parachute(diameter=64.0 * FOOT),
        load=cs.Load(mass=2200.0 * POUND),
        deployment=cs.Deployment(velocity=205.0 * FOOT, altitude=1000.0 * FOOT),
        inflation=cs.Inflation(combination=11),
    )
    a, b = cs.solve(imperial), cs.solve(si)
    # g is 32.174 ft/s^2 in imperial units (the report's), 9.80665 m/s^2 = 32.17405 ft/s^2 in SI.
    assert b.filling_time == pytest.approx(a.filling_time, rel=1e-5)
    assert b.max_force == pytest.approx(a.max_force * POUND_FORCE, rel=1e-5)
    assert b.final_velocity == pytest.approx(a.final_velocity * FOOT, rel=1e-5)
    assert b.opening_shock_factor == pytest.approx(a.opening_shock_factor, rel=1e-5)


def test_a_problem_built_in_code_equals_its_file(g12d_problem):
    in_code = cs.Problem(
        parachute=cs.Parachute(diameter=64.0),
        load=cs.Load(weight=2200.0),
        deployment=cs.Deployment(velocity=205.0, altitude=1000.0),
        inflation=cs.Inflation(combination=11),
    )
    assert cs.solve(in_code).max_force == pytest.approx(cs.solve(g12d_problem).max_force, rel=1e-12)


def test_force_is_eq_28_of_the_velocity_history(g12d_problem):
    solution = cs.solve(g12d_problem)
    h = solution.history
    params = g12d_problem.parameters()
    inflating = slice(np.flatnonzero(h.T >= 0.15)[1] + 1, None)
    t, v, theta = h.time[inflating], h.velocity[inflating], np.radians(h.angle[inflating])
    dv_dt = np.gradient(v, t, edge_order=2)
    expected = params.load_mass * (params.gravity * np.cos(theta) - dv_dt)
    np.testing.assert_allclose(h.force[inflating][2:-2], expected[2:-2], rtol=2e-3)


def test_masses_and_volume_reach_their_steady_values_where_a_reaches_k(g12d_problem):
    # Combinations 1, 4 and 5 share an area curve with a(1) = 0.41986, within 0.04% of k = 0.42.
    problem = g12d_problem.with_combination(4)
    h = cs.solve(problem).history
    params = problem.parameters()
    v_max = equations.max_volume(params)
    assert h.volume[-1] == pytest.approx(v_max, rel=1e-3)
    assert h.included_mass[-1] == pytest.approx(params.density * v_max, rel=1e-3)  # Eq 14
    assert h.apparent_mass[-1] == pytest.approx(3 / 8 * params.density * v_max, rel=1e-3)
    assert h.filled_share[-1] == pytest.approx(1.0, abs=1e-9)


def test_the_results_of_a_summary_are_finite_numbers(g12d_problem):
    summary = cs.solve(g12d_problem).to_dict()
    for key in ("filling_time", "max_force", "time_of_max_force", "final_velocity", "opening_shock_factor"):
        assert np.isfinite(summary[key]) and summary[key] > 0


def test_history_at_given_times_matches_the_dense_history(g12d_problem):
    solution = cs.solve(g12d_problem)
    h = solution.history
    after_jump = np.ones(h.T.size, dtype=bool)
    after_jump[np.flatnonzero(np.abs(h.T - 0.15) < 1e-14)[0]] = False  # history_at takes T_0 after the jump
    again = solution.history_at(h.T[after_jump])
    np.testing.assert_allclose(again.force, h.force[after_jump], rtol=1e-10)
    np.testing.assert_allclose(again.velocity, h.velocity[after_jump], rtol=1e-10)
    with pytest.raises(ValueError, match="times in \\[0, 1\\]"):
        solution.history_at(np.array([0.5, 1.5]))
    by_time = solution.history_at(time=h.time[after_jump])
    np.testing.assert_allclose(by_time.force, again.force, rtol=1e-12)
    np.testing.assert_allclose(by_time.T, again.T, rtol=1e-14, atol=1e-15)
    with pytest.raises(ValueError, match="time must be a one-dimensional array of times in \\[0, "):
        solution.history_at(time=[0.0, 1.01 * solution.filling_time])
    with pytest.raises(ValueError, match="history_at takes T or time, one of them"):
        solution.history_at([0.5], time=[0.1])
