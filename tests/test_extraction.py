"""Inflow extraction: polynomial fits, the round trip through Eq 27, measured area points."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from casadi_shock import ModelConstants, ProblemError, load_problem
from casadi_shock.analysis.extraction import extract_inflow, fit_polynomial
from casadi_shock.physics import equations
from casadi_shock.physics.phases import canopy
from casadi_shock.physics.published import COMBINATIONS
from casadi_shock.problem.measurements import read_area_csv
from tests.conftest import PROBLEMS


def test_fit_recovers_a_polynomial_from_its_own_samples():
    known = COMBINATIONS[4].area  # degree 7, coefficients up to 155 in size
    T = np.linspace(0.15, 1.0, 60)
    fit = fit_polynomial(T, np.polynomial.polynomial.polyval(T, known), 7)
    np.testing.assert_allclose(fit.coefficients, known, rtol=1e-6, atol=1e-8)
    assert fit.rms < 1e-12


def test_fit_of_noisy_samples_reports_the_noise():
    rng = np.random.default_rng(7)
    T = np.linspace(0.0, 1.0, 2001)
    clean = np.polynomial.polynomial.polyval(T, COMBINATIONS[11].area)
    noise = 0.002
    fit = fit_polynomial(T, clean + rng.normal(0.0, noise, T.size), 9)
    # Least squares with 10 parameters leaves (n - 10)/n of the noise variance.
    assert fit.rms == pytest.approx(noise * np.sqrt(1 - 10 / T.size), rel=0.05)
    assert np.max(np.abs(fit(T) - clean)) < 5 * noise / np.sqrt(T.size / 10)


def test_the_rms_of_errors_near_the_largest_float_is_that_of_the_scaled_errors():
    rng = np.random.default_rng(3)
    T = np.linspace(0.0, 1.0, 50)
    values = rng.normal(0.0, 1.0, T.size)
    small, huge = fit_polynomial(T, values, 3), fit_polynomial(T, 1e300 * values, 3)
    assert math.isfinite(huge.rms) and huge.rms == pytest.approx(1e300 * small.rms, rel=1e-9)
    assert huge.max_error == pytest.approx(1e300 * small.max_error, rel=1e-9)


def test_volume_rate_by_automatic_differentiation_matches_finite_differences(g12d_problem):
    params = g12d_problem.parameters()
    n = params.n_coefficients()
    f = canopy(n)
    p = params.vector(n)
    for T in (0.2, 0.5, 0.9):
        h = 1e-6
        volume = [float(f(T + step, p)[1]) for step in (-h, h)]
        assert float(f(T, p)[2]) == pytest.approx((volume[1] - volume[0]) / (2 * h), rel=1e-7)


def steady_at_area_end(problem):
    """The problem with k = a(1), the area curve's own steady value (the report's t_f definition)."""
    a_end = equations.area_ratio(problem.parameters(), 1.0)
    return dataclasses.replace(problem, model=ModelConstants(steady_area_ratio=a_end))


@pytest.mark.parametrize(
    "stem, combination, filling_time",
    [
        ("c9-28ft-test44-255fps", 5, 0.93),  # Table II: combination 5 from Test 44
        ("c9-28ft-test01-225fps", 4, 1.025),
        ("model-3ft-test06-70fps", 6, 0.21),
        ("g12d-64ft-205fps", 11, 2.94),
    ],
)
def test_round_trip_gives_back_the_filling_time(stem, combination, filling_time):
    problem = steady_at_area_end(load_problem(PROBLEMS / f"{stem}.toml").with_combination(combination))
    extraction = extract_inflow(problem, filling_time)
    assert abs(extraction.volume_mismatch) < 1e-12
    assert abs(extraction.roundtrip_error) < 1e-3
    assert extraction.inflow.degree == 10
    assert extraction.inflow.rms < 0.01 * np.sqrt(np.mean(extraction.inflow_ratio**2))


def test_round_trip_with_the_report_k_where_the_area_reaches_it(c9_problem):
    # Combinations 1, 4, 5 share an area curve ending at a(1) = 0.41986, k = 0.42.
    problem = c9_problem.with_combination(5)
    extraction = extract_inflow(problem, 0.93)
    assert abs(extraction.volume_mismatch) < 1e-3
    assert abs(extraction.roundtrip_error) < 1e-3


def test_round_trip_is_off_by_the_volume_an_overinflated_area_curve_adds(g12d_problem):
    # Combination 11's area ends at a(1) = 0.456 > k = 0.42: the inflow extracted with it brings
    # in V(1) - V(T_0) > V_max - V(T_0), so Eq 27 is met sooner.
    problem = g12d_problem
    extraction = extract_inflow(problem, 2.94)
    assert extraction.volume_mismatch > 0.03
    assert extraction.roundtrip_error < -0.01


def test_measured_area_points_are_fitted_first(tmp_path, c9_problem):
    problem = c9_problem.with_combination(5)
    T = np.linspace(0.0, 1.0, 41)
    path = tmp_path / "area.csv"
    values = np.polynomial.polynomial.polyval(T, COMBINATIONS[5].area)
    rows = "\n".join(f"{float(t)!r},{float(a)!r}" for t, a in zip(T, values))
    path.write_text("T,S_p/S_o\n" + rows + "\n")
    from_points = extract_inflow(problem, 0.93, area_csv=path, area_degree=7)
    from_polynomial = extract_inflow(problem, 0.93)
    assert from_points.area_fit.rms < 1e-12
    np.testing.assert_allclose(from_points.area, COMBINATIONS[5].area, rtol=1e-6, atol=1e-8)
    assert from_points.roundtrip_filling_time == pytest.approx(
        from_polynomial.roundtrip_filling_time, rel=1e-7
    )


@pytest.mark.parametrize(
    "contents, words",
    [
        ("T,area\n0.1,0.2\n0.3\n", "data row 2 must be two numbers"),
        ("T,area\n0.1,0.2\n0.05,0.3\n", "T must increase through [0, 1]"),
        ("T,area\n0.5,0.2\n1.5,0.3\n", "T must increase through [0, 1]"),
        ("T,area\n0.1,nan\n0.2,0.3\n", "must be finite"),
    ],
)
def test_bad_area_files_are_refused(tmp_path, contents, words):
    path = tmp_path / "area.csv"
    path.write_text(contents)
    with pytest.raises(ProblemError, match=words.replace("[", r"\[").replace("]", r"\]")):
        read_area_csv(path)


@pytest.mark.parametrize(
    "options, words",
    [
        ({"filling_time": -1.0}, "filling time must be a positive number"),
        ({"filling_time": float("nan")}, "filling time must be a positive number"),
        ({"filling_time": 0.93, "degree": 11}, "degree must be a whole number from 0 to 10"),
    ],
)
def test_bad_extraction_options_are_refused(options, words, c9_problem):
    problem = c9_problem
    with pytest.raises(ProblemError, match=words):
        extract_inflow(problem, **options)
