"""The transcription: square, built once, scheme-independent, convergent, and self-checking."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from casadi_shock import Collocation, ProblemError, SolverError, load_problem, solve
from casadi_shock.numerics.defects import defect_functions, interval_defects
from casadi_shock.numerics.guess import initial_guess
from casadi_shock.numerics.mapped import mapped
from casadi_shock.numerics.mapped_residuals import mapped_residuals
from casadi_shock.numerics.mesh import PhaseLayout
from casadi_shock.numerics.peaks import locate_peak
from casadi_shock.numerics.transcription import transcription
from casadi_shock.solver.ipopt import ipopt_solver, solve_nlp
from casadi_shock.solver.options import IpoptOptions
from casadi_shock.solver.single import collocate_problem
from tests.conftest import G11A_156, PROBLEMS, reference_case
from tests.reference_solver import reference_solve


@pytest.fixture(scope="module")
def g12d(g12d_problem):
    """The G-12D at 205 ft/s: conftest's ``g12d_problem``, by this module's name for it."""
    return g12d_problem


def test_the_system_is_square_with_t_f_a_decision_variable(g12d):
    tr = transcription(Collocation(), 11)
    solver = ipopt_solver(tr, IpoptOptions())
    assert solver.size_in("x0") == solver.size_out("g")
    assert tr.n_variables == solver.size_in("x0")[0]
    # at the solution, the equations fix every unknown, t_f (the first) among them
    p = g12d.parameters().vector(11)
    w, _ = solve_nlp(tr, p)
    assert w[0] == solve(g12d).filling_time
    jac_w, _ = tr.jacobians(w, p)
    dense = np.asarray(ca.densify(jac_w))
    assert np.linalg.matrix_rank(dense) == tr.n_variables
    assert np.abs(dense[:, 0]).max() > 0  # the equations depend on t_f


def test_a_second_solve_reuses_the_transcription(g12d):
    solve(g12d)
    before = transcription.cache_info()
    solve(g12d.with_combination(4))
    after = transcription.cache_info()
    assert after.misses == before.misses
    assert after.hits == before.hits + 1


def test_legendre_and_radau_agree(g12d):
    legendre = solve(g12d, Collocation(scheme="legendre"))
    radau = solve(g12d, Collocation(scheme="radau", inflation_intervals=16))
    assert radau.filling_time == pytest.approx(legendre.filling_time, rel=1e-7)
    assert radau.max_force == pytest.approx(legendre.max_force, rel=1e-7)


def _unverified_max_force(problem, collocation) -> float:
    """F_max of the collocation solution itself, before any verification or refinement."""
    params = problem.parameters()
    tr = transcription(collocation, params.n_coefficients())
    p = params.vector(tr.n_coefficients)
    w, stats = solve_nlp(tr, p)
    assert stats["success"]
    return locate_peak(tr, w, p).force


def test_refining_the_mesh_converges(g12d):
    coarse, fine, finest = (
        _unverified_max_force(g12d, Collocation(inflation_intervals=n, degree=4)) for n in (6, 12, 24)
    )
    assert abs(fine - finest) < abs(coarse - finest) / 4


def test_a_mesh_that_fails_verification_is_refined_until_it_passes(g12d):
    coarse = Collocation(drag_only_intervals=1, inflation_intervals=3, degree=5)
    unverified = _unverified_max_force(g12d, coarse)
    solution = solve(g12d, coarse)
    default = solve(g12d)
    assert abs(unverified / default.max_force - 1) > 1e-5  # the coarse mesh alone is off
    assert solution.solver.refinements >= 1
    assert solution.solver.max_force_error <= 1e-6
    assert solution.max_force == pytest.approx(default.max_force, rel=1e-6)
    assert abs(solution.time_of_max_force - default.time_of_max_force) <= 1e-6 * default.filling_time


def test_a_solution_that_fails_verification_is_an_error(g12d):
    with pytest.raises(SolverError, match="verification|did not find"):
        solve(g12d, Collocation(drag_only_intervals=1, inflation_intervals=1, degree=1))


def test_the_peak_lies_between_nodes(g12d):
    solution = solve(g12d)
    T_peak = solution.time_of_max_force / solution.filling_time
    intervals = Collocation().inflation_intervals
    local = (T_peak - 0.15) / (0.85 / intervals) % 1
    assert 0.0 < local < 1.0
    assert solution.max_force >= solution.history.force.max()


def test_force_jumps_at_the_end_of_the_drag_only_period(g12d):
    history = solve(g12d).history
    at_T0 = np.flatnonzero(np.abs(history.T - 0.15) < 1e-14)
    assert len(at_T0) == 2
    before, after = history.force[at_T0]
    assert after > 4 * before
    assert history.velocity[at_T0[0]] == pytest.approx(history.velocity[at_T0[1]], rel=1e-10)


def test_solver_report(g12d):
    report = solve(g12d).solver
    assert report.status == "Solve_Succeeded"
    assert 1 <= report.iterations <= 10
    assert abs(report.continuity_residual) < 1e-6


@pytest.mark.parametrize(
    "options, words",
    [
        ({"degree": 0}, "degree must be a positive integer"),
        ({"degree": 12}, "degree must be 9 or less"),
        ({"inflation_intervals": 2.5}, "inflation_intervals must be a positive integer"),
        ({"scheme": "chebyshev"}, "scheme must be one of"),
        ({"drag_only_grading": 0.5}, "drag_only_grading must be a number from 1"),
        ({"drag_only_grading": float("nan")}, "drag_only_grading must be a number from 1"),
        ({"drag_only_grading": True}, "drag_only_grading must be a number from 1"),
        ({"edges": ((0.0, 0.25, 0.5, 1.0), None)}, "drag-only edges must be a tuple of 3 increasing shares"),
        ({"edges": (None, (0.0, 1.0))}, "inflation edges must be a tuple of 13 increasing shares"),
        ({"drag_only_intervals": 2, "edges": ((0.0, 0.7, 0.6), None)}, "drag-only edges must be"),
        ({"drag_only_intervals": 2, "edges": ((0.0, 0.5, 1.0), None), "drag_only_grading": 2.0}, "not both"),
        ({"edges": None}, "edges must be a pair"),
    ],
)
def test_bad_collocation_options_are_refused(options, words):
    with pytest.raises(ProblemError, match=words):
        Collocation(**options)


def test_the_guess_survives_a_slow_upward_deployment():
    """81.6 ft/s, 176 degrees from the downward vertical: the load climbs and slows, so the
    constant-speed t_f is three times too short and its plain rescaling (23.7 s) breaks the
    coarse march. The guess pulls the rescaling back, and the finer mesh this case needs
    finds the reference solver's t_f."""
    problem = load_problem(G11A_156).with_values(
        {
            "deployment.velocity": 81.6104,
            "deployment.angle": 175.9366,
            "load.weight": 2587.84,
            "model.drag_only_until": 0.151378,
        }
    )
    tr = transcription(Collocation(), problem.parameters().n_coefficients())
    assert np.all(np.isfinite(np.asarray(initial_guess(tr)(problem.parameters().vector()))))
    reference = reference_solve(reference_case(problem.parameters()), rtol=1e-10)
    solution = solve(problem, Collocation(inflation_intervals=24))
    assert solution.filling_time == pytest.approx(reference["filling_time"], rel=1e-7)
    assert solution.max_force == pytest.approx(reference["max_force"], rel=1e-7)


