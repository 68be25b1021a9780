"""Fits of records as recorders give them: several starts, the degree chosen, the snatch's place
on the record's clock fitted, and records made by the independent reference solver
(tests/synthetic_records.py) at 20 and 200 Hz with 2-10% noise, from a load cell or an
accelerometer, on clocks of their own."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import casadi_shock as cs
from casadi_shock.analysis.fitting import FitOptions, fit_area
from casadi_shock.analysis.fitting.starts import information_criterion, record_times
from casadi_shock.cli import main
from casadi_shock.physics.published import COMBINATIONS
from casadi_shock.problem.measurements import Trace
from casadi_shock.solver.verification import TOLERANCE
from tests.conftest import run_on_force
from tests.synthetic_records import truth, write_record

SMALL = cs.Collocation(drag_only_intervals=1, inflation_intervals=6, degree=6)


@pytest.fixture(scope="module")
def clean():
    """The G-12D with the Test 44 area (degree 7) and the noise-free force it makes on the small
    mesh, 120 samples to 1.3 t_f."""
    problem = truth("g12d-64ft-205fps.toml", 4)
    solution = cs.solve(problem, SMALL)
    time = np.linspace(0.0, 1.3 * solution.filling_time, 120)
    return problem, solution, time, run_on_force(problem, time, SMALL)


def test_the_snatchs_place_on_the_records_clock_is_fitted(clean):
    """The record's clock runs 0.05 s behind the model's: fitted, the origin comes back, and with it
    t_f, as though the clock had been known."""
    problem, solution, time, force = clean
    shift = 0.05
    fit = fit_area(problem, Trace(time + shift, force), degree=7, collocation=SMALL, fit_origin=True)
    assert fit.origin == pytest.approx(shift, abs=1e-6)
    assert fit.filling_time == pytest.approx(solution.filling_time, rel=1e-6)
    assert 0 < fit.origin_error < 1e-3
    assert fit.trace.time[0] >= 0 and "snatch at +0.05 s" in fit.describe()
    assert fit.to_dict()["units"]["origin"] == "s"


def test_a_snatch_before_the_traces_0_compares_the_samples_before_it(clean):
    """The record's clock runs 0.1 s ahead of the model's, the samples before its 0 kept aside as
    an origin keeps them: fitted, the origin goes back and those samples are compared too, in the
    misfit and in the statistics, as though the clock had been known."""
    problem, solution, time, force = clean
    clock = time - 0.1
    ahead = clock < 0
    trace = Trace(clock[~ahead], force[~ahead], before=np.column_stack([clock[ahead], force[ahead]]))
    fit = fit_area(problem, trace, degree=7, collocation=SMALL, fit_origin=True)
    assert fit.origin == pytest.approx(-0.1, abs=1e-6)
    assert fit.filling_time == pytest.approx(solution.filling_time, rel=1e-6)
    # every sample on the model's clock (the first, at the snatch itself, on either side of it)
    assert fit.trace.time.size >= time.size - 1
    assert fit.trace.time == pytest.approx(time[-fit.trace.time.size :], abs=1e-6)
    assert fit.used[: np.count_nonzero(ahead) - 1].all()


@pytest.mark.slow
def test_an_origin_beyond_what_detection_can_miss_is_flagged_on_its_bound(clean):
    """The record's clock runs 0.3 s behind the model's, far more than a found snatch can be off:
    the fitted origin stops on its upper bound, and the fit says so, never as a fitted origin."""
    problem, _, time, force = clean
    with pytest.warns(cs.FitQualityWarning, match="the fitted origin stops on its bound"):
        fit = fit_area(problem, Trace(time + 0.3, force), degree=7, collocation=SMALL, fit_origin=True)
    assert fit.origin < 0.3 / 2
    assert any("origin stops on its bound" in line for line in fit.warnings())


def test_the_record_gives_the_starts_their_filling_times(clean):
    """The record's peak and its steepest fall, from a running mean: where t_f is first held."""
    _, solution, time, force = clean
    peak, fall = record_times(Trace(time, force), float(time[-1]))
    assert peak == pytest.approx(solution.time_of_max_force, abs=2 * (time[1] - time[0]))
    assert fall == pytest.approx(solution.filling_time, abs=2 * (time[1] - time[0]))


