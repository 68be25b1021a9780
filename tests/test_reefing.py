"""Reefed stages (docs/explanation/model.md, "Extensions beyond the report"): every stage's fill time, force
maximum and its time against the independent scipy solver, the limits, the derivatives by
finite differences, bad input, and the batch, CLI and thread paths."""

from __future__ import annotations

import dataclasses
import json
from concurrent.futures import ThreadPoolExecutor

import hypothesis
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

import casadi_shock as cs
from casadi_shock.cli import main
from casadi_shock.errors import ProblemError
from casadi_shock.numerics import guess
from casadi_shock.numerics.transcription import chain_transcription
from casadi_shock.physics.parameters import SCALARS
from casadi_shock.physics.stages import stage_geometry
from casadi_shock.problem.files import problem_from_dict
from casadi_shock.problem.sections import Inflation, Load, Reefing
from casadi_shock.solver.single import collocate
from tests.conftest import G11A_REEFED as EXAMPLE
from tests.conftest import REEFED_FILES, assert_stages_agree
from tests.conftest import reefed_reference as reference_of


@pytest.fixture(scope="module")
def example(reefed_problem) -> cs.Problem:
    """The reefed G-11A: conftest's ``reefed_problem``, by this module's name for it."""
    return reefed_problem


def with_lines(problem: cs.Problem, *lines: tuple) -> cs.Problem:
    reefing = tuple(Reefing(*line, number=i) for i, line in enumerate(lines, start=1))
    return dataclasses.replace(problem, reefing=reefing)


def explicit(problem: cs.Problem) -> cs.Problem:
    """One line, every stage's functions given (no combination): a_1 = k_r T^2, then k_r +
    (k - k_r) T^2, constant inflows."""
    k_r, k = 0.10, problem.model.steady_area_ratio
    reefing = (Reefing(50.0, k_r, 6.0, area=(0.0, 0.0, k_r), inflow=(0.35, 0.1), number=1),)
    inflation = Inflation(area=(k_r, 0.0, k - k_r), inflow=(0.3,))
    return dataclasses.replace(problem, reefing=reefing, inflation=inflation)


CASES = {
    "the G-11A example": lambda p: p,
    "two lines": lambda p: with_lines(p, (40.0, 0.06, 5.0), (70.0, 0.16, 8.0)),
    "a short hold": lambda p: with_lines(p, (50.0, 0.10, 4.7)),
    "every stage's functions given": explicit,
    "tethered": lambda p: dataclasses.replace(p, load=Load(tethered=True)),
    "a second line taut from its stage's start": lambda p: with_lines(
        p, (40.0, 0.06, 5.0), (45.0, 0.16, 8.0)
    ),
    "a first line taut from T_0": lambda p: with_lines(p, (10.0, 0.06, 25.0)),
    "a light load, slow": lambda p: p.with_values(
        {"load.weight": 1500.0, "deployment.velocity": 120.0, "reefing.1.cutter_time": 10.0}
    ),
    # its reefed stage's force maximum lies early, in the free segment, which the refinement
    # must refine although that segment's own error is small
    "an early peak before the line is taut": lambda p: p.with_values(
        {
            "reefing.1.line_length": 57.3057,
            "reefing.1.area_ratio": 0.111863,
            "reefing.1.cutter_time": 19.2329,
            "load.weight": 655.821,
            "deployment.velocity": 98.8721,
            "deployment.angle": 54.4203,
        }
    ),
}


@pytest.mark.parametrize("name", CASES)
def test_every_stage_agrees_with_the_independent_solver(example, name):
    problem = CASES[name](example)
    solution = cs.solve(problem)
    reference = reference_of(problem)
    assert_stages_agree(solution, reference)
    assert solution.final_velocity == pytest.approx(reference["final_velocity"], rel=1e-6)
    assert solution.filling_time == solution.stages[-1].end
    sampled = solution.history
    inside = np.diff(sampled.time, append=np.inf) > 0  # each boundary's later value
    times = np.minimum(sampled.time[inside], reference["stages"][-1]["end"])
    assert np.allclose(sampled.force[inside], reference["force"](times), rtol=1e-6)


