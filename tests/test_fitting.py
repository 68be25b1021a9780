"""Fitting the area polynomial to a force trace the solver made from a known area."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import casadi_shock as cs
from casadi_shock.analysis.fitting import FitOptions, fit_area
from casadi_shock.analysis.fitting.options import FIT_COLLOCATION
from casadi_shock.cli import main
from casadi_shock.physics import equations
from casadi_shock.physics.published import COMBINATIONS
from casadi_shock.problem.measurements import Trace, read_trace
from tests.conftest import G12D_205, reefed_reference, run_on_force

DEGREE = 7  # the known area: the Test 44 curve of combinations 1, 4 and 5
NOISE = 50.0  # lbf, about 0.8% of F_max


@pytest.fixture(scope="module")
def truth(g12d_problem):
    """The G-12D with the Test 44 area curve, k = its own a(1), and the trace it makes."""
    problem = g12d_problem.with_combination(4)
    steady = equations.area_ratio(problem.parameters(), 1.0)
    problem = dataclasses.replace(problem, model=cs.ModelConstants(steady_area_ratio=steady))
    solution = cs.solve(problem, FIT_COLLOCATION)
    time = np.linspace(0.0, 1.2 * solution.filling_time, 400)
    return problem, solution, Trace(time, run_on_force(problem, time, FIT_COLLOCATION))


@pytest.fixture(scope="module")
def start(truth):
    """The same system, starting from combination 11's area."""
    problem, _, _ = truth
    return dataclasses.replace(
        problem, inflation=cs.Inflation(area=COMBINATIONS[11].area, inflow=COMBINATIONS[4].inflow)
    )


def area_curves(fit, T):
    return np.polynomial.polynomial.polyval(T, fit.area), np.polynomial.polynomial.polyval(
        T, COMBINATIONS[4].area
    )


@pytest.mark.slow
def test_a_noise_free_trace_is_fitted_back_to_solver_accuracy(truth, start):
    _, solution, trace = truth
    fit = fit_area(start, trace, degree=DEGREE)
    assert fit.filling_time == pytest.approx(solution.filling_time, rel=1e-8)
    assert fit.solution.max_force == pytest.approx(solution.max_force, rel=1e-8)
    assert fit.rms_residual < 1e-7 * solution.max_force
    T = np.linspace(0.15, 1.0, 50)
    fitted, known = area_curves(fit, T)
    np.testing.assert_allclose(fitted, known, atol=1e-8)


@pytest.mark.slow
def test_a_reefed_openings_trace_is_fitted_back_against_the_staged_reference(reefed_problem):
    """The independent staged solver's force over the reefed G-11A's whole opening, made with the
    Test 44 area curve in place of combination 11's: fitted from combination 11's, every stage's
    fill time and force maximum, and the area's shape, come back."""
    truth = dataclasses.replace(
        reefed_problem, inflation=cs.Inflation(combination=11, area=COMBINATIONS[4].area)
    )
    end = cs.solve(truth).filling_time
    time = np.linspace(0.0, 1.15 * end, 400)
    reference = reefed_reference(truth.with_until(float(time[-1])))
    fit = fit_area(reefed_problem, Trace(time, reference["force"](time)), degree=DEGREE)
    known = [stage for stage in reference["stages"]]
    assert len(fit.solution.stages) == len(known)
    for stage, expected in zip(fit.solution.stages, known):
        if expected["filling_time"] is not None:
            assert stage.filling_time == pytest.approx(expected["filling_time"], rel=1e-8)
        assert stage.max_force == pytest.approx(expected["max_force"], rel=1e-8)
    assert fit.filling_time == pytest.approx(end, rel=1e-8)
    assert len(fit.stage_filling_time_errors) == 2
    assert fit.rms_residual < 1e-7 * reference["max_force"]
    # the stages use the area's shape, a(T) / a(1): its scale is fixed by a(1) = k
    T = np.linspace(0.15, 1.0, 50)
    fitted, known_area = area_curves(fit, T)
    np.testing.assert_allclose(fitted / fitted[-1], known_area / known_area[-1], atol=1e-8)
    assert [stage["name"] for stage in fit.to_dict()["stages"]] == ["reefed 1", "disreef"]


