"""Cases at the edges users reach: light, slow, upward and long openings are solved and agree
with the independent solver; where no filling time exists, the error says why."""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.optimize import brentq

import casadi_shock as cs
from tests.conftest import G12D_205, PROBLEMS, reference_case
from tests.reference_solver import _integrate, _Model, _residual, reference_solve

G12D = cs.load_problem(G12D_205)


def _case(diameter, lines, chute, suspension, load, drag, speed, angle, density, combination):
    return cs.Problem(
        parachute=cs.Parachute(
            diameter=diameter, line_length=lines, weight=chute, suspension_weight=suspension
        ),
        load=cs.Load(weight=load, drag_area=drag),
        deployment=cs.Deployment(velocity=speed, angle=angle, density=density),
        inflation=cs.Inflation(combination=combination),
    )


HARD = {
    # the G-12D with a 10 lb load (t_f about 66 s), at 1 ft/s, and almost straight up
    "light load": G12D.with_value("load.weight", 10.0),
    "slow": G12D.with_value("deployment.velocity", 1.0),
    "upward": G12D.with_value("deployment.angle", 179.0),
    # a small canopy thrown upward: the guess itself was not finite
    "small, upward": _case(2.906, 4.653, 4.616, 2.52, 5.159, 14.8568, 32.11, 166.19, 0.0013678, 5),
    # long drag-only periods in which the load turns over and slows down a lot
    "turning over": _case(121.453, 64.446, 21.619, 0.727, 874.753, 0.0992, 23.05, 134.21, 0.0017297, 6),
    "slowing down": _case(193.413, 194.89, 12.122, 4.679, 2033.35, 12.8498, 66.33, 164.14, 0.002481, 11),
    # a light load with a drag area larger than the canopy's, fast: it loses most of its speed in
    # 1/3000 of the drag-only period, which needs many more intervals there
    "light and draggy": _case(62.585, 46.782, 10.844, 9.276, 34.871, 2233.66, 445.89, 37.35, 0.0015356, 4),
    # a drag area twice the canopy's on a 337 lb load: the drag-only period is 10,600
    # deceleration times long, which only a graded mesh follows
    "draggier": _case(162.724, 110.575, 19.525, 85.034, 336.552, 37357.3, 108.52, 59.88, 0.0022384, 6),
    # thrown almost straight up at 22 ft/s, a light load nearly stops (0.15 ft/s) and turns
    # over within 1/75 of the drag-only period: the mesh is split there until it is resolved
    "near stop": _case(35.488, 34.585, 36.996, 21.232, 44.884, 1155.53, 22.358, 179.257, 0.0009861, 4),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", HARD)
def test_hard_cases_are_solved_and_agree_with_the_reference(name):
    problem = HARD[name]
    solution = cs.solve(problem)
    reference = reference_solve(reference_case(problem.parameters()), rtol=1e-11)
    assert solution.filling_time == pytest.approx(reference["filling_time"], rel=1e-6)
    assert solution.max_force == pytest.approx(reference["max_force"], rel=1e-6)
    time_error = abs(solution.time_of_max_force - reference["time_of_max_force"])
    assert time_error <= 1e-6 * reference["filling_time"]
    if name == "draggier":
        assert "graded" in solution.solver.mesh
    if name == "near stop":
        assert "refined where its error was largest" in solution.solver.mesh


@pytest.mark.parametrize("speed", [30.0, 100.0])
def test_a_load_that_stalls_has_no_filling_time_and_says_so(speed):
    problem = G12D.with_values({"deployment.angle": 180.0, "deployment.velocity": speed})
    with pytest.raises(cs.SolverError, match="no filling time exists") as refused:
        cs.solve(problem)
    found = re.search(
        r"with t_f of ([\d.e+-]+) s or more the load stalls .*"
        r" falls to zero at t = ([\d.e+-]+) s, T = ([\d.]+),",
        str(refused.value),
    )
    assert found, str(refused.value)
    stall, stop, T_stop = (float(value) for value in found.groups())
    assert stop == pytest.approx(T_stop * stall, rel=2e-3)
    # the independent integration: just above that t_f (printed to 4 digits) the speed does not
    # stay positive up to T = 1; just below it, it does (the t_f is where stalling begins), and
    # at half of it Eq 27's inflow falls short of the volume to fill
    model = _Model(reference_case(problem.parameters()))
    assert _lowest_speed(model, 1.002 * stall) <= 0
    assert _lowest_speed(model, 0.99 * stall) > 0
    assert _lowest_speed(model, 0.5 * stall) > 0
    assert _residual(model, 0.5 * stall, 1e-10) < 0
    # and the load of the independent integration stops when the message says (the time after
    # snatch at which it stops hardly depends on t_f)
    longer = 1.002 * stall
    drag_only, inflation = _integrate(model, longer, 1e-10, dense=True)
    for phase in (drag_only, inflation):
        if phase.y[0].min() <= 0:
            T = brentq(lambda T: phase.sol(T)[0], phase.t[0], phase.t[np.argmax(phase.y[0] <= 0)])
            break
    assert T * longer == pytest.approx(stop, rel=3e-3)


def _lowest_speed(model, filling_time: float) -> float:
    try:
        drag_only, inflation = _integrate(model, filling_time, 1e-10, dense=False)
    except ValueError:  # the integration itself stops
        return 0.0
    return min(drag_only.y[0].min(), inflation.y[0].min())


def test_a_split_mesh_that_needs_grading_is_graded():
    """IPOPT may first fail on a mesh already split where its error was largest; the rescue's
    graded drag-only phase then replaces the split one (its edges dropped, the inflation's kept)."""
    from casadi_shock.solver.refinement import resolving

    params = HARD["draggier"].parameters()
    split = cs.Collocation().split((np.array([True, False]), np.eye(12, dtype=bool)[3]))
    graded = resolving(split, params, 212.7)
    assert graded.drag_only_intervals == 16 and graded.drag_only_grading > 1
    assert graded.edges == (None, split.edges[1])
    assert graded.inflation_intervals == 13


@pytest.mark.slow
def test_a_load_snatched_almost_at_rest_has_its_filling_time_found_by_the_scan():
    # at 0.001 ft/s the snatch speed's t_f estimate is 1e9 s: a scan centred on it missed the
    # opening that gravity drives (and said that no filling time exists, after 27 s); centred on
    # sqrt(g D_o), the scan's t_f is the independent solver's
    from casadi_shock.numerics.collocation import speed_scale_of
    from casadi_shock.problem.checks import inflow_numbers
    from casadi_shock.solver.rescue import scan_filling_time

    problem = G12D.with_value("deployment.velocity", 0.001)
    params = problem.parameters()
    n = params.n_coefficients()
    p = params.vector(n)
    inflow, to_fill = inflow_numbers(n, p)
    scanned = scan_filling_time(p, to_fill / (inflow * float(speed_scale_of(p))))
    reference = reference_solve(reference_case(params), rtol=1e-8)
    assert scanned == pytest.approx(reference["filling_time"], rel=1e-6)


def test_a_motion_too_stiff_to_integrate_is_said_in_one_line_within_the_scans_budget(monkeypatch):
    # snatched at 1e-20 ft/s, the flight-path angle turns at g/v_s: LSODA ground on for minutes
    # at every t_f of the scan; the scan's stall checks now share one budget of rate evaluations
    from casadi_shock.solver import rescue

    monkeypatch.setattr(rescue, "STALL_EVALUATIONS", 3_000)  # the default's 50,000 takes ~10 s
    spent = []
    checked = rescue.stall_point
    monkeypatch.setattr(rescue, "stall_point", lambda *args: spent.append(args[2]) or checked(*args))
    with pytest.raises(cs.SolverError, match="^no filling time found: the motion .* is too stiff"):
        cs.solve(G12D.with_value("deployment.velocity", 1e-20))
    assert spent and all(s is spent[0] for s in spent) and spent[0][0] == 3_001


@pytest.mark.parametrize(
    ("key", "value", "words"),
    [
        ("deployment.velocity", 1e-300, "the dynamic pressure at snatch, rho v_s^2 / 2 comes out as 0,"),
        ("deployment.velocity", 1e300, "the dynamic pressure at snatch, rho v_s^2 / 2 comes out as inf"),
        ("parachute.diameter", 1e-300, "the drag scale at snatch"),  # was: the inflow never fills it
        ("load.weight", 1e-300, "the mass, m_s + m_ss + m_p comes out as 3.11e-302"),
        ("load.drag_area", 1e300, "the drag scale at snatch, rho v_s^2 max(S_o, (C_D S)_s) / 2"),
    ],
)
def test_magnitudes_beyond_double_precision_are_refused_before_any_solve(key, value, words):
    with pytest.raises(cs.ProblemError, match=re.escape(words)):
        G12D.with_value(key, value)


def test_a_turn_faster_than_the_finest_graded_mesh_follows_is_said_at_once():
    # 1e-10 ft/s: three meshes graded 1:1e9 took 58 s to fail IPOPT's 100 iterations
    with pytest.raises(cs.SolverError, match=r"gravity turns the load's path in .* 3.11e-12 s, 5.3e-12 of"):
        cs.solve(G12D.with_value("deployment.velocity", 1e-10))


@pytest.mark.slow
@pytest.mark.parametrize(
    ("stem", "velocity"),
    [
        ("g12d-64ft-205fps", 0.001),
        ("g12d-64ft-205fps", 0.005),
        ("c9-28ft-test01-225fps", 0.001),
        ("model-3ft-test06-70fps", 0.001),
    ],
)
def test_a_load_snatched_near_rest_across_gravity_is_solved(stem, velocity):
    # snatched horizontally at a few mm/s, gravity turns the path to the vertical within
    # v_s / g = 3e-5 to 2e-4 s of a drag-only period of tenths of a second: splitting the worst
    # interval once a refinement did not reach it (no verified solution after 9 meshes), so the
    # drag-only phase is graded to the turning time (equations.turning_time); and the load then
    # falls at many times v_s: its speed scaled by v_s reached 1e4 and IPOPT's steps stalled (the
    # C-9 and the 3 ft model), scaled by sqrt(g D_o) (transcription.speed_scale) it does not
    problem = cs.load_problem(PROBLEMS / f"{stem}.toml").with_value("deployment.velocity", velocity)
    solution = cs.solve(problem)
    reference = reference_solve(reference_case(problem.parameters()), rtol=1e-10)
    assert solution.filling_time == pytest.approx(reference["filling_time"], rel=1e-7)
    assert solution.max_force == pytest.approx(reference["max_force"], rel=1e-7)
    assert "the drag-only graded" in solution.solver.mesh