@pytest.mark.parametrize("name", ["the G-11A example", "two lines", "every stage's functions given"])
def test_the_guess_finds_each_kink_by_newton_in_its_bracket_or_else_by_brentq(example, name, monkeypatch):
    problem = CASES[name](example)
    structure, p = problem.structure(), problem.staged_vector()
    tr = chain_transcription(structure, cs.Collocation())
    geometry = stage_geometry(structure)
    kinks = guess._kinks(tr, p)
    for stage, T_r in enumerate(kinks):
        low = p[SCALARS.index("drag_only_until")] if stage == 0 else 0.0
        expected = brentq(lambda T, stage=stage: float(geometry(T, p)[2 * stage]), low, 1.0, xtol=1e-15)
        assert T_r == pytest.approx(expected, abs=1e-13)
    # where Newton's root leaves its bracket, brentq solves on the bracket
    monkeypatch.setattr(guess, "_kink_newton", lambda structure, stage: lambda start, p: -1.0)
    np.testing.assert_allclose(guess._kinks(tr, p), kinks, atol=1e-13)


def test_every_worked_example_solves_and_verifies():
    assert REEFED_FILES
    for path in REEFED_FILES:
        solution = cs.solve(path)
        assert abs(solution.solver.continuity_residual) <= 1e-6
        assert solution.solver.max_force_error <= 1e-6


def test_a_hold_without_gravity_follows_the_closed_form_of_constant_drag(example):
    """dv/dt = -rho v^2 (C_D S) / (2 m_T) at constant area and mass: v = v_0 / (1 + rho v_0
    (C_D S)(t - t_0) / (2 m_T))."""
    structure, p = example.structure(), example.staged_vector().copy()
    p[SCALARS.index("gravity")] = 0.0
    p[structure.line_index(0, "cutter_time")] = 12.0  # without gravity the reefed stage fills later
    found = collocate(example.parameters(), structure=structure, vector=p)
    hold = next(stage for stage in found.stages if stage.kind == "hold")
    trajectory = cs.solver.history.Trajectory(found.transcription, found.p, found.w)
    history = trajectory.history()
    number = [stage.name for stage in found.stages].index(hold.name) + 1
    at = history.stage == number
    t, v = history.time[at], history.velocity[at]
    params = example.parameters()
    k_r = example.reefing[0].area_ratio
    masses = history.included_mass[at][0] + history.apparent_mass[at][0] + params.load_mass
    drag = params.drag_coefficient * np.pi * params.diameter**2 / 4 * k_r
    closed = v[0] / (1 + params.density * v[0] * drag * (t - t[0]) / (2 * masses))
    assert np.allclose(v, closed, rtol=1e-6)  # the tolerance every solution is verified to
    assert np.ptp(history.included_mass[at]) == 0  # the masses are held


def test_a_heavy_reefed_load_without_gravity_tends_to_the_tethered_canopy(example):
    late = example.with_value("reefing.1.cutter_time", 12.0)  # without gravity stages fill later
    limit = cs.solve(dataclasses.replace(late, load=Load(tethered=True)))
    gaps = []
    for weight in (1e7, 1e8, 1e9):
        heavy = late.with_value("load.weight", weight)
        structure, p = heavy.structure(), heavy.staged_vector().copy()
        p[SCALARS.index("gravity")] = 0.0
        found = collocate(example.parameters(), structure=structure, vector=p)
        gaps.append(
            max(
                abs(a.filling_time / b.filling_time - 1)
                for a, b in zip(found.stages, limit.stages)
                if b.filling_time is not None
            )
        )
    assert all(8 < before / after < 12 for before, after in zip(gaps, gaps[1:]))  # as 1/m_s
    assert gaps[-1] < 2e-4


KEYS = (
    "reefing.1.cutter_time",
    "reefing.1.line_length",
    "reefing.1.area_ratio",
    "deployment.velocity",
    "inflation.area.4",
)


def _results(solution) -> dict[str, float]:
    out = {name: getattr(solution, name) for name in ("filling_time", "max_force", "final_velocity")}
    out.update(cs.solver.solution.stage_results(solution.stages))
    return out


def test_the_derivatives_of_every_stage_agree_with_finite_differences(example):
    found = cs.sensitivities(example, wrt=list(KEYS))
    for key in KEYS:
        x = example.value(key)
        step = 1e-5 * abs(x)
        up, down = (_results(cs.solve(example.with_value(key, x + s))) for s in (step, -step))
        for result, value in up.items():
            difference = (value - down[result]) / (2 * step)
            exact = found.derivatives[result][key]
            assert exact == pytest.approx(difference, rel=1e-4, abs=1e-9 * abs(value) / step), (key, result)
    # the cutter time moves the disreef stage and nothing before it
    assert found.derivatives["reefed_1.filling_time"]["reefing.1.cutter_time"] == 0
    assert found.derivatives["disreef.time_of_max_force"]["reefing.1.cutter_time"] != 0