def test_a_graded_drag_only_mesh_agrees_with_the_reference(g12d):
    graded = Collocation(drag_only_intervals=8, drag_only_grading=50.0)
    solution = solve(g12d, graded)
    reference = reference_solve(reference_case(g12d.parameters()), rtol=1e-12)
    assert solution.solver.refinements == 0
    assert "graded 1:50" in solution.solver.mesh
    assert solution.filling_time == pytest.approx(reference["filling_time"], rel=1e-7)
    assert solution.max_force == pytest.approx(reference["max_force"], rel=1e-7)
    # the intervals' widths grow geometrically from the first to the last, 50 times as wide
    tr = transcription(graded, g12d.parameters().n_coefficients())
    layout = tr.layouts[0]
    edges = np.array(
        [*(layout.position(0.0, 0.15, k, 0.0) for k in range(8)), layout.position(0.0, 0.15, 7, 1.0)]
    )
    widths = np.diff(edges)
    assert edges[-1] == pytest.approx(0.15, rel=1e-14)
    assert widths[-1] / widths[0] == pytest.approx(50.0, rel=1e-12)
    assert np.allclose(widths[1:] / widths[:-1], widths[1] / widths[0], rtol=1e-12)


@pytest.mark.parametrize("grading", [1.0, 7.0, 1e6])
def test_locating_a_time_finds_the_interval_and_position_it_came_from(grading):
    tr = transcription(Collocation(drag_only_intervals=6, drag_only_grading=grading), 5)
    layout: PhaseLayout = tr.layouts[0]
    rng = np.random.default_rng(3)
    k = rng.integers(0, 6, 50)
    s = rng.uniform(0.0, 1.0, 50)
    T = layout.position(0.0, 0.2, k, s)
    found = layout.interval_of(T / 0.2)
    assert np.array_equal(found, k)
    assert np.allclose(layout.local(T, 0.0, 0.2, found), s, atol=1e-9)


