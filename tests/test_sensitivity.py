"""Every derivative against central finite differences of the solver."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import casadi_shock as cs
from casadi_shock import load_problem, solve
from casadi_shock.analysis.sensitivity import RESULTS, input_keys, sensitivities
from tests.conftest import G11A_184, G12D_205, PROBLEM_FILES, SI_PROBLEM


def finite_difference(problem, key, relative_step=1e-5):
    """Central differences; one-sided second-order ones at 0 (masses, drag area: not below 0)."""
    value = problem.value(key)
    # A polynomial coefficient moves a(T) or b(T) by step * T^k: scale it by the functions' size
    # (of order 1), not by the coefficient's (up to 1e5).
    step = relative_step * (1.0 if key.startswith("inflation.") else max(abs(value), 1.0))
    if value == 0.0:
        f0, f1, f2 = (solve(problem.with_value(key, j * step)) for j in (0, 1, 2))
        return {r: (-3 * getattr(f0, r) + 4 * getattr(f1, r) - getattr(f2, r)) / (2 * step) for r in RESULTS}
    up, down = (solve(problem.with_value(key, value + sign * step)) for sign in (1, -1))
    return {r: (getattr(up, r) - getattr(down, r)) / (2 * step) for r in RESULTS}


@pytest.fixture(scope="module")
def g12d(g12d_problem):
    """The G-12D at 205 ft/s: conftest's ``g12d_problem``, by this module's name for it."""
    return g12d_problem


@pytest.fixture(scope="module")
def g12d_sensitivities(g12d):
    return sensitivities(g12d, coefficients=True)


@pytest.mark.parametrize("key", input_keys(load_problem(G12D_205)))
def test_derivatives_match_central_differences(g12d, g12d_sensitivities, key):
    expected = finite_difference(g12d, key)
    for result in RESULTS:
        exact = g12d_sensitivities.derivatives[result][key]
        scale = abs(g12d_sensitivities.values[result]) / max(abs(g12d.value(key)), 1.0)
        assert exact == pytest.approx(expected[result], rel=1e-4, abs=1e-6 * scale), result


@pytest.mark.parametrize(
    "key", ["deployment.velocity", "model.drag_only_until", "inflation.area.3", "load.weight"]
)
def test_force_history_derivatives_match_central_differences(g12d, g12d_sensitivities, key):
    value = g12d.value(key)
    step = 1e-5 * (1.0 if key.startswith("inflation.") else abs(value))
    up, down = (solve(g12d.with_value(key, value + sign * step)).history.force for sign in (1, -1))
    expected = (up - down) / (2 * step)
    exact = g12d_sensitivities.force_history[key]
    np.testing.assert_array_equal(g12d_sensitivities.T, solve(g12d).history.T)
    scale = np.max(np.abs(expected))
    np.testing.assert_allclose(exact, expected, rtol=1e-4, atol=1e-5 * scale)


@pytest.fixture(scope="module")
def held_peak():
    # The G-11A at 184 ft/s with combination 5 peaks just after the jump at T_0.
    return load_problem(G11A_184).with_combination(5)


@pytest.mark.parametrize("key", ["deployment.velocity", "model.drag_only_until", "inflation.inflow.2"])
def test_a_peak_held_at_the_jump_moves_only_with_t_0_and_t_f(held_peak, key):
    found = sensitivities(held_peak, wrt=[key])
    assert found.peak_at_jump
    assert found.values["time_of_max_force"] == pytest.approx(0.15 * found.values["filling_time"], rel=1e-12)
    expected = finite_difference(held_peak, key)
    for result in RESULTS:
        assert found.derivatives[result][key] == pytest.approx(expected[result], rel=1e-4, abs=1e-9)


@pytest.mark.parametrize("key", ["load.mass", "parachute.mass", "deployment.altitude", "parachute.diameter"])
def test_si_problem_derivatives(key):
    found = sensitivities(SI_PROBLEM, wrt=[key])
    expected = finite_difference(SI_PROBLEM, key)
    for result in RESULTS:
        assert found.derivatives[result][key] == pytest.approx(expected[result], rel=1e-4, abs=1e-9)


def test_diameter_moves_a_defaulted_line_length_with_it(g12d):
    in_file = sensitivities(g12d, wrt=["parachute.diameter"]).derivatives["max_force"]["parachute.diameter"]
    defaulted = dataclasses.replace(g12d, parachute=dataclasses.replace(g12d.parachute, line_length=None))
    both = sensitivities(defaulted, wrt=["parachute.diameter", "parachute.line_length"]).derivatives[
        "max_force"
    ]
    assert both["parachute.diameter"] == pytest.approx(in_file + both["parachute.line_length"], rel=1e-9)


def test_the_default_inputs_are_the_physical_ones_and_the_coefficients_are_asked_for(g12d):
    physical = sensitivities(g12d).inputs
    every = input_keys(g12d)
    assert list(physical) == [key for key in every if not key.startswith("inflation.")]
    assert list(sensitivities(g12d, coefficients=True).inputs) == every


def test_unknown_inputs_are_refused(g12d):
    with pytest.raises(cs.ProblemError, match="unknown input 'deployment.speed'"):
        sensitivities(g12d, wrt=["deployment.speed"])


def test_normalised_sensitivities(g12d_sensitivities):
    normal = g12d_sensitivities.normalised("max_force")
    d = g12d_sensitivities.derivatives["max_force"]["deployment.velocity"]
    expected = d * 205.0 / g12d_sensitivities.values["max_force"]
    assert normal["deployment.velocity"] == pytest.approx(expected, rel=1e-12)
    weight = g12d_sensitivities.derivatives["max_force"]["load.weight"]
    assert normal["load.weight"] == pytest.approx(
        weight * 2200.0 / g12d_sensitivities.values["max_force"], rel=1e-12
    )
    assert normal["load.weight"] > 0.1  # a heavier load decelerates less and pulls harder


def test_the_force_history_derivatives_are_computed_on_first_access_and_pickle(g12d):
    """Computed when first read, from what the sensitivities keep: the same numbers before and
    after a pickle round trip (a Dask worker's result), and the solution's own grid."""
    import pickle

    found = sensitivities(g12d, ["load.weight", "deployment.velocity"])
    copy = pickle.loads(pickle.dumps(found))
    for key in ("load.weight", "deployment.velocity"):
        np.testing.assert_array_equal(copy.force_history[key], found.force_history[key])
    np.testing.assert_array_equal(copy.T, solve(g12d).history.T)


def test_a_peak_at_snatch_is_said_to_be_there(g12d):
    # a 0.1 lb load: the force is largest at snatch, where its time is 0 (its d ln/d ln has no
    # value, and the note once said the peak was just after the jump at T_0)
    light = g12d.with_value("load.weight", 0.1)
    found = sensitivities(light, wrt=["deployment.velocity"])
    assert found.values["time_of_max_force"] == 0 and found.peak_at_jump
    assert math.isnan(found.normalised("time_of_max_force")["deployment.velocity"])
    assert "the force at snatch (t = 0)" in found.describe()
    assert "jump at T_0" not in found.describe()


@pytest.mark.parametrize("path", PROBLEM_FILES, ids=lambda path: path.stem)
def test_the_adjoint_gives_the_derivatives_of_the_whole_dw_dp(path):
    """The scalar results' derivatives by the transposed solve for the four scalars of w they
    need agree with those from all of dw/dp (one solve per parameter), to rounding."""
    from casadi_shock.analysis.sensitivity import sensitivities_at, state_derivatives
    from casadi_shock.solver.single import collocate

    problem = load_problem(path)
    found = collocate(problem.parameters())
    keys = input_keys(problem)
    adjoint = sensitivities_at(problem, found, keys)
    whole = sensitivities_at(problem, found, keys, state_derivatives(found))
    for result in RESULTS:
        got, expected = (np.array(list(s.derivatives[result].values())) for s in (adjoint, whole))
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-11 * np.max(np.abs(expected)))


def test_adjoint_rows_are_the_rows_of_dw_dp(g12d):
    from casadi_shock.numerics.implicit import adjoint_rows, implicit_derivatives
    from casadi_shock.solver.single import collocate

    found = collocate(g12d.parameters())
    tr, w, p = found.transcription, found.w, found.p
    C = np.random.default_rng(3).standard_normal((len(w), 3))
    expected = C.T @ implicit_derivatives(tr, w, p)
    np.testing.assert_allclose(
        adjoint_rows(tr, w, p, C), expected, rtol=0, atol=1e-12 * np.abs(expected).max()
    )