def test_the_degree_is_chosen_by_the_information_criterion(clean):
    problem, solution, time, force = clean
    noisy = Trace(time, force + np.random.default_rng(1).normal(0.0, 40.0, time.size))
    fit = fit_area(problem, noisy, collocation=SMALL)
    tried = {choice.degree: choice.criterion for choice in fit.degrees}
    assert min(tried) == 3 and sorted(tried) == list(range(3, max(tried) + 1))
    found = {d: c for d, c in tried.items() if c is not None}
    assert fit.degree == min(found, key=found.get)
    assert information_criterion(fit) == pytest.approx(found[fit.degree], rel=1e-12)
    assert f"degree {fit.degree} chosen by the information criterion" in fit.describe()
    assert abs(fit.filling_time - solution.filling_time) < 3 * fit.filling_time_error


def test_a_fit_that_finds_nothing_names_every_start_in_one_line(clean):
    problem, _, time, force = clean
    inflow = problem.inflation.polynomials()[1]
    start = dataclasses.replace(problem, inflation=cs.Inflation(area=COMBINATIONS[11].area, inflow=inflow))
    hasty = FitOptions(ipopt=cs.IpoptOptions(max_iterations=1), collocation=SMALL)
    with pytest.raises(cs.SolverError) as raised:
        fit_area(start, Trace(time, force), degree=5, options=hasty)
    message = str(raised.value)
    assert "\n" not in message and message.startswith("no fit of degree 5 found: ")
    for start in ("the problem's polynomials", "t_f held first at", "the continuation from degree 3"):
        assert start in message
    assert "IPOPT ran out of iterations (Maximum_Iterations_Exceeded, 1 iterations)" in message
    assert "Try a lower degree" in message


# Three of benchmarks/fit_records.py's six records (each fit here chooses its degree: up to a
# minute of NLP builds): an accelerometer at 20 Hz, a load cell at 200 Hz with 2% and 10% noise
# (at 2%, t_f and the origin slide together unless every degree's fit can follow the record).
RECORDS = [
    # (problem, combination, load's drag area (ft^2), rate (Hz), noise (share of the peak), accelerometer)
    ("g12d-64ft-205fps.toml", 4, 15.0, 20.0, 0.05, True),
    ("c9-28ft-test44-255fps.toml", 4, 0.0, 200.0, 0.02, False),
    ("c9-28ft-test44-255fps.toml", 4, 0.0, 200.0, 0.10, False),
]


@pytest.mark.slow
@pytest.mark.parametrize("name, combination, drag_area, rate, noise, accelerometer", RECORDS)
def test_a_record_on_its_own_clock_is_fitted(
    tmp_path, name, combination, drag_area, rate, noise, accelerometer
):
    """Read with the snatch found, fitted from combination 11's area with the degree chosen and
    the origin fitted: a verified fit whose t_f is the truth's within 3 standard errors, and
    whose samples include the measured peak."""
    record = write_record(
        tmp_path, truth(name, combination, drag_area), rate, noise, accelerometer=accelerometer
    )
    trace = record.trace()
    fit = fit_area(record.start, trace, fit_origin=True)
    assert abs(fit.filling_time - record.filling_time) < 3 * fit.filling_time_error
    assert fit.used[int(np.argmax(fit.trace.force))]
    report = fit.solution.solver
    assert abs(report.continuity_residual) <= TOLERANCE and report.max_force_error <= TOLERANCE


@pytest.mark.slow
def test_fit_area_on_an_accelerometers_record_from_the_command_line(tmp_path, capsys):
    record = write_record(tmp_path, truth("g12d-64ft-205fps.toml", 4, 15.0), 200.0, 0.02, accelerometer=True)
    problem = tmp_path / "start.toml"
    cs.write_problem(record.start, problem)
    argv = ["fit-area", str(problem), "--trace", str(record.path), "--time-column", "clock_s"]
    argv += ["--acceleration-column", "accel_g", "--origin", "snatch"]
    argv += ["--degree", "7", "--plot", str(tmp_path / "fit.png")]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "snatch at" in out and "measured peak" in out
    assert (tmp_path / "fit.png").stat().st_size > 0
