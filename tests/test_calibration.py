"""Calibration: known inputs recovered from synthetic measurements made by the test suite's
independent solver (exactly without noise, within 3 standard errors with it), unknowns separate
per test, a trace as a measurement, unknowns the data cannot tell apart, a maximum held at the
jump at T_0, and the one IPOPT problem against the least-squares search on the verified solves."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import casadi_shock as cs
from casadi_shock.analysis.calibration import CalibrationOptions, calibrate
from casadi_shock.analysis.calibration.options import METHODS
from casadi_shock.analysis.fitting.options import WINDOW
from casadi_shock.cli import main
from casadi_shock.errors import ProblemError
from casadi_shock.problem.atmosphere import isa_altitude, isa_density
from casadi_shock.problem.measurements import Trace
from tests.conftest import G11A_156, G11A_184, PROBLEMS, SI_PROBLEM, reefed_reference, reference_case
from tests.reference_solver import reference_solve

SERIES = ("c9-28ft-test01-225fps", "c9-28ft-test09-306fps", "c9-28ft-test44-255fps")


def measured_by_reference(truth: dict[str, float], noise: float = 0.0, seed: int = 0) -> list[cs.Problem]:
    """The 28 ft series with [measured] F_max and t_f made by the reference solver at the true
    inputs (relative Gaussian noise of sd ``noise``), the problems keeping their own inputs."""
    rng = np.random.default_rng(seed)
    out = []
    for name in SERIES:
        problem = cs.load_problem(PROBLEMS / f"{name}.toml")
        found = reference_solve(reference_case(problem.with_values(truth).parameters()))
        force, time = (found[k] * (1 + noise * rng.standard_normal()) for k in ("max_force", "filling_time"))
        out.append(dataclasses.replace(problem, measured=cs.Measured(max_force=force, filling_time=time)))
    return out


def test_a_shared_unknown_is_recovered_exactly_without_noise():
    truth = {"parachute.weight": 12.0, "deployment.altitude": 3000.0}
    problems = measured_by_reference(truth)
    found = calibrate(problems, {"parachute.weight": (0.0, 40.0), "deployment.altitude": (0.0, 8000.0)})
    for key, value in truth.items():
        assert found.values[key] == pytest.approx(value, rel=1e-5)
        assert found.identifiable[key]
    assert all(abs(r) < 1e-4 for *_, r in found.residuals)


def test_with_noise_the_estimate_lies_within_three_standard_errors():
    truth = {"parachute.weight": 12.0, "deployment.altitude": 3000.0}
    problems = measured_by_reference(truth, noise=0.02, seed=7)
    found = calibrate(
        problems, {"parachute.weight": (0.0, 60.0), "deployment.altitude": (0.0, 8000.0)}, uncertainty=0.02
    )
    for key, value in truth.items():
        assert abs(found.values[key] - value) <= 3 * found.standard_errors[key], key


def test_the_one_problem_and_the_least_squares_search_find_the_same_estimate():
    # two ways to the minimum of the same weighted residuals: IPOPT on every test's collocation at
    # once, and scipy's trust-region search on the verified solves with exact Jacobians
    problems = measured_by_reference(
        {"parachute.weight": 12.0, "deployment.altitude": 3000.0}, noise=0.02, seed=7
    )
    unknowns = {"parachute.weight": (0.0, 60.0), "deployment.altitude": (0.0, 8000.0)}
    one = calibrate(problems, unknowns, uncertainty=0.02)
    search = calibrate(problems, unknowns, uncertainty=0.02, method="least-squares")
    assert (one.method, search.method) == ("ipopt", "least-squares")
    assert one.cost > 0.1  # the noise leaves residuals: the two agree at a true least-squares minimum
    for key in unknowns:
        assert one.values[key] == pytest.approx(search.values[key], rel=1e-6)
        assert one.standard_errors[key] == pytest.approx(search.standard_errors[key], rel=1e-5)
    assert one.cost == pytest.approx(search.cost, rel=1e-8)


def test_a_maximum_held_at_the_jump_at_t0():
    # the G-11A at 184 ft/s with combination 5 peaks just after the jump: F_max is the force there,
    # with no stationary point to hold
    problem = cs.load_problem(G11A_184).with_combination(5)
    truth = problem.with_value("deployment.velocity", 190.0)
    assert cs.sensitivities(truth, wrt=["deployment.velocity"]).peak_at_jump
    found = reference_solve(reference_case(truth.parameters()))
    measured = cs.Measured(max_force=found["max_force"], filling_time=found["filling_time"])
    estimate = calibrate(
        dataclasses.replace(problem, measured=measured), {"deployment.velocity": (150.0, 230.0)}
    )
    assert estimate.values["deployment.velocity"] == pytest.approx(190.0, rel=1e-5)


def test_an_altitude_in_metres():
    # the one problem's unknown is the density in kg/m^3, turned back into metres at the end
    found = reference_solve(reference_case(SI_PROBLEM.with_value("deployment.altitude", 2400.0).parameters()))
    measured = cs.Measured(max_force=found["max_force"], filling_time=found["filling_time"])
    estimate = calibrate(
        dataclasses.replace(SI_PROBLEM, measured=measured), {"deployment.altitude": (0.0, 4000.0)}
    )
    assert estimate.values["deployment.altitude"] == pytest.approx(2400.0, rel=1e-5)


def test_a_separate_unknown_per_test():
    problems = []
    for name, angle in zip(SERIES, (70.0, 80.0, 60.0)):
        problem = cs.load_problem(PROBLEMS / f"{name}.toml")
        found = reference_solve(reference_case(problem.with_value("deployment.angle", angle).parameters()))
        measured = cs.Measured(max_force=found["max_force"], filling_time=found["filling_time"])
        problems.append(dataclasses.replace(problem, measured=measured))
    found = calibrate(problems, {"deployment.angle": (30.0, 120.0)}, separate=("deployment.angle",))
    for i, angle in enumerate((70.0, 80.0, 60.0), start=1):
        assert found.values[f"deployment.angle[{i}]"] == pytest.approx(angle, abs=1e-3)


def test_a_force_trace_is_a_measurement(g12d_problem):
    problem = g12d_problem
    truth = problem.with_value("deployment.altitude", 2500.0)
    reference = reference_solve(reference_case(truth.parameters()))
    time = np.linspace(0.05, 0.95, 60) * reference["filling_time"]
    force = reference["history"](time / reference["filling_time"])["force"]
    unmeasured = dataclasses.replace(problem, measured=cs.Measured())
    found = calibrate([unmeasured], {"deployment.altitude": (0.0, 6000.0)}, traces=[Trace(time, force)])
    assert found.values["deployment.altitude"] == pytest.approx(2500.0, rel=1e-5)


@pytest.mark.parametrize("method", ["ipopt", "least-squares"])
def test_an_estimate_on_its_bound_is_flagged_and_never_identifiable(g12d_problem, method):
    """The truth (2500 ft) lies below the bounds (3000 to 6000 ft): the estimate stops on the low
    bound, which says so, and is not called identifiable however small its standard error."""
    truth = g12d_problem.with_value("deployment.altitude", 2500.0)
    reference = reference_solve(reference_case(truth.parameters()))
    time = np.linspace(0.05, 0.95, 60) * reference["filling_time"]
    force = reference["history"](time / reference["filling_time"])["force"]
    unmeasured = dataclasses.replace(g12d_problem, measured=cs.Measured())
    unknowns = {"deployment.altitude": (3000.0, 6000.0)}
    found = calibrate([unmeasured], unknowns, traces=[Trace(time, force)], method=method)
    assert found.values["deployment.altitude"] == pytest.approx(3000.0, abs=1e-3)
    assert found.on_bound == {"deployment.altitude": "low"} and found.to_dict()["on_bound"] == found.on_bound
    assert not found.identifiable["deployment.altitude"]
    assert "on its low bound: not identifiable; widen it" in found.describe()


@pytest.mark.slow
@pytest.mark.parametrize("method", ["ipopt", "least-squares"])
def test_a_reefed_drops_force_trace_is_a_measurement(reefed_problem, method):
    """The independent staged solver's force over the whole reefed opening (its reefed inflation,
    hold and disreef stage) gives back the altitude that made it."""
    truth = reefed_problem.with_value("deployment.altitude", 2500.0)
    reference = reefed_reference(truth)
    end = reference["stages"][-1]["end"]
    time = np.linspace(0.02, 0.98, 80) * end
    unmeasured = dataclasses.replace(reefed_problem, measured=cs.Measured())
    found = calibrate(
        [unmeasured],
        {"deployment.altitude": (0.0, 6000.0)},
        traces=[Trace(time, reference["force"](time))],
        method=method,
    )
    assert found.values["deployment.altitude"] == pytest.approx(2500.0, rel=1e-5)


def test_unknowns_the_measurements_cannot_tell_apart():
    # the parachute's and the suspension's weights enter the model only as their sum
    problems = measured_by_reference({"parachute.weight": 12.0})
    found = calibrate(problems, {"parachute.weight": (0.0, 40.0), "parachute.suspension_weight": (0.0, 40.0)})
    assert not any(found.identifiable.values())
    total = found.values["parachute.weight"] + found.values["parachute.suspension_weight"]
    assert total == pytest.approx(12.0, rel=1e-4)
    assert "not identifiable" in found.describe()


def test_what_one_test_cannot_tell_apart_is_flagged_whatever_the_units():
    # one test's F_max and t_f fix the parachute's weight and the air only together: the verdict
    # and the infinite standard errors must not depend on giving the air as an altitude in ft
    # or as a density in slug/ft^3 (whose small numbers once made the density look determined)
    problem = measured_by_reference({"parachute.weight": 12.0})[0]
    density = problem.parameters().density
    deployment = dataclasses.replace(problem.deployment, altitude=None, density=density)
    by_density = dataclasses.replace(problem, deployment=deployment, ranges=())
    for case, air in (
        (problem, ("deployment.altitude", (0.0, 8000.0))),
        (by_density, ("deployment.density", (0.0012, 0.0024))),
    ):
        found = calibrate(case, {"parachute.weight": (0.0, 40.0), air[0]: air[1]})
        assert not any(found.identifiable.values()), air[0]
        assert all(e == float("inf") for e in found.standard_errors.values())
        assert found.to_dict()["standard_errors"] == {"parachute.weight": None, air[0]: None}
        json.dumps(found.to_dict(), allow_nan=False)  # null, not Infinity or NaN


def test_the_covariance_drops_no_direction_the_verdict_keeps():
    # two unknowns at a singular-value ratio of 2e-8, above the verdict's 1e-8: both determined,
    # and their standard errors as large as 1/s_min says (pinv of J^T J once dropped that
    # direction and gave 0.077)
    from casadi_shock.analysis.calibration.result import _covariance

    J = np.array([[1.0, 1.0], [1.0, 1.0 + 8e-8]]) / np.sqrt(2)
    covariance, weak = _covariance(J, np.ones(2))
    singular = np.linalg.svd(J, compute_uv=False)
    assert not weak.any() and singular[1] / singular[0] > 1e-8
    assert np.sqrt(covariance.diagonal()).max() > 0.5 / singular[1]
    inverse = np.linalg.inv(J)  # (J^T J)^-1 = J^-1 J^-T (J^T J itself would square the condition)
    np.testing.assert_allclose(covariance, inverse @ inverse.T, rtol=1e-6)


def test_bounds_are_checked_with_the_other_unknowns_at_their_starts(g12d_problem):
    # the file's 64 ft diameter lies outside the diameter's bounds: line lengths down to 18 ft
    # suit every diameter within them, and were refused against the file's
    problem = g12d_problem
    found = calibrate(problem, {"parachute.diameter": (50.0, 60.0), "parachute.line_length": (18.0, 64.0)})
    assert 50.0 <= found.values["parachute.diameter"] <= 60.0


def test_an_unknown_that_nothing_measures_is_not_identifiable():
    # test 2 has no measurement: its own angle is free, and says so (its standard error once was 0)
    problems = measured_by_reference({})
    problems[1] = dataclasses.replace(problems[1], measured=cs.Measured())
    for method in ("ipopt", "least-squares"):
        found = calibrate(
            problems[:2], {"deployment.angle": (30.0, 120.0)}, separate=("deployment.angle",), method=method
        )
        assert found.identifiable == {"deployment.angle[1]": True, "deployment.angle[2]": False}
        assert found.standard_errors["deployment.angle[2]"] == float("inf")
        assert np.isfinite(found.standard_errors["deployment.angle[1]"])


@pytest.mark.parametrize("method", ["ipopt", "least-squares"])
def test_a_record_past_full_inflation_counts_every_sample_but_the_jumps_windows(g12d_problem, method):
    """A record of the whole shock, two thirds of it under the open canopy after full inflation
    (the independent solver's), with 1% noise: every sample counts but those in the windows at
    T_0 and at full inflation, and the altitude comes back."""
    problem = g12d_problem
    truth = problem.with_value("deployment.altitude", 2500.0)
    tf = cs.solve(truth).filling_time
    time = np.linspace(0.05, 3.0, 120) * tf
    reference = reefed_reference(truth.with_until(float(time[-1])))
    force = reference["force"](time) * (1 + 0.01 * np.random.default_rng(3).standard_normal(time.size))
    unmeasured = dataclasses.replace(problem, measured=cs.Measured())
    unknowns = {"deployment.altitude": (0.0, 6000.0)}
    found = calibrate([unmeasured], unknowns, traces=[Trace(time, force)], method=method)
    assert found.method == method
    kept = [r for label, *_, r in found.residuals if label.startswith("trace")]
    estimate = cs.solve(problem.with_value("deployment.altitude", found.values["deployment.altitude"]))
    T = time / estimate.filling_time  # outside the windows at T_0 and at full inflation
    inside = (np.abs(T - problem.model.drag_only_until) >= WINDOW) & (np.abs(T - 1) >= WINDOW)
    assert len(kept) == np.count_nonzero(inside) > 0.9 * len(time)
    assert found.to_dict()["trace_rms"] == pytest.approx(np.sqrt(np.mean(np.square(kept))))
    assert (
        abs(found.values["deployment.altitude"] - 2500.0) < 3 * found.standard_errors["deployment.altitude"]
    )


@pytest.mark.slow
def test_where_the_one_problem_does_not_settle_the_search_takes_over():
    # the G-11A's F_max switches between a peak early in the opening and one at its end near the
    # estimate: the one IPOPT problem follows one peak's interval and does not settle
    path = G11A_156
    unknowns = {"deployment.velocity": (109.2, 202.8), "deployment.angle": (30.0, 120.0)}
    found = calibrate(path, unknowns)
    assert found.method == "least-squares" and "did not settle" in found.status
    assert found.cost == pytest.approx(calibrate(path, unknowns, method="least-squares").cost, rel=1e-6)
    with pytest.raises(cs.SolverError, match="--method least-squares"):
        calibrate(path, unknowns, method="ipopt")


def test_a_reefed_series_is_calibrated_by_the_one_problem_as_by_the_search(reefed_problem):
    """Three reefed drops (160 to 210 ft/s, cutters at 5 to 7 s), their F_max and opening time
    made by the independent staged solver at the true inputs: the one IPOPT problem, every drop's
    chain of segments inside it, recovers them, and finds the least-squares search's estimate."""
    truth = {"load.weight": 4300.0, "deployment.altitude": 3000.0}
    problems = []
    for speed, cutters in ((160.0, 5.0), (184.0, 6.0), (210.0, 7.0)):
        drop = reefed_problem.with_values({"deployment.velocity": speed, "reefing.1.cutter_time": cutters})
        found = reefed_reference(drop.with_values(truth), rtol=1e-11)
        measured = cs.Measured(max_force=found["max_force"], filling_time=found["stages"][-1]["end"])
        problems.append(dataclasses.replace(drop, measured=measured))
    unknowns = {"load.weight": (3500.0, 5500.0), "deployment.altitude": (0.0, 8000.0)}
    one = calibrate(problems, unknowns)
    assert one.method == "ipopt"
    for key, value in truth.items():
        assert one.values[key] == pytest.approx(value, rel=1e-5), key
        assert one.identifiable[key]
    search = calibrate(problems, unknowns, method="least-squares")
    for key in unknowns:
        assert one.values[key] == pytest.approx(search.values[key], rel=1e-6)


def test_bad_calibrations_are_one_clear_line(capsys, reefed_problem):
    problems = measured_by_reference({})
    with pytest.raises(ProblemError, match="needs bounds LOW < HIGH"):
        calibrate(problems, {"parachute.weight": (5.0, 1.0)})
    with pytest.raises(ProblemError, match="is not an input"):
        calibrate(problems, {"parachute.colour": (0.0, 1.0)})
    with pytest.raises(ProblemError, match="no measured"):
        unmeasured = dataclasses.replace(problems[0], measured=cs.Measured())
        calibrate([unmeasured], {"parachute.weight": (0.0, 1.0)})
    with pytest.raises(ProblemError, match="method must be one of ipopt, least-squares"):
        calibrate(problems, {"parachute.weight": (0.0, 1.0)}, method="newton")
    with pytest.raises(ProblemError, match="mix imperial and SI units"):
        calibrate([problems[0], SI_PROBLEM], {"model.drag_coefficient": (0.5, 1.0)})
    with pytest.raises(ProblemError, match="a snatch instant is fitted to a trace; give one"):
        calibrate(problems, {"parachute.weight": (0.0, 1.0)}, origin=(-0.1, 0.1))
    with pytest.raises(ProblemError, match="'origin' is not an input"):
        calibrate(problems, {"origin": (-0.1, 0.1)})
    with pytest.raises(ProblemError, match="give at least one test"):
        calibrate([], {"parachute.weight": (0.0, 1.0)})
    for bounds in (5.0, (0.0, 20.0, 40.0), ("a", "b")):
        with pytest.raises(ProblemError, match=r"needs bounds \(LOW, HIGH\)"):
            calibrate(problems, {"parachute.weight": bounds})
    with pytest.raises(ProblemError, match="bound -500 does not suit .*must be at least 0"):
        calibrate(problems, {"parachute.weight": (-500.0, 1.0)}, method="least-squares")
    with pytest.raises(ProblemError, match="bound -30000 does not suit .*outside the standard atmosphere"):
        calibrate(problems, {"deployment.altitude": (-30000.0, 8000.0)})
    with pytest.raises(ProblemError, match="the force is 0 everywhere"):
        calibrate(
            problems[0], {"parachute.weight": (0.0, 1.0)}, traces=[Trace(np.linspace(0, 1, 20), np.zeros(20))]
        )
    with pytest.raises(ProblemError, match="must be a Trace"):
        calibrate(problems[0], {"parachute.weight": (0.0, 1.0)}, traces=[np.ones((20, 2))])
    # every sample in the window around T_0 (one after the opening is the open canopy's, and counts)
    T_0 = cs.solve(problems[0]).filling_time * problems[0].model.drag_only_until
    jump = Trace(np.linspace(T_0 - 0.01, T_0 + 0.01, 20), np.ones(20))
    for method in METHODS:
        with pytest.raises(ProblemError, match="no samples within the opening"):
            calibrate(problems[0], {"parachute.weight": (0.0, 1.0)}, traces=[jump], method=method)
    path = str(PROBLEMS / f"{SERIES[0]}.toml")
    assert (
        main(["calibrate", path, "--unknown", "parachute.weight=0:1", "--unknown", "parachute.weight=0:2"])
        == 2
    )
    assert "--unknown parachute.weight is given twice" in capsys.readouterr().err
    assert (
        main(
            [
                "calibrate",
                path,
                "--unknown",
                "parachute.weight=0:1",
                "--trace",
                "1=a.csv",
                "--trace",
                "1=a.csv",
            ]
        )
        == 2
    )
    assert "--trace 1 is given twice" in capsys.readouterr().err
    accelerometer = ["--trace", "1=trace.csv", "--acceleration-column", "a_g"]
    assert main(["calibrate", path, "--unknown", "load.weight=100:300", *accelerometer]) == 2
    assert "cannot measure it" in capsys.readouterr().err
    assert main(["calibrate", path, "--unknown", "parachute.weight=0"]) == 2
    assert "write KEY=LOW:HIGH" in capsys.readouterr().err
    assert main(["calibrate", path, "--unknown", "parachute.weight=0:1", "--fit-origin=0.1"]) == 2
    assert "--fit-origin=-0.05:0.05" in capsys.readouterr().err


def test_calibrate_from_the_command_line(capsys):
    paths = [str(PROBLEMS / f"{name}.toml") for name in SERIES]
    # a repeated option adds its values to the earlier ones
    unknowns = ["--unknown", "parachute.weight=0:60", "--unknown", "deployment.altitude=0:8000"]
    assert main(["calibrate", *paths, *unknowns, "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert 0 <= summary["values"]["parachute.weight"] <= 60
    assert set(summary["values"]) == {"parachute.weight", "deployment.altitude"}
    assert len(summary["residuals"]) == 2 * len(SERIES)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.floats(-4900.0, 80000.0))
def test_the_isa_density_turns_back_into_its_altitude(metres):
    # a calibrated altitude is found as its density and turned back: the two maps are inverse, to
    # 1 cm: ambiance's layers meet at sea level with a density step of 2e-7 (rho(-1 mm) is below
    # rho(0)), so within about 3 mm of it two altitudes share a density
    assert isa_altitude(isa_density(metres)) == pytest.approx(metres, abs=0.01)


@pytest.mark.parametrize("method", METHODS)
def test_options_and_the_old_keywords_give_the_same_calibration(method):
    problems = measured_by_reference({"parachute.weight": 12.0}, noise=0.02, seed=7)
    unknowns = {"parachute.weight": (0.0, 60.0)}
    by_keywords = calibrate(problems, unknowns, uncertainty=0.02, method=method)
    by_options = calibrate(problems, unknowns, options=CalibrationOptions(uncertainty=0.02, method=method))
    assert by_options.values == by_keywords.values
    assert by_options.standard_errors == by_keywords.standard_errors
    assert (by_options.cost, by_options.method) == (by_keywords.cost, method)


def test_the_calibrations_ipopt_options_reach_ipopt():
    problems = measured_by_reference({"parachute.weight": 12.0})
    hasty = CalibrationOptions(ipopt=cs.IpoptOptions(max_iterations=1))
    with pytest.raises(
        cs.SolverError,
        match="calibrate: the estimate did not converge: IPOPT ran out of iterations",
    ):
        calibrate(problems, {"parachute.weight": (0.0, 60.0)}, options=hasty)


def test_calibration_options_and_a_keyword_of_theirs_are_not_both_given():
    problems = measured_by_reference({})
    with pytest.raises(TypeError, match="uncertainty= and options= are both given"):
        calibrate(problems, {"parachute.weight": (0.0, 1.0)}, uncertainty=0.1, options=CalibrationOptions())


@pytest.mark.parametrize(
    "field, value",
    [
        ("ipopt", {"tolerance": 1e-8}),
        ("constraint_tolerance", -1.0),
        ("uncertainty", 0.0),
        ("uncertainty", 1.0),
        ("uncertainty", math.nan),
        ("uncertainty", True),
        ("method", "newton"),
        ("method", 3),
        ("rounds", 0),
        ("rounds", 1.5),
        ("window", 0.7),
    ],
)
def test_a_bad_calibration_option_is_one_line_naming_it(field, value):
    with pytest.raises(ProblemError) as refused:
        CalibrationOptions(**{field: value})
    message = str(refused.value)
    assert (
        "\n" not in message and message.startswith(f"calibration {field} must be") and repr(value) in message
    )


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-2, 2), st.booleans(), st.none())
)
def test_an_uncertainty_is_a_share_between_0_and_1(value):
    valid = isinstance(value, (int, float)) and not isinstance(value, bool) and 0 < value < 1
    if valid:
        assert CalibrationOptions(uncertainty=value).uncertainty == value
    else:
        with pytest.raises(ProblemError, match=r"^calibration uncertainty must be a share in \(0, 1\)"):
            CalibrationOptions(uncertainty=value)
