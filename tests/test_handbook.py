"""The handbook methods: Pflanz's X_1 against its own ODE integrated by scipy and its analytic
limits, Knacke's force and the fill constant, and the comparison of a problem's methods."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import casadi_shock as cs
from casadi_shock import handbook
from casadi_shock.analysis.compare import compare, compare_report, describe_report
from casadi_shock.cli import main
from casadi_shock.errors import ProblemError
from casadi_shock.figures import comparison_figure
from tests.conftest import PROBLEMS


def pflanz_by_integration(A: float, j: float) -> float:
    """The maximum over tau in [0, 1] of the drag over q_s (C_D S), integrating du/dtau =
    -u^2 tau^j / A (u = v / v_s: the load's deceleration by a drag area growing as tau^j
    without gravity) and sampling densely."""
    tau = np.linspace(0.0, 1.0, 20001)
    found = solve_ivp(lambda t, u: -(u**2) * t**j / A, (0, 1), [1.0], t_eval=tau, rtol=1e-12, atol=1e-14)
    return float(np.max(found.y[0] ** 2 * tau**j))


@settings(max_examples=40, deadline=None)
@given(A=st.floats(0.01, 100.0), j=st.sampled_from([0.5, 1.0, 2.0, 3.0, 6.0]))
def test_the_force_reduction_is_the_maximum_of_its_own_motion(A, j):
    assert handbook.pflanz_force_reduction(A, j) == pytest.approx(pflanz_by_integration(A, j), rel=1e-6)


def test_the_analytic_limits():
    # A heavy load (the infinite-mass condition): X_1 -> 1, as 1 - 2/(A (j + 1))
    for j in (0.5, 1.0, 2.0):
        A = 1e6
        assert handbook.pflanz_force_reduction(A, j) == pytest.approx(1 - 2 / (A * (j + 1)), rel=1e-9)
    # A light load: the maximum inside the filling, ((j+2)/(2(j+1)))^2 (A j (j+1)/(j+2))^(j/(j+1))
    for j in (0.5, 1.0, 2.0):
        A = 1e-3
        interior = ((j + 2) / (2 * (j + 1))) ** 2 * (A * j * (j + 1) / (j + 2)) ** (j / (j + 1))
        assert handbook.pflanz_force_reduction(A, j) == pytest.approx(interior, rel=1e-12)
        assert handbook.pflanz_time_of_peak(A, j) < 1
    # j = 2, A = 1: the maximum would fall after the filling, so X_1 = x(1) = (1 + 1/3)^-2
    assert handbook.pflanz_force_reduction(1.0, 2.0) == pytest.approx(0.5625, rel=1e-15)
    assert handbook.pflanz_time_of_peak(1.0, 2.0) == 1.0


def test_the_force_reduction_rises_with_the_ballistic_parameter():
    A = np.logspace(-3, 3, 61)
    for j in (0.5, 1.0, 2.0):
        X = [handbook.pflanz_force_reduction(a, j) for a in A]
        assert np.all(np.diff(X) > 0) and X[-1] < 1


def test_knacke_force_fill_constant_and_ballistic_parameter():
    assert handbook.knacke_force(100.0, 50.0, 1.7, 0.5) == pytest.approx(4250.0)
    assert handbook.fill_constant_time(8.0, 28.0, 224.0) == pytest.approx(1.0)
    assert handbook.ballistic_parameter(2.0, 0.002, 100.0, 200.0, 1.0) == pytest.approx(0.1)
    for bad in (0.0, -1.0, math.nan, math.inf, True):
        with pytest.raises(ProblemError):
            handbook.pflanz_force_reduction(bad, 2.0)
    with pytest.raises(ProblemError, match="unknown canopy type"):
        handbook.canopy("parasail")
    for row in handbook.CANOPIES.values():
        low, high = row.drag_coefficient
        assert 0 < low <= high < 2 and row.opening_force_coefficient >= 1 and row.source


def test_the_comparison_holds_each_method_to_its_formula(g12d_problem):
    problem = g12d_problem
    found = compare(problem)
    solution = cs.solve(problem)
    ours, *handbook_rows = found.methods
    assert ours.filling_time == solution.filling_time and ours.max_force == solution.max_force
    params = problem.parameters()
    drag = params.drag_coefficient * params.steady_area_ratio * math.pi * params.diameter**2 / 4
    q = 0.5 * params.density * params.velocity**2
    kind = handbook.canopy("flat circular")
    for row in handbook_rows:
        A = 2 * params.load_mass / (params.density * drag * params.velocity * row.filling_time)
        assert row.ballistic_parameter == pytest.approx(A, rel=1e-12)
        X1 = handbook.pflanz_force_reduction(A, kind.exponent)
        factor = kind.opening_force_coefficient if row.method.startswith("Knacke") else 1.0
        assert row.max_force == pytest.approx(factor * X1 * q * drag, rel=1e-12)
    fill = [row for row in handbook_rows if "fill constant" in row.method]
    assert fill and fill[0].filling_time == pytest.approx(8 * params.diameter / params.velocity)
    assert found.measured_max_force == problem.measured.max_force


def test_a_tethered_canopy_has_no_force_reduction(g12d_problem):
    problem = g12d_problem
    tethered = dataclasses.replace(problem, load=cs.Load(tethered=True))
    found = compare(tethered)
    for row in found.methods[1:]:
        assert row.force_reduction == 1.0
    # its infinite ballistic parameter is null in JSON (it was the invalid token Infinity)
    summary = json.loads(json.dumps(found.to_dict(), allow_nan=False))
    assert all(row["ballistic_parameter"] is None for row in summary["methods"][1:])


def test_a_report_case_without_a_measured_force_keeps_its_row(tmp_path):
    for path in PROBLEMS.glob("*.toml"):
        text = path.read_text()
        if path.stem == "g12d-64ft-205fps":
            text = text.split("[measured]")[0]  # (and [ranges] after it)
        (tmp_path / path.name).write_text(text)
    found = compare_report(tmp_path)
    assert found["g12d-64ft-205fps"].measured_max_force is None
    row = next(line for line in describe_report(found).splitlines() if line.startswith("g12d-64ft-205fps "))
    assert row.split() == ["g12d-64ft-205fps", "none"]  # once a TypeError
    comparison_figure(tmp_path / "report.png", found)  # the measured cases only


def test_compare_from_the_command_line(capsys, tmp_path, g12d_path):
    assert main(["compare", str(g12d_path), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["methods"][0]["method"].startswith("casadi-shock")
    plot = tmp_path / "compare.png"
    assert main(["compare", "--report", "--plot", str(plot)]) == 0
    out = capsys.readouterr().out
    assert "g11a-100ft-4550lb-184fps" in out and plot.stat().st_size > 0
    assert main(["compare"]) == 2
    assert "give a problem file or --report" in capsys.readouterr().err
    assert main(["compare", str(g12d_path), "--canopy", "parasail"]) == 2
    assert "unknown canopy type" in capsys.readouterr().err