@pytest.mark.slow
def test_a_noisy_trace_leaves_the_noise_and_brackets_the_known_area(truth, start):
    _, solution, trace = truth
    rng = np.random.default_rng(2)
    noisy = Trace(trace.time, trace.force + rng.normal(0.0, NOISE, trace.time.size))
    fit = fit_area(start, noisy, degree=DEGREE)
    used = int(fit.used.sum())
    assert fit.rms_residual == pytest.approx(NOISE * np.sqrt(1 - DEGREE / used), rel=0.15)
    # the honest quality: the record's noise found from it, no warning, uncorrelated residuals
    assert fit.noise == pytest.approx(NOISE, rel=0.2) and fit.warnings() == []
    assert abs(fit.residual_correlation) < 0.2 and fit.parameters == DEGREE
    assert fit.rms_share == pytest.approx(fit.rms_residual / np.max(noisy.force))
    assert abs(fit.filling_time - solution.filling_time) < 3 * fit.filling_time_error
    T = np.linspace(0.15, 1.0, 50)
    fitted, known = area_curves(fit, T)
    within = np.abs(fitted - known) <= 3 * fit.area_error(T)
    assert within.mean() >= 0.9
    assert fit.area[0] + sum(fit.area[1:]) == pytest.approx(fit.problem.model.steady_area_ratio, rel=1e-9)


@pytest.mark.slow
def test_fit_area_command(truth, tmp_path, capsys):
    problem, solution, trace = truth
    csv_path = tmp_path / "trace.csv"
    rows = "\n".join(f"{t!r},{f!r}" for t, f in zip(trace.time.tolist(), trace.force.tolist()))
    csv_path.write_text("time,force\n" + rows + "\n")
    start_file = tmp_path / "start.toml"
    cs.write_problem(problem, start_file)
    fitted_file, plot = tmp_path / "fitted.toml", tmp_path / "fit.png"
    argv = ["fit-area", str(start_file), "--trace", str(csv_path), "--degree", "7", "--json"]
    assert main([*argv, "--plot", str(plot), "--write-problem", str(fitted_file)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"area", "filling_time", "rms_residual", "max_force", "standard_errors"} <= set(out)
    assert out["filling_time"] == pytest.approx(solution.filling_time, rel=1e-7)
    assert cs.solve(cs.load_problem(fitted_file)).filling_time == pytest.approx(out["filling_time"], rel=1e-7)
    assert plot.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    "contents, words",
    [
        ("t,force\n0,1\n", "needs the columns 'time' and 'force'"),
        ("time,force\n0,1\n0.1,x\n", "every time and force must be a number"),
        ("time,force\n" + "".join(f"{0.1 * i},{i}\n" for i in range(5)), "10 rows or more"),
        (
            "time,force\n" + "".join(f"{1 - 0.1 * i},{i}\n" for i in range(12)),
            r"time must increase: data row 2 \(t = 0.9 s\) comes before data row 1's \(1 s\)",
        ),
        (
            "time,force\n" + "".join(f"{0.1 * min(i, 6)},{i}\n" for i in range(12)),
            r"data row 8 \(t = 0.6 s\) repeats data row 7's",
        ),
    ],
)
def test_bad_traces_are_refused(tmp_path, contents, words):
    path = tmp_path / "trace.csv"
    path.write_text(contents)
    with pytest.raises(cs.ProblemError, match=words):
        read_trace(path)


def test_bad_fit_options_are_refused(truth):
    problem, _, trace = truth
    with pytest.raises(cs.ProblemError, match="degree must be a whole number from 1 to 10"):
        fit_area(problem, trace, degree=12)
    with pytest.raises(cs.ProblemError, match="nothing to fit"):
        fit_area(problem, trace, fit_area_polynomial=False)
    with pytest.raises(cs.ProblemError, match="regularisation must be a number >= 0"):
        fit_area(problem, trace, regularisation=-1.0)
    with pytest.raises(cs.ProblemError, match="max_area must be a number above the smallest area"):
        fit_area(problem, trace, max_area=1e-5)  # once CasADi's "Ill-posed problem detected"
    with pytest.raises(cs.ProblemError, match="below model.steady_area_ratio"):
        fit_area(problem, trace, max_area=0.5 * problem.model.steady_area_ratio)
    with pytest.raises(cs.ProblemError, match="degree must be a whole number"):
        fit_area(problem, trace, degree=7.0)
    short = Trace(trace.time[:12] * 1e-3, trace.force[:12])  # 12 samples, a few ms
    with pytest.raises(cs.ProblemError, match="the fit has 8 free parameters for 12 samples, fewer than 5"):
        fit_area(problem, short, degree=8)  # a(1) = k: once fitted, with finite standard errors
    for degree in (3, None):  # a start that cannot be made is the caller's to change: every degree's
        with pytest.raises(
            cs.ProblemError, match="after the trace's last sample .* runs past full inflation"
        ):
            fit_area(problem, short, degree=degree)
    with pytest.raises(cs.ProblemError, match="too early to fit an opening"):
        fit_area(problem, short, degree=3, options=cs.FitOptions(after_inflation=False))


@pytest.mark.slow
def test_a_trace_that_ends_before_full_inflation_is_refused(truth, start):
    # its t_f once ran to the last sample and came back as the fit's, with a standard error
    _, solution, trace = truth
    early = trace.time < 0.9 * solution.filling_time
    with pytest.raises(cs.ProblemError, match="runs past full inflation"):
        fit_area(start, Trace(trace.time[early], trace.force[early]), degree=DEGREE)


