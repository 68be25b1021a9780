"""Property-based tests over wide input spaces (hypothesis): every valid case gives a verified
answer that agrees with the independent solver, or a SolverError with its reason; every invalid
input gives a ProblemError naming its key."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import casadi_shock as cs
from casadi_shock.physics.published import COMBINATIONS
from tests.conftest import G12D_205, SI_PROBLEM, envelope_problem, reference_case
from tests.reference_solver import reference_solve, reference_tethered

G12D = cs.load_problem(G12D_205)


@st.composite
def problems(draw) -> cs.Problem:
    """A parachute, load and deployment from a wide envelope (line lengths long enough for the
    canopy's shape: shorter ones are bad input, tested below)."""
    return envelope_problem(
        diameter=draw(st.floats(2.0, 150.0)),
        loading=draw(st.floats(0.02, 3.0)),
        lines=draw(st.floats(0.8, 2.0)),
        chute=draw(st.floats(0.0, 0.5)),
        suspension=draw(st.floats(0.0, 0.2)),
        drag=draw(st.floats(0.0, 1.0)),
        velocity=draw(st.floats(20.0, 500.0)),
        angle=draw(st.floats(0.0, 180.0)),
        density=draw(st.floats(0.0004, 0.0025)),
        combination=draw(st.sampled_from(sorted(COMBINATIONS))),
    )


@pytest.mark.slow
@settings(max_examples=30, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(problems())
def test_a_valid_case_is_solved_as_the_reference_solves_it_or_refused_with_a_reason(problem):
    try:
        truth = reference_solve(reference_case(problem.parameters()), rtol=1e-11)
    except ValueError:
        truth = None
    try:
        solution = cs.solve(problem)
    except cs.SolverError as error:
        assert truth is None, f"refused, but the reference finds t_f = {truth['filling_time']}: {error}"
        assert "no filling time exists" in str(error) or "did not find" in str(error)
        return
    assert solution.solver.continuity_residual <= 1e-6 and solution.solver.max_force_error <= 1e-6
    if truth is not None:
        assert solution.filling_time == pytest.approx(truth["filling_time"], rel=1e-6)
        assert solution.max_force == pytest.approx(truth["max_force"], rel=1e-6)
        assert abs(solution.time_of_max_force - truth["time_of_max_force"]) <= 1e-6 * truth["filling_time"]


#: An input and values it must refuse.
INVALID = {
    "parachute.diameter": st.one_of(st.floats(max_value=0.0), st.just(math.nan), st.just(math.inf)),
    "load.weight": st.floats(max_value=0.0),
    "load.drag_area": st.floats(max_value=-1e-9),
    "deployment.velocity": st.one_of(st.floats(max_value=0.0), st.just(-math.inf)),
    "deployment.angle": st.one_of(st.floats(max_value=-1e-9), st.floats(min_value=180.0001)),
    "deployment.altitude": st.one_of(st.floats(min_value=2.7e5), st.floats(max_value=-1.7e4)),
    "model.steady_area_ratio": st.one_of(st.floats(max_value=0.0), st.floats(min_value=1.0001)),
    "model.drag_only_until": st.one_of(st.floats(max_value=-1e-9), st.floats(min_value=1.0)),
    "model.drag_coefficient": st.floats(max_value=0.0),
}


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.sampled_from(sorted(INVALID)).flatmap(lambda key: st.tuples(st.just(key), INVALID[key])))
def test_an_invalid_input_is_refused_naming_its_key(change):
    key, value = change
    with pytest.raises(cs.ProblemError, match=key.replace(".", r"\.")):
        G12D.with_value(key, value)


#: Inputs changed by with_values, and values to change them to: valid ones and some not.
CHANGES = {
    "deployment.velocity": st.floats(-50.0, 400.0),
    "deployment.angle": st.one_of(st.floats(-10.0, 200.0), st.integers(0, 180)),
    "load.weight": st.floats(-100.0, 5000.0),
    "parachute.line_length": st.floats(1.0, 90.0),
    "inflation.area.2": st.floats(-5.0, 5.0),
    "model.drag_only_until": st.floats(-0.1, 1.1),
}


@settings(max_examples=150, deadline=None, derandomize=True)
@given(
    st.dictionaries(st.sampled_from(sorted(CHANGES)), st.none(), min_size=1).flatmap(
        lambda keys: st.fixed_dictionaries({key: CHANGES[key] for key in keys})
    )
)
def test_with_values_makes_the_problem_built_and_checked_from_scratch(changes):
    """with_values checks a changed problem without its ranges again: it gives the problem the
    constructor gives (the same fields, parameters and ranges), or refuses it as the constructor
    does, with the same reason."""
    sections = {}
    for key, value in changes.items():
        section, name = key.split(".", 1)
        sections.setdefault(section, {})[name] = value
    try:
        replaced = {}
        for section, names in sections.items():
            if section == "inflation":
                area = list(G12D.inflation.polynomials()[0])
                area[2] = names["area.2"]
                replaced[section] = cs.Inflation(area=tuple(area), inflow=G12D.inflation.polynomials()[1])
            else:
                replaced[section] = dataclasses.replace(getattr(G12D, section), **names)
        expected = dataclasses.replace(G12D, **replaced)
    except cs.ProblemError as error:
        with pytest.raises(cs.ProblemError) as refused:
            G12D.with_values(changes)
        assert str(refused.value) == str(error)
        return
    found = G12D.with_values(changes)
    assert found == expected
    assert found.parameters() == expected.parameters()
    n = expected.parameters().n_coefficients()
    np.testing.assert_array_equal(found.parameters().vector(n), expected.parameters().vector(n))


@settings(max_examples=100, deadline=None, derandomize=True)
@given(st.floats(0.05, 0.6))
def test_lines_too_short_for_the_canopy_are_refused(share):
    """Eqs 17-18 have real square roots while 2 L_s + D_o > 2.33 D_p at the widest canopy."""
    T = np.linspace(G12D.model.drag_only_until, 1.0, 20001)
    widest = max(np.polynomial.polynomial.polyval(T, COMBINATIONS[11].area).max(), 0.42)
    margin = 2 * share * 64.0 + 64.0 - 2.33 * 64.0 * math.sqrt(widest)
    assume(abs(margin) > 1e-3)
    if margin > 0:
        assert G12D.with_value("parachute.line_length", share * 64.0).parameters().line_length == share * 64.0
    else:
        with pytest.raises(cs.ProblemError, match="parachute.line_length"):
            G12D.with_value("parachute.line_length", share * 64.0)


@pytest.mark.slow
@settings(max_examples=20, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(problems())
def test_a_tethered_canopy_is_solved_as_the_closed_form_gives_it(problem):
    held = dataclasses.replace(problem, load=dataclasses.replace(problem.load, tethered=True))
    truth = reference_tethered(reference_case(held.parameters()))
    solution = cs.solve(held)
    assert solution.filling_time == pytest.approx(truth["filling_time"], rel=1e-6)
    assert solution.max_force == pytest.approx(truth["max_force"], rel=1e-6)
    assert abs(solution.time_of_max_force - truth["time_of_max_force"]) <= 1e-6 * truth["filling_time"]


#: Problems of each kind a batch's columns meet: imperial at an altitude, SI at an altitude with
#: its line length left to default to the diameter, a tethered canopy with no load weight, and
#: imperial at a given density.
COLUMN_BASES = (
    G12D,
    dataclasses.replace(SI_PROBLEM, parachute=cs.Parachute(diameter=19.5)),
    dataclasses.replace(G12D, load=cs.Load(tethered=True)),
    envelope_problem(30.0, 0.5, 1.0, 0.05, 0.02, 0.01, 200.0, 45.0, 0.002, 4),
)
#: Shares of an input's value: in range, at its limits and beyond (-100 and 1000 take an
#: altitude out of the standard atmosphere).
SHARES = st.one_of(st.floats(-0.5, 4.0), st.sampled_from([0.0, 1.0, -100.0, 1000.0]))


@settings(max_examples=150, deadline=None, derandomize=True)
@given(st.data())
def test_a_batchs_columns_are_the_cases_with_values_makes(data):
    """A batch builds its cases as columns of parameter vectors, a column of values at a time
    (the scalar inputs and the polynomials' coefficients): each case's vector is, to the last
    bit, that of the Problem with_values makes of it, and a case is refused exactly where
    with_values refuses it."""
    from casadi_shock.problem import atmosphere, keys
    from casadi_shock.problem.columns import columns

    base = data.draw(st.sampled_from(COLUMN_BASES))
    area, inflow = (len(c) for c in base.inflation.polynomials())
    inputs = [*keys.scalar_inputs(base), *(f"inflation.area.{k}" for k in range(area))]
    inputs += [f"inflation.inflow.{k}" for k in range(inflow)]
    chosen = data.draw(st.lists(st.sampled_from(sorted(inputs)), min_size=1, max_size=3, unique=True))
    count = data.draw(st.integers(1, 6))
    values = {}
    for key in chosen:
        shares = np.array(data.draw(st.lists(SHARES, min_size=count, max_size=count)))
        values[key] = shares * (base.value(key) or 10.0)
    built = columns(base, values)
    assert built is not None  # every one of these keys is a job for columns
    n = base.parameters().n_coefficients()
    for case in range(count):
        atmosphere._ISA_DENSITIES.clear()  # the case's density computed afresh, not the batch's
        try:
            made = base.with_values({key: float(column[case]) for key, column in values.items()})
        except cs.ProblemError:
            assert built.parameters[case] is None
            continue
        assert built.parameters[case] is not None
        np.testing.assert_array_equal(built.vectors[:, case], made.parameters().vector(n))
        np.testing.assert_array_equal(built.parameters[case].vector(n), made.parameters().vector(n))
