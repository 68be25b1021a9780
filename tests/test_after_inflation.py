"""The open canopy after full inflation (docs/explanation/model.md, "After full inflation"): a solve run on
past full inflation against the independent scipy solver, the jump of the force at full
inflation, the closed form without gravity, the tethered canopy's drag, the derivatives by finite
differences, bad input, and the sweep, file and CLI paths."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import casadi_shock as cs
from casadi_shock.cli import main
from casadi_shock.errors import ProblemError
from casadi_shock.physics.parameters import SCALARS
from casadi_shock.problem.sections import Load
from casadi_shock.solver.history import Trajectory
from casadi_shock.solver.single import collocate
from tests.conftest import G12D_205, PROBLEM_FILES, REEFED_FILES, assert_stages_agree
from tests.conftest import reefed_reference as reference_of

#: How long past full inflation the solves run, s.
RUN_ON = 2.0
#: The files the quick run takes; the slow run takes every problem file.
QUICK = (
    "g12d-64ft-205fps",
    "c9-28ft-test44-255fps",
    "model-3ft-test06-70fps",
    "g11a-100ft-4550lb-184fps-reefed",
)


def run_on(problem: cs.Problem, seconds: float = RUN_ON) -> cs.Problem:
    """The problem run on for ``seconds`` past its full inflation."""
    return problem.with_until(cs.solve(problem).filling_time + seconds)


def _files():
    for path in [*PROBLEM_FILES, *REEFED_FILES]:
        marks = () if path.stem in QUICK else (pytest.mark.slow,)
        yield pytest.param(path, id=path.stem, marks=marks)


@pytest.mark.parametrize("path", _files())
def test_every_problem_run_on_agrees_with_the_independent_solver(path):
    problem = run_on(cs.load_problem(path))
    solution = cs.solve(problem)
    reference = reference_of(problem)
    assert_stages_agree(solution, reference)
    opened = solution.stages[-1]
    assert opened.kind == "open" and opened.end == problem.deployment.until == solution.end_time
    assert solution.final_velocity == pytest.approx(reference["final_velocity"], rel=1e-7)
    assert solution.filling_time == solution.stages[-2].end  # full inflation, not the run's end
    # the open phase's velocity is verified at each interval's end, its histories between them
    times = np.linspace(opened.start, opened.end, 41)[1:]
    found = solution.history_at(time=times)
    speed = max(
        problem.deployment.velocity, np.sqrt(problem.parameters().gravity * problem.parachute.diameter)
    )
    np.testing.assert_allclose(found.velocity, reference["velocity"](times), rtol=0, atol=1e-7 * speed)
    np.testing.assert_allclose(
        found.force, reference["force"](times), rtol=1e-6, atol=1e-6 * opened.max_force
    )


def test_running_on_leaves_the_opening_as_it_was(g12d_problem):
    plain = cs.solve(g12d_problem)
    run = cs.solve(g12d_problem, until=plain.filling_time + RUN_ON)
    assert [stage.name for stage in run.stages] == ["inflation", "open"]
    assert run.filling_time == pytest.approx(plain.filling_time, rel=1e-10)
    assert run.stages[0].max_force == pytest.approx(plain.max_force, rel=1e-10)
    assert run.stages[0].time_of_max_force == pytest.approx(plain.time_of_max_force, rel=1e-9)
    assert run.final_velocity == pytest.approx(plain.final_velocity, rel=1e-10)
    times = np.linspace(0.0, plain.filling_time, 40)[:-1]  # at t_f itself: after the jump
    np.testing.assert_allclose(
        run.history_at(time=times).force, plain.history_at(time=times).force, rtol=1e-9
    )
    np.testing.assert_allclose(
        run.history_at([0.3, 0.7]).force, plain.history_at([0.3, 0.7]).force, rtol=1e-9
    )
    assert plain.stages == () and plain.end_time == plain.filling_time


def test_the_force_drops_at_full_inflation_by_the_mass_derivative_term(g12d_problem):
    """At T = 1 the term -(v/m_T)(1/t_f) d(m_i + m_a)/dT of Eq 22 switches off, so Eq 28's force
    drops by m_s v (dm/dT) / (m_T t_f); with Eqs 15 and 16, d(m_i + m_a)/dT = (1.5 m_i + 2.5 m_a)
    a'(1) / a(1)."""
    solution = cs.solve(g12d_problem, until=5.0)
    history, params = solution.history, g12d_problem.parameters()
    end = np.flatnonzero(np.diff(history.time) == 0)[-1]  # full inflation, held twice on the grid
    assert history.time[end] == pytest.approx(solution.filling_time, rel=1e-12)
    assert history.stage[end] == 1 and history.stage[end + 1] == 2
    area = np.polynomial.Polynomial(params.area)
    m_i, m_a = history.included_mass[end], history.apparent_mass[end]
    added_rate = (1.5 * m_i + 2.5 * m_a) * area.deriv()(1.0) / area(1.0)
    total = params.load_mass + params.suspension_mass + params.parachute_mass + m_i + m_a
    drop = params.load_mass * history.velocity[end] * added_rate / (total * solution.filling_time)
    assert history.force[end] - history.force[end + 1] == pytest.approx(drop, rel=1e-7)
    # the canopy keeps its state at T = 1: its masses and inlet are held
    after = history.stage == 2
    for column in ("included_mass", "apparent_mass", "inlet_diameter", "volume", "filled_share"):
        assert np.ptp(getattr(history, column)[after]) == pytest.approx(
            0.0, abs=1e-12 * np.max(getattr(history, column))
        )