@pytest.mark.slow
def test_the_inflow_can_be_fitted_instead(truth):
    problem, solution, trace = truth
    start = dataclasses.replace(
        problem, inflation=cs.Inflation(area=COMBINATIONS[4].area, inflow=COMBINATIONS[1].inflow)
    )
    fit = fit_area(start, trace, fit_inflow=True, fit_area_polynomial=False)
    assert fit.fitted == ("inflow",)
    assert fit.area == pytest.approx(COMBINATIONS[4].area, rel=1e-12)
    assert fit.filling_time == pytest.approx(solution.filling_time, rel=1e-6)
    assert fit.rms_residual < 1e-4 * solution.max_force


def test_regularisation_and_bounds_shape_the_fit(truth, start):
    _, _, trace = truth
    smooth = fit_area(start, trace, degree=DEGREE, regularisation=1.0, max_area=0.5)
    T = np.linspace(0.15, 1.0, 61)
    area = np.polynomial.polynomial.polyval(T, smooth.area)
    assert np.all(area <= 0.5 + 1e-8)
    # a bound the area reaches is flagged (a warning too), one it does not is not
    flagged = any("stops on max_area = 0.5" in text for text in smooth.warnings())
    assert flagged == bool(area[:-1].max() >= 0.5 * (1 - 1e-6))
    rough = fit_area(start, trace, degree=DEGREE)
    curvature = [
        np.sum(np.polynomial.polynomial.polyval(T, np.polynomial.polynomial.polyder(f.area, 2)) ** 2)
        for f in (smooth, rough)
    ]
    assert curvature[0] < curvature[1]


def test_the_guides_spline_is_scipys_natural_cubic_spline():
    """The B-spline sum the fit's NLP evaluates against scipy's own natural spline."""
    import casadi as ca
    from scipy.interpolate import CubicSpline

    from casadi_shock.analysis.fitting.problem import natural_spline, spline_coefficients

    values = np.random.default_rng(5).normal(size=40).cumsum()
    u = np.linspace(0.0, 39.0, 301)
    ours = natural_spline(ca.DM(u), ca.DM(spline_coefficients(values)))
    truth = CubicSpline(np.arange(40.0), values, bc_type="natural")(u)
    np.testing.assert_allclose(np.asarray(ours).ravel(), truth, atol=1e-9 * np.max(np.abs(values)))


@pytest.mark.slow
def test_a_second_fit_of_the_same_shape_keeps_nothing_of_the_first(truth, start):
    """The NLP is built once per shape with every number a parameter: fitting trace A and then
    trace B in one thread gives B's fit exactly as a thread that builds afresh for B alone."""
    import concurrent.futures

    _, _, trace = truth
    rng = np.random.default_rng(11)
    a, b = (Trace(trace.time, trace.force + rng.normal(0.0, NOISE, trace.time.size)) for _ in range(2))
    in_turn = [fit_area(start, t, degree=DEGREE) for t in (a, b)]
    with concurrent.futures.ThreadPoolExecutor(1) as pool:  # a new thread builds its own NLPs
        alone = pool.submit(fit_area, start, b, degree=DEGREE).result()
    assert in_turn[0].filling_time != in_turn[1].filling_time
    assert in_turn[1].area == pytest.approx(alone.area, rel=1e-9, abs=1e-12)
    assert in_turn[1].filling_time == pytest.approx(alone.filling_time, rel=1e-12)


@pytest.mark.slow
def test_a_mesh_that_does_not_verify_is_refined_before_the_fit(truth):
    """The start's solve refines a mesh that fails its verification; the fit is made on the
    refined mesh (it once started IPOPT from the refined solve on the coarse mesh's NLP)."""
    problem, _, trace = truth
    coarse = cs.Collocation(drag_only_intervals=2, inflation_intervals=6, degree=5)
    fit = fit_area(problem, trace, degree=4, collocation=coarse)
    assert "refined where its error was largest" in fit.solution.solver.mesh
    # solved afresh from the coarse mesh, refined perhaps elsewhere: within the verification's 1e-6
    assert cs.solve(fit.problem, coarse).filling_time == pytest.approx(fit.filling_time, rel=1e-6)


#: A cheap fit's mesh (as tests/test_threads.py's): one drag-only and six inflation intervals.
SMALL = cs.Collocation(drag_only_intervals=1, inflation_intervals=6, degree=6)


@pytest.fixture(scope="module")
def small():
    """The G-12D's own area, and a noisy 80-sample trace it makes on the small mesh."""
    problem = cs.load_problem(G12D_205)
    solution = cs.solve(problem, SMALL)
    time = np.linspace(0.0, 1.1 * solution.filling_time, 80)
    clean = run_on_force(problem, time, SMALL)
    return problem, Trace(time, clean + np.random.default_rng(4).normal(0.0, 40.0, time.size))