def test_the_derivatives_of_explicit_stage_functions(example):
    problem = explicit(example)
    keys = ["reefing.1.area.2", "reefing.1.inflow.0", "inflation.inflow.0"]
    found = cs.sensitivities(problem, wrt=keys)
    for key in keys:
        x = problem.value(key)
        step = 1e-6 * max(abs(x), 1e-2)
        up, down = (_results(cs.solve(problem.with_value(key, x + s))) for s in (step, -step))
        for result in ("reefed_1.filling_time", "disreef.filling_time", "disreef.max_force"):
            difference = (up[result] - down[result]) / (2 * step)
            assert found.derivatives[result][key] == pytest.approx(difference, rel=1e-4), (key, result)


def test_a_sweep_of_cutter_times_takes_the_fast_path_with_a_column_per_stage(example):
    """Newton's steps from the anchor's prediction, every case verified as a single solve is,
    and every stage's results those of the independent solver."""
    times = [5.0, 6.0, 6.5, 7.0, 8.0]
    table = cs.sweep(example, {"reefing.1.cutter_time": times}, progress=False)
    assert list(table.status) == ["ok"] * len(times)
    assert set(table.solved_by) == {"Newton"} and set(table.verified_by) == {"CVODES"}
    for i, t in enumerate(times):
        case = example.with_value("reefing.1.cutter_time", t)
        reference = reference_of(case)
        for found, expected in zip(("reefed_1", "hold_1", "disreef"), reference["stages"]):
            for result in ("max_force", "time_of_max_force"):
                assert table.results[f"{found}.{result}"][i] == pytest.approx(expected[result], rel=1e-7)
        assert table.results["max_force"][i] == pytest.approx(reference["max_force"], rel=1e-7)
        assert table.results["filling_time"][i] == pytest.approx(reference["stages"][-1]["end"], rel=1e-7)
        single = cs.solve(case)  # IPOPT's answer on the same mesh, to Newton's tolerance
        assert table.results["disreef.max_force"][i] == pytest.approx(single.stages[-1].max_force, rel=1e-9)
    early = cs.sweep(example, {"reefing.1.cutter_time": [3.0]}, progress=False)
    assert early.status[0] == "bad input" and "before the reefed inflation ends" in early.reason[0]


def test_threads_solve_reefed_openings_as_one_does(example):
    cases = [example.with_value("reefing.1.cutter_time", t) for t in (5.0, 6.0, 7.0, 8.0)]
    serial = [cs.solve(case) for case in cases]
    with ThreadPoolExecutor(max_workers=4) as pool:
        together = list(pool.map(lambda case: [cs.solve(case) for _ in range(3)], cases))
    for alone, runs in zip(serial, together):
        for solution in runs:
            assert solution.stages == alone.stages
            np.testing.assert_array_equal(solution.history.force, alone.history.force)