def test_without_gravity_the_open_canopy_follows_the_closed_form_of_constant_drag(g12d_problem):
    """dv/dt = -rho v^2 (C_D S) / (2 m_T) at constant area and mass: v = v_0 / (1 + rho v_0
    (C_D S)(t - t_0) / (2 m_T))."""
    problem = g12d_problem.with_until(8.0)
    structure, p = problem.structure(), problem.staged_vector().copy()
    p[SCALARS.index("gravity")] = 0.0
    found = collocate(problem.parameters(), structure=structure, vector=p)
    history = Trajectory(found.transcription, found.p, found.w).history()
    after = history.stage == 2
    t, v = history.time[after], history.velocity[after]
    params = problem.parameters()
    area = float(np.polynomial.Polynomial(params.area)(1.0))
    masses = history.included_mass[after][0] + history.apparent_mass[after][0]
    masses += params.load_mass + params.suspension_mass + params.parachute_mass
    drag = params.load_drag_area + params.drag_coefficient * np.pi * params.diameter**2 / 4 * area
    closed = v[0] / (1 + params.density * v[0] * drag * (t - t[0]) / (2 * masses))
    assert t[-1] == 8.0
    np.testing.assert_allclose(v, closed, rtol=1e-7)


def test_a_tethered_canopy_after_full_inflation_holds_its_steady_drag(g12d_problem):
    problem = dataclasses.replace(g12d_problem, load=Load(tethered=True))
    solution = cs.solve(run_on(problem))
    reference = reference_of(run_on(problem))
    params = problem.parameters()
    area = float(np.polynomial.Polynomial(params.area)(1.0))
    drag = (
        0.5 * params.density * params.velocity**2 * params.drag_coefficient * np.pi * params.diameter**2 / 4
    )
    opened = solution.stages[-1]
    assert opened.max_force == pytest.approx(drag * area, rel=1e-9)  # v = v_s to IPOPT's tolerance
    assert opened.max_force == pytest.approx(reference["stages"][-1]["max_force"], rel=1e-9)
    force = solution.history.force[solution.history.stage == 2]
    assert np.ptp(force) <= 1e-12 * drag


KEYS = ("deployment.velocity", "load.weight", "parachute.diameter")


@pytest.mark.parametrize("path", [G12D_205, REEFED_FILES[0]], ids=["G-12D", "reefed G-11A"])
def test_the_derivatives_of_the_open_phase_agree_with_finite_differences(path):
    problem = run_on(cs.load_problem(path))
    found = cs.sensitivities(problem, wrt=list(KEYS))
    assert {"open.max_force", "open.time_of_max_force"} <= set(found.derivatives)

    def results(case):
        solution = cs.solve(case)
        out = {name: getattr(solution, name) for name in ("filling_time", "max_force", "final_velocity")}
        out.update(cs.solver.solution.stage_results(solution.stages))
        return out

    for key in KEYS:
        x = problem.value(key)
        step = 1e-5 * abs(x)
        up, down = (results(problem.with_value(key, x + s)) for s in (step, -step))
        for result, value in up.items():
            difference = (value - down[result]) / (2 * step)
            exact = found.derivatives[result][key]
            assert exact == pytest.approx(difference, rel=1e-4, abs=1e-9 * abs(value) / step), (key, result)