def test_splitting_a_mesh_halves_the_marked_intervals_only():
    mesh = Collocation(drag_only_intervals=2, inflation_intervals=4)
    split = mesh.split((np.array([False, True]), np.array([True, False, False, True])))
    assert split.intervals == (3, 6)
    assert split.edges == ((0.0, 0.5, 0.75, 1.0), (0.0, 0.125, 0.25, 0.5, 0.75, 0.875, 1.0))
    assert split.refined().intervals == (6, 12)
    assert split.refined().edges[0] == (0.0, 0.25, 0.5, 0.625, 0.75, 0.875, 1.0)
    # a graded drag-only phase keeps its edges when split
    graded = Collocation(drag_only_intervals=3, drag_only_grading=4.0)
    assert graded.phase_edges(0) == pytest.approx((0.0, 1 / 7, 3 / 7, 1.0), rel=1e-14)
    assert graded.split((np.array([True, False, False]), np.zeros(12, bool))).edges[0] == pytest.approx(
        (0.0, 1 / 14, 1 / 7, 3 / 7, 1.0), rel=1e-14
    )


def test_the_defect_vanishes_at_the_collocation_points_and_falls_as_the_mesh_is_split(g12d):
    params = g12d.parameters()
    n = params.n_coefficients()
    p = params.vector(n)
    coarse = Collocation(drag_only_intervals=2, inflation_intervals=6, degree=4)
    tr = transcription(coarse, n)
    w, stats = solve_nlp(tr, p)
    assert stats["success"]
    # at the collocation points the equations hold it to zero
    layout = tr.layouts[1]
    tau = tr.basis.tau[1:]
    k = np.repeat(np.arange(layout.intervals), len(tau))
    function = mapped(defect_functions(tr)[1], len(k))
    at_points = function(np.tile(tau, layout.intervals), layout.columns(w, k), k, w[0], p)
    assert np.max(np.abs(np.asarray(at_points))) < 1e-9
    # between them it does not; splitting every interval makes it much smaller
    before = interval_defects(tr, w, p)
    assert before[1].max() > 1e-6
    finer = transcription(coarse.split((np.ones(2, bool), np.ones(6, bool))), n)
    w2, _ = solve_nlp(finer, p)
    after = interval_defects(finer, w2, p)
    assert after[1].max() < before[1].max() / 8


