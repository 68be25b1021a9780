"""A canopy held in a stream of constant speed (an extension of the model): t_f from Eq 27 with
v = v_s, the tether's force, and the limit of a free load as its mass grows."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import casadi_shock as cs
from casadi_shock.solver.single import solve_parameters
from tests.conftest import PROBLEMS, reference_case
from tests.reference_solver import reference_tethered

FILES = ("g12d-64ft-205fps", "c9-28ft-test01-225fps", "model-3ft-test06-70fps", "g11a-100ft-4550lb-184fps")


def tethered(problem: cs.Problem) -> cs.Problem:
    return dataclasses.replace(problem, load=dataclasses.replace(problem.load, tethered=True))


@pytest.mark.parametrize("name", FILES)
def test_the_tethered_solve_is_the_closed_form_of_eq27_at_constant_speed(name):
    problem = tethered(cs.load_problem(PROBLEMS / f"{name}.toml"))
    solution = cs.solve(problem)
    reference = reference_tethered(reference_case(problem.parameters()))
    assert solution.filling_time == pytest.approx(reference["filling_time"], rel=1e-7)
    assert solution.max_force == pytest.approx(reference["max_force"], rel=1e-7)
    assert (
        abs(solution.time_of_max_force - reference["time_of_max_force"]) <= 1e-6 * reference["filling_time"]
    )
    assert solution.final_velocity == pytest.approx(problem.deployment.velocity, rel=1e-9)
    history = solution.history
    assert np.allclose(history.velocity, problem.deployment.velocity, rtol=1e-9)
    T = np.linspace(0.0, 1.0, 41)
    assert np.allclose(solution.history_at(T).force, reference["force"](T), rtol=1e-6)


def test_a_heavy_free_load_without_gravity_tends_to_the_tethered_canopy(g12d_problem):
    problem = g12d_problem
    limit = cs.solve(tethered(problem))
    gaps = []
    for weight in (1e5, 1e6, 1e7, 1e8):
        params = problem.with_value("load.weight", weight).parameters().replace(gravity=0.0)
        free = solve_parameters(params)
        gaps.append(
            max(
                abs(free.filling_time / limit.filling_time - 1),
                abs(free.max_force / limit.max_force - 1),
            )
        )
    # the gap falls as 1/m_s: ten times per decade of mass
    assert all(8 < before / after < 12 for before, after in zip(gaps, gaps[1:]))
    assert gaps[-1] < 2e-4


def test_a_tethered_problem_needs_no_load_weight_and_ignores_the_angle(tmp_path):
    path = tmp_path / "tunnel.toml"
    path.write_text(
        """
[parachute]
diameter = 3.0
weight = 0.1
[load]
tethered = true
[deployment]
velocity = 70.0
angle = 10.0
altitude = 0.0
[inflation]
combination = 6
"""
    )
    problem = cs.load_problem(path)
    assert problem.load.tethered
    solution = cs.solve(problem)
    other = cs.solve(problem.with_values({"deployment.angle": 170.0, "parachute.weight": 3.0}))
    assert other.filling_time == pytest.approx(solution.filling_time, rel=1e-10)
    assert other.max_force == pytest.approx(solution.max_force, rel=1e-10)
    cs.write_problem(problem, tmp_path / "again.toml")
    assert cs.load_problem(tmp_path / "again.toml").load.tethered


def test_the_tethered_filling_time_falls_as_one_over_the_speed(g12d_problem):
    """t_f = (V_max - V(T_0)) / (v_s * integral): d t_f / d v_s = -t_f / v_s exactly."""
    problem = tethered(g12d_problem)
    found = cs.sensitivities(problem, wrt=["deployment.velocity"])
    t_f = found.values["filling_time"]
    assert found.derivatives["filling_time"]["deployment.velocity"] == pytest.approx(-t_f / 205.0, rel=1e-7)


def test_tethered_must_be_true_or_false():
    with pytest.raises(cs.ProblemError, match="load.tethered must be true or false"):
        cs.Load(tethered="yes")


def test_a_sweep_of_tethered_canopies_gives_the_single_solves(g12d_problem):
    problem = tethered(g12d_problem)
    speeds = [120.0, 205.0, 300.0]
    table = cs.sweep(problem, {"deployment.velocity": speeds}).columns()
    for speed, filling_time, max_force in zip(speeds, table["filling_time"], table["max_force"]):
        single = cs.solve(problem.with_value("deployment.velocity", speed))
        assert filling_time == pytest.approx(single.filling_time, rel=1e-9)
        assert max_force == pytest.approx(single.max_force, rel=1e-9)
    # t_f v_s is the same at every speed (Eq 27 at constant speed)
    assert np.allclose(table["filling_time"] * np.array(speeds), table["filling_time"][1] * 205.0, rtol=1e-9)