def test_a_sweep_run_on_takes_the_chained_fast_path_and_matches_single_solves(g12d_problem):
    problem = g12d_problem.with_until(6.0)
    speeds = np.linspace(180.0, 240.0, 6)
    table = cs.sweep(problem, {"deployment.velocity": speeds}, progress=False)
    assert list(table.status) == ["ok"] * len(speeds)
    assert set(table.solved_by) == {"Newton"} and set(table.verified_by) == {"CVODES"}
    for i, speed in enumerate(speeds):
        single = cs.solve(problem.with_value("deployment.velocity", speed))
        assert table.results["open.max_force"][i] == pytest.approx(single.stages[-1].max_force, rel=1e-9)
        assert table.results["filling_time"][i] == pytest.approx(single.filling_time, rel=1e-9)


def test_a_problem_file_runs_on_to_its_deployment_until(g12d_problem, tmp_path):
    path = tmp_path / "run-on.toml"
    cs.write_problem(g12d_problem.with_until(5.5), path)
    assert "until = 5.5" in path.read_text()
    again = cs.load_problem(path)
    assert again.deployment.until == 5.5
    solution = cs.solve(again)
    assert solution.end_time == 5.5 and solution.stages[-1].name == "open"
    assert cs.solve(again, until=4.0).end_time == 4.0  # the call's until over the file's


@pytest.mark.parametrize(
    "until, words",
    [
        (1.0, "deployment.until: 1 s is before the opening ends, at 2.838 s"),
        (0.0, "deployment.until"),
        (-3.0, "deployment.until"),
        (float("nan"), "deployment.until"),
        ("soon", "deployment.until"),
        (True, "deployment.until"),
    ],
)
def test_bad_until_is_one_clear_line(g12d_problem, until, words):
    with pytest.raises(ProblemError) as raised:
        cs.solve(g12d_problem, until=until)
    message = str(raised.value)
    assert words in message and "\n" not in message


def test_a_reefed_run_that_ends_before_its_cutters_fire_is_bad_input(reefed_problem):
    with pytest.raises(ProblemError, match="deployment.until: 5 s is before the last cutters fire, at 6 s"):
        reefed_problem.with_until(5.0)
    with pytest.raises(ProblemError, match="deployment.until: 7 s is before the opening ends"):
        cs.solve(reefed_problem, until=7.0)


def test_the_cli_runs_on_with_until(capsys, tmp_path):
    csv = tmp_path / "history.csv"
    assert main(["solve", str(G12D_205), "--until", "5", "--json", "--csv", str(csv)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert [stage["name"] for stage in summary["stages"]] == ["inflation", "open"]
    assert summary["stages"][-1]["end"] == 5.0 and summary["units"]["end"] == "s"
    rows = csv.read_text().splitlines()
    assert float(rows[-1].split(",")[0]) == pytest.approx(5.0)
    assert main(["solve", str(G12D_205), "--until", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "deployment.until: 1 s is before the opening ends" in err and err.count("\n") == 0


def test_solve_sets_a_record_beside_the_result_run_on_to_its_end(g12d_problem, tmp_path, capsys):
    time = np.linspace(0.0, 4.0, 200)
    force = 0.9 * cs.solve(g12d_problem, until=4.0).history_at(time=time).force  # a record 10% lower
    record = tmp_path / "record.csv"
    record.write_text("time,force\n" + "".join(f"{t},{f}\n" for t, f in zip(time, force)))
    plot = tmp_path / "beside.png"
    assert main(["solve", str(G12D_205), "--trace", str(record), "--plot", str(plot), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["stages"][-1]["end"] == 4.0  # run on to the record's end
    assert summary["record"]["max_force"] == pytest.approx(force.max())
    assert summary["units"]["record.max_force"] == "lbf" and plot.stat().st_size > 0
    assert main(["solve", str(G12D_205), "--trace", str(record)]) == 0
    assert "record: 200 samples to 4 s" in capsys.readouterr().out
    solution = cs.solve(g12d_problem, until=4.0)
    labels = [line.get_label() for line in solution.plot(trace=cs.Trace(time, force)).get_lines()]
    assert labels[0] == f"record, peak {force.max():.6g} lbf" and "calculated" in labels