@settings(max_examples=200, deadline=None)
@given(
    velocity=st.floats(1e-3, 1e4),
    gravity=st.floats(0.0, 40.0),
    diameter=st.floats(0.1, 300.0),
)
def test_the_states_speed_scale_is_v_s_to_the_last_bit_where_it_is_the_larger(velocity, gravity, diameter):
    from casadi_shock.numerics.collocation import speed_scale, speed_scale_gradient, speed_scale_of
    from casadi_shock.physics.parameters import SCALARS, Parameters

    p = np.zeros(len(SCALARS) + 2)
    for name, value in (("velocity", velocity), ("gravity", gravity), ("diameter", diameter)):
        p[SCALARS.index(name)] = value
    numeric = float(speed_scale_of(p))
    assert numeric == (velocity if velocity**2 >= gravity * diameter else np.sqrt(gravity * diameter))
    symbols = ca.SX.sym("p", len(p))
    P = Parameters.of_column(symbols, 1)
    scale = speed_scale(P)
    assert float(ca.Function("s", [symbols], [scale])(p)) == numeric
    assume(velocity * velocity != gravity * diameter)  # the kink, where CasADi halves its derivative
    exact = np.asarray(ca.Function("d", [symbols], [ca.jacobian(scale, symbols)])(p)).ravel()
    np.testing.assert_allclose(speed_scale_gradient(p), exact, rtol=1e-14, atol=0)
    assert np.all(np.isfinite(exact))  # at g = 0 too


@pytest.mark.parametrize("tethered", [False, True])
def test_an_unreefed_timing_by_numbers_is_the_timing_function(g12d, tethered):
    """timing_at skips building the timing Function for an unreefed opening: the same numbers."""
    tr = transcription(Collocation(), g12d.parameters().n_coefficients(), tethered)
    p = g12d.parameters().vector(tr.n_coefficients)
    for tf in (0.3, 2.8, 41.0):
        w = np.zeros(tr.n_variables)
        w[0] = tf
        np.testing.assert_array_equal(tr.timing_at(w, p), np.asarray(tr.timing(w, p)))


@pytest.mark.parametrize(
    "name, until, tethered, collocation",
    [
        ("g12d-64ft-205fps.toml", None, False, Collocation()),
        ("g12d-64ft-205fps.toml", 3.0, False, Collocation(drag_only_grading=3.0)),
        ("g12d-64ft-205fps.toml", None, True, Collocation(degree=4)),
        ("g11a-100ft-4550lb-184fps-reefed.toml", None, False, Collocation()),
        ("g11a-100ft-4550lb-184fps-reefed.toml", 12.0, False, Collocation(scheme="radau")),
    ],
)
def test_the_mapped_equations_are_the_transcriptions_own(name, until, tethered, collocation):
    """The fit's collocation equations, interval by interval (another order), agree with the
    solve's: the same values, and the same Jacobian up to the rows' order (J^T J and J^T g)."""
    problem = load_problem(PROBLEMS / name)
    if tethered:
        problem = dataclasses.replace(problem, load=dataclasses.replace(problem.load, tethered=True))
    solved = collocate_problem(problem.with_until(until), collocation)
    tr, p = solved.transcription, solved.p
    w = solved.w * (1 + 0.05 * np.random.default_rng(3).standard_normal(solved.w.size))
    x, q = ca.MX.sym("w", tr.n_variables), ca.MX.sym("p", tr.n_parameters)
    g = mapped_residuals(tr, x, q)
    mapped_g = ca.Function("mapped", [x, q], [g, ca.jacobian(g, x)])
    ours, ours_jac = (np.asarray(ca.densify(out)) for out in mapped_g(w, p))
    theirs = np.asarray(tr.residuals(w, p)).ravel()
    theirs_jac = np.asarray(ca.densify(tr.jacobians(w, p)[0]))
    ours = ours.ravel()
    assert ours.size == theirs.size == tr.n_variables
    scale = np.abs(theirs).max()
    assert np.sort(ours) == pytest.approx(np.sort(theirs), abs=1e-12 * scale)
    assert ours_jac.T @ ours == pytest.approx(theirs_jac.T @ theirs, rel=1e-10, abs=1e-10 * scale**2)
    assert ours_jac.T @ ours_jac == pytest.approx(theirs_jac.T @ theirs_jac, rel=1e-10, abs=1e-8)