def test_every_sample_past_full_inflation_is_compared_with_the_open_canopy(small):
    """The model runs on to the trace's end, so a sample after full inflation stays in the misfit
    whatever t_f the fit tries; without the open phase those samples are left out."""
    problem, trace = small
    # degree 3 cannot follow the G-12D's area: its rms is several times the record's 40 lbf noise
    with pytest.warns(cs.FitQualityWarning, match="times the record's own noise"):
        fit = fit_area(problem, trace, degree=3, collocation=SMALL)
    assert fit.noise == pytest.approx(40.0, rel=0.35)  # from the record alone
    assert fit.parameters == 3 and fit.to_dict()["parameters"] == 3  # 4 coefficients, a(1) = k
    assert (
        "warning: the rms residual" in fit.describe() and f"{fit.rms_share:.2%} of the peak" in fit.describe()
    )
    assert [stage.kind for stage in fit.solution.stages] == ["inflation", "open"]
    assert fit.solution.end_time == trace.time[-1]
    after = trace.time > fit.filling_time * (1 + FitOptions().window)  # past the window at T = 1
    assert after.sum() >= 5 and fit.used[after].all()
    assert fit.residuals.size == fit.used.sum()
    without = fit_area(problem, trace, degree=3, options=FitOptions(collocation=SMALL, after_inflation=False))
    assert without.solution.stages == () and not without.used[after].any()


def test_options_and_the_old_keywords_give_the_same_fit(small):
    problem, trace = small
    by_keywords = fit_area(problem, trace, degree=3, regularisation=1e-3, window=0.03, collocation=SMALL)
    options = FitOptions(regularisation=1e-3, window=0.03, collocation=SMALL)
    by_options = fit_area(problem, trace, degree=3, options=options)
    np.testing.assert_array_equal(by_options.area, by_keywords.area)
    assert by_options.filling_time == by_keywords.filling_time
    np.testing.assert_array_equal(by_options.residuals, by_keywords.residuals)


def test_the_fits_ipopt_options_reach_ipopt(small):
    problem, trace = small
    hasty = FitOptions(ipopt=cs.IpoptOptions(max_iterations=1), collocation=SMALL)
    with pytest.raises(
        cs.SolverError, match=r"IPOPT ran out of iterations \(Maximum_Iterations_Exceeded, 1 iterations\)"
    ):
        fit_area(problem, trace, degree=3, options=hasty)


def test_options_and_a_keyword_of_theirs_are_not_both_given(small):
    problem, trace = small
    with pytest.raises(TypeError, match="regularisation= and options= are both given"):
        fit_area(problem, trace, regularisation=1.0, options=FitOptions())
    with pytest.raises(TypeError, match="options must be a FitOptions, got dict"):
        fit_area(problem, trace, options={"regularisation": 1.0})


@pytest.mark.parametrize(
    "field, value",
    [
        ("ipopt", 3),
        ("ipopt", cs.SolveOptions()),
        ("constraint_tolerance", 0.0),
        ("constraint_tolerance", 2.0),
        ("constraint_tolerance", "1e-4"),
        ("collocation", None),
        ("regularisation", -1.0),
        ("regularisation", math.inf),
        ("regularisation", math.nan),
        ("regularisation", True),
        ("window", 0.5),
        ("window", -0.01),
        ("window", math.nan),
        ("most_samples", 0),
        ("most_samples", 2.5),
        ("most_samples", True),
        ("rounds", 0),
        ("rounds", "5"),
    ],
)
def test_a_bad_fit_option_is_one_line_naming_it(field, value):
    with pytest.raises(cs.ProblemError) as refused:
        FitOptions(**{field: value})
    message = str(refused.value)
    assert "\n" not in message and message.startswith(f"fit {field} must be") and repr(value) in message


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    st.one_of(
        st.floats(allow_nan=True, allow_infinity=True), st.integers(-3, 3), st.booleans(), st.text(max_size=2)
    )
)
def test_a_fit_window_is_a_half_width_from_0_to_below_a_half(value):
    valid = isinstance(value, (int, float)) and not isinstance(value, bool) and 0 <= value < 0.5
    if valid:
        assert FitOptions(window=value).window == value
    else:
        with pytest.raises(cs.ProblemError, match="^fit window must be a half-width in T"):
            FitOptions(window=value)


def test_fit_options_keep_plain_numbers_and_are_hashable():
    options = FitOptions(regularisation=np.float64(0.5), most_samples=np.int64(200), rounds=np.int32(3))
    assert type(options.regularisation) is float and type(options.most_samples) is int
    assert type(options.rounds) is int
    assert hash(options) == hash(FitOptions(regularisation=0.5, most_samples=200, rounds=3))