def test_the_cli_prints_a_line_per_stage_and_json_stages(capsys):
    assert main(["solve", str(EXAMPLE)]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in ("reefed 1", "hold 1", "disreef"))
    assert main(["solve", str(EXAMPLE), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert [stage["name"] for stage in summary["stages"]] == ["reefed 1", "hold 1", "disreef"]
    assert summary["stages"][1]["filling_time"] is None


def test_a_line_taut_from_its_stage_start_has_no_free_segment(example):
    problem = with_lines(example, (40.0, 0.06, 5.0), (45.0, 0.16, 8.0))
    assert problem.structure().taut_at_start == (False, True)
    found = collocate(problem.parameters(), structure=problem.structure(), vector=problem.staged_vector())
    timing = np.asarray(found.transcription.timing(found.w, found.p))
    free = [i for i, s in enumerate(found.transcription.segments) if s.kind == "free" and s.stage == 1]
    assert timing[0, free[0]] == timing[1, free[0]] == 0.0  # T_r is the stage's start


def test_a_written_reefed_problem_reads_back(example, tmp_path):
    path = tmp_path / "reefed.toml"
    cs.write_problem(explicit(example), path)
    again = cs.load_problem(path)
    assert again.reefing == explicit(example).reefing
    assert again.staged_vector().tolist() == explicit(example).staged_vector().tolist()


def test_no_reefing_leaves_the_unreefed_problem_as_it_was(g12d_problem):
    problem = g12d_problem
    assert problem.reefing == () and problem.structure() is None
    assert cs.solve(problem).stages == ()


BAD = {
    "cutters before the stage fills": (
        ("cutter_time = 6.0", "cutter_time = 3.0"),
        "before the reefed inflation ends",
    ),
    "a line never taut": (("line_length = 50.0", "line_length = 90.0"), "the reefing line is never taut"),
    "an area ratio at k": (("area_ratio = 0.10", "area_ratio = 0.42"), "must increase from line to line"),
}


@pytest.mark.parametrize("name", BAD)
def test_bad_reefing_is_one_clear_line(example, name, tmp_path, capsys):
    (old, new), words = BAD[name]
    path = tmp_path / "bad.toml"
    head, _, lines = EXAMPLE.read_text().partition("[[reefing]]")
    assert old in lines
    path.write_text(head + "[[reefing]]" + lines.replace(old, new))
    assert main(["solve", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and words in err, err


def test_bad_reefing_tables(example):
    with pytest.raises(ProblemError, match="cutters must fire one line after the other"):
        with_lines(example, (40.0, 0.06, 6.0), (70.0, 0.16, 5.0))
    with pytest.raises(ProblemError, match="give the stage's area and inflow"):
        dataclasses.replace(explicit(example), reefing=(Reefing(50.0, 0.1, 6.0),))
    with pytest.raises(ProblemError, match="must end at 0.1"):
        dataclasses.replace(
            explicit(example), reefing=(Reefing(50.0, 0.1, 6.0, area=(0.0, 0.0, 0.12), inflow=(0.3,)),)
        )
    with pytest.raises(ProblemError, match="must start at 0.1"):
        dataclasses.replace(explicit(example), inflation=Inflation(area=(0.2, 0.0, 0.22), inflow=(0.3,)))
    with pytest.raises(ProblemError, match="unknown key reefing.1.colour"):
        problem_from_dict({**_as_dict(example), "reefing": [{"colour": 1}]})
    with pytest.raises(ProblemError, match="missing key reefing.1.cutter_time"):
        problem_from_dict({**_as_dict(example), "reefing": [{"line_length": 50.0, "area_ratio": 0.1}]})
    with pytest.raises(ProblemError, match="reefing must be a list of tables"):
        problem_from_dict({**_as_dict(example), "reefing": 3})


def _as_dict(problem: cs.Problem) -> dict:
    import tomllib

    return {key: value for key, value in tomllib.loads(EXAMPLE.read_text()).items() if key != "reefing"}


@pytest.mark.parametrize(
    "command, words",
    [
        # the trace ends at 3.9 s, before the cutters fire at 6 s
        (["fit-area", str(EXAMPLE), "--trace", "{trace}"], "the trace ends 3.9 s after snatch, too early"),
        (["extract-inflow", str(EXAMPLE), "--filling-time", "4"], "extract-inflow works on an unreefed"),
    ],
)
def test_what_a_reefed_problem_cannot_take_is_one_line(command, words, tmp_path, capsys):
    trace = tmp_path / "trace.csv"
    trace.write_text("time,force\n" + "".join(f"{0.1 * i},{100.0 * i}\n" for i in range(40)))
    assert main([part.format(trace=trace) for part in command]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and words in err, err


# Near-vertical upward deployments are left to the fuzzing of the closing note: their mesh refinement
# takes half a minute a case, too long for the suite.
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    line=st.floats(10.0, 70.0),
    ratio=st.floats(0.03, 0.3),
    cutters=st.floats(2.0, 40.0),
    weight=st.floats(100.0, 30000.0),
    speed=st.floats(60.0, 350.0),
    angle=st.floats(0.0, 135.0),
)
# found by hypothesis: CVODES gives up in the drag-only segment of the reefed guess, whose
# message was CasADi's of several lines
@hypothesis.example(
    line=10.0, ratio=0.125, cutters=2.0, weight=100.0, speed=60.0, angle=9.60604701577313e-153
)
def test_a_reefed_case_is_solved_and_verified_or_refused_in_one_line(
    example, line, ratio, cutters, weight, speed, angle
):
    changes = {
        "reefing.1.line_length": line,
        "reefing.1.area_ratio": ratio,
        "reefing.1.cutter_time": cutters,
        "load.weight": weight,
        "deployment.velocity": speed,
        "deployment.angle": angle,
    }
    try:
        solution = cs.solve(example.with_values(changes))
    except (ProblemError, cs.SolverError) as error:
        assert "\n" not in str(error) and str(error)
        return
    values = [solution.filling_time, solution.max_force, solution.time_of_max_force, solution.final_velocity]
    values += [value for stage in solution.stages for value in (stage.max_force, stage.time_of_max_force)]
    assert np.all(np.isfinite(values))
    assert abs(solution.solver.continuity_residual) <= 1e-6 and solution.solver.max_force_error <= 1e-6
    assert all(stage.start <= stage.time_of_max_force <= stage.end for stage in solution.stages)


def test_one_mesh_type_serves_a_reefed_opening_and_takes_numpys_integers(example):
    """The reefed segments' intervals are Collocation's fields, checked as every other is."""
    mesh = cs.Collocation(free_intervals=np.int64(5), taut_intervals=np.int32(8))
    assert mesh.free_intervals == 5 and type(mesh.free_intervals) is int
    solution = cs.solve(example, mesh)
    assert solution.solver.mesh.startswith("2 + 5 + 8 + 4 + 12 intervals")
    for bad in (0, 1.5, True, 300):
        with pytest.raises(cs.ProblemError, match="collocation hold_intervals must be|at most 256"):
            cs.Collocation(hold_intervals=bad)
    with pytest.raises(cs.ProblemError, match="equal intervals"):
        cs.solve(example, cs.Collocation(drag_only_grading=10.0))


def test_a_reefed_history_at_given_times_is_the_dense_history(example):
    """history_at(time=) on every stage, each boundary (T_0, the reefed stage's end, the cut)
    taken just after it, as the dense history's second sample there."""
    solution = cs.solve(example)
    dense = solution.history
    repeated = np.flatnonzero(np.diff(dense.time) == 0)  # each boundary's first sample
    after = np.setdiff1d(np.arange(dense.time.size), repeated)
    found = solution.history_at(time=dense.time[after])
    for column in ("force", "velocity", "angle", "filled_share", "inlet_diameter", "T"):
        np.testing.assert_allclose(
            getattr(found, column), getattr(dense, column)[after], rtol=1e-10, atol=1e-12
        )
    np.testing.assert_array_equal(found.stage, dense.stage[after])
    between = solution.history_at(time=np.linspace(0.0, solution.filling_time, 7))
    assert np.all(np.isfinite(between.force)) and between.stage[0] == 1 and between.stage[-1] == 3
    with pytest.raises(cs.ProblemError, match="give history_at the times \\(time=, in s\\)"):
        solution.history_at([0.5])


def test_a_reefed_sweep_on_a_graded_mesh_keeps_each_case_as_bad_input(example):
    table = cs.sweep(
        example,
        {"reefing.1.cutter_time": [5.0, 6.0]},
        collocation=cs.Collocation(drag_only_intervals=4, drag_only_grading=10.0),
        progress=False,
    )
    assert list(table.status) == ["bad input"] * 2
    assert all("a reefed opening takes equal intervals" in reason for reason in table.reason)


def test_the_force_at_given_times_and_its_derivatives_agree_with_finite_differences(example):
    """force_at_times on every stage of a reefed opening: the force at fixed t is the history's,
    and its derivatives by inputs (the cut moving the later stages' clock among them) are the
    differences of re-solved histories at the same t."""
    from casadi_shock.analysis.sensitivity import force_at_times, state_derivatives
    from casadi_shock.problem.keys import parameter_derivatives
    from casadi_shock.solver.single import collocate_problem

    found = collocate_problem(example)
    solution = cs.solve(example)
    stages = solution.stages
    times = np.array(
        [(0.3 + 0.4 * u) * s.start + (0.7 - 0.4 * u) * s.end for s in stages for u in (0.0, 1.0)]
    )
    force, gradient, rate = force_at_times(found, times, state_derivatives(found))
    np.testing.assert_allclose(force, solution.history_at(time=times).force, rtol=1e-12)
    keys = ["deployment.velocity", "load.weight", "reefing.1.cutter_time", "reefing.1.line_length"]
    dF = gradient @ parameter_derivatives(example, keys, found.transcription.n_coefficients)[1]
    for column, key in enumerate(keys):
        x = example.value(key)
        step = 1e-5 * abs(x)
        up, down = (
            cs.solve(example.with_value(key, x + s)).history_at(time=times).force for s in (step, -step)
        )
        noise = 1e-9 * np.abs(force).max() / step  # the solves' own precision, through the step
        np.testing.assert_allclose(
            dF[:, column], (up - down) / (2 * step), rtol=1e-4, atol=noise, err_msg=key
        )
    small = 1e-6 * times
    ahead = solution.history_at(time=times + small).force
    behind = solution.history_at(time=times - small).force
    np.testing.assert_allclose(rate, (ahead - behind) / (2 * small), rtol=1e-4)
