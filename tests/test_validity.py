"""The warning of a case beyond the model's validity: where it is given and where it is not."""

from __future__ import annotations

import json
import math
import warnings

import pytest

import casadi_shock as cs
from casadi_shock.cli import main
from casadi_shock.physics.published import TESTED_LOADINGS
from casadi_shock.problem import units, validity
from tests.conftest import PROBLEM_FILES, SI_PROBLEM


def concerns_of(problem) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        validity.check(problem.parameters(), problem.units)
    assert all(issubclass(w.category, cs.ValidityWarning) for w in caught)
    return [str(w.message) for w in caught]


@pytest.mark.parametrize("path", PROBLEM_FILES, ids=lambda p: p.stem)
def test_none_of_the_reports_cases_is_warned_of(path):
    assert concerns_of(cs.load_problem(path)) == []


def test_mach_0_3_at_snatch_is_where_the_warning_begins(g12d_problem):
    from casadi_shock.problem.atmosphere import ambiance

    problem = g12d_problem  # 1000 ft: the standard atmosphere's speed of sound there
    sound = float(ambiance.Atmosphere(1000 * units.FOOT).speed_of_sound[0]) / units.FOOT  # ft/s
    assert concerns_of(problem.with_value("deployment.velocity", 0.299 * sound)) == []
    found = concerns_of(problem.with_value("deployment.velocity", 0.302 * sound))
    assert len(found) == 1 and found[0].startswith("Mach 0.302 at snatch") and "incompressible" in found[0]
    # the same density given as such: the same speed of sound
    dense = problem.with_values({"deployment.velocity": 0.302 * sound})
    given = cs.Problem(
        parachute=dense.parachute,
        load=dense.load,
        deployment=cs.Deployment(velocity=0.302 * sound, density=problem.density()),
        inflation=dense.inflation,
    )
    assert concerns_of(given) == found


def test_a_canopy_loading_three_times_beyond_the_reports_tests_is_warned_of(g12d_problem):
    problem = g12d_problem
    area = math.pi * 64.0**2 / 4
    low, high = TESTED_LOADINGS
    assert concerns_of(problem.with_value("load.weight", 2.9 * high * area)) == []
    found = concerns_of(problem.with_value("load.weight", 3.1 * high * area))
    assert len(found) == 1 and "canopy loading W/S_o" in found[0] and "lbf/ft^2" in found[0]
    assert concerns_of(problem.with_value("load.weight", low / 3.1 * area))
    tethered = g12d_problem
    tethered = cs.Problem(
        parachute=tethered.parachute,
        load=cs.Load(weight=1e6, tethered=True),
        deployment=tethered.deployment,
        inflation=tethered.inflation,
    )
    assert concerns_of(tethered) == []  # a canopy held in the stream has no loading


def test_the_issues_tiny_canopy_on_a_heavy_load_is_warned_of_in_si_too(g12d_problem):
    tiny = g12d_problem.with_value("parachute.diameter", 0.64)
    found = concerns_of(tiny)
    assert any("parachute.diameter 0.64 ft" in line for line in found)
    assert any("canopy loading" in line for line in found)
    small = SI_PROBLEM.with_values({"parachute.diameter": 0.2})
    found = concerns_of(small)
    assert any("0.2 m" in line and "0.9144 to 30.48 m" in line for line in found)
    assert any(" Pa " in line for line in found)


def test_solve_warns_once_and_still_solves(g12d_problem):
    fast = g12d_problem.with_value("deployment.velocity", 400.0)
    with pytest.warns(cs.ValidityWarning, match="Mach 0.36") as caught:
        solution = cs.solve(fast)
    assert len(caught) == 1 and solution.max_force > 0
    with pytest.warns(cs.ValidityWarning):
        cs.sensitivities(fast, wrt=["deployment.velocity"])


def test_a_batch_warns_once_for_all_its_cases(g12d_problem):
    with pytest.warns(cs.ValidityWarning) as caught:
        table = cs.sweep(g12d_problem, {"deployment.velocity": [200.0, 380.0, 400.0]}, progress=False)
    assert [str(w.message) for w in caught] == [
        "2 of 3 cases: Mach up to 0.36 at snatch (up to 400 ft/s): the model is incompressible,"
        " valid below about Mach 0.3"
    ]
    assert table.ok().all()


def test_the_command_line_says_each_warning_in_one_line_and_in_its_json(tmp_path, capsys, g12d_path):
    text = g12d_path.read_text().replace("velocity = 205.0", "velocity = 400.0")
    path = tmp_path / "fast.toml"
    path.write_text(text)
    assert main(["solve", str(path)]) == 0
    captured = capsys.readouterr()
    assert captured.err.count("casadi-shock: warning: Mach 0.36 at snatch") == 1
    assert main(["solve", str(path), "--json"]) == 0
    document = json.loads(capsys.readouterr().out)
    assert len(document["warnings"]) == 1 and document["warnings"][0].startswith("Mach 0.36")


def test_the_slowest_speed_of_sound_bounds_the_standard_atmospheres():
    """Inside the ranges the check answers without the atmosphere's table: a case slower than
    MACH times the slowest speed of sound is below MACH at any altitude."""
    from casadi_shock.problem.atmosphere import _isa_table

    assert validity._SLOWEST_SOUND <= _isa_table()[1].min()
