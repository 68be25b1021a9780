"""The batch's linear algebra: mapped calls of padded counts, the linearisation's solves, and chord
steps against Newton's own."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse
import scipy.sparse.linalg

from casadi_shock import Collocation
from casadi_shock.numerics import newton
from casadi_shock.numerics.buffers import evaluate, evaluate_dense
from casadi_shock.numerics.guess import initial_guess
from casadi_shock.numerics.implicit import Linearised, implicit_derivatives
from casadi_shock.numerics.mapped import evaluate_columns, padded
from casadi_shock.numerics.newton import newton_functions, solve_cases
from casadi_shock.numerics.peaks import refiners
from casadi_shock.numerics.transcription import transcription


@pytest.fixture(scope="module")
def cases(g12d_problem):
    """The G-12D's transcription and 40 cases around its deployment: their parameters, per-case
    numbers and initial guesses."""
    problem = g12d_problem
    n = problem.parameters().n_coefficients()
    tr = transcription(Collocation(), n)
    rng = np.random.default_rng(3)
    speeds, weights = rng.uniform(190, 220, 40), rng.uniform(2000, 2400, 40)
    P = np.column_stack(
        [
            problem.with_values({"deployment.velocity": v, "load.weight": m}).parameters().vector(n)
            for v, m in zip(speeds, weights)
        ]
    )
    functions = newton_functions(tr)
    (Q,) = evaluate_columns(functions.per_case, None, P)
    (W0,) = evaluate_columns(initial_guess(tr), None, P)
    return tr, functions, P, Q, W0


def test_padded_counts_are_few_and_never_smaller():
    counts = range(1, 1025)
    sizes = {padded(count) for count in counts}
    assert all(padded(count) >= count for count in counts)
    assert len(sizes) < 40  # a mapped Function for each of these, not one per count
    assert all(padded(count) - count < max(count, 32) for count in counts)


@pytest.mark.parametrize("count", [1, 3, 17, 40])
def test_a_padded_mapped_call_gives_each_case_its_own_evaluation(cases, count):
    tr, functions, P, Q, W0 = cases
    (together,) = evaluate_columns(functions.residual, 2, W0[:, :count], Q[:, :count])
    assert together.shape == (tr.n_variables, count)
    for i in range(count):
        (alone,) = evaluate(functions.residual, W0[:, i], Q[:, i])
        np.testing.assert_array_equal(together[:, i], alone)


def test_a_mapped_call_of_no_cases_gives_no_columns(cases):
    _, functions, _, _, _ = cases
    finish = functions.finish
    found = evaluate_columns(finish, 2, np.zeros((finish.size1_in(0), 0)), np.zeros((finish.size1_in(1), 0)))
    assert [out.shape for out in found] == [(finish.size1_out(i), 0) for i in range(finish.n_out())]


def test_a_padded_call_takes_a_case_of_several_columns(cases):
    """The peak refinement's interval states: a matrix of columns per case."""
    tr, _, P, _, W0 = cases
    layout, refine = tr.layouts[1], refiners(tr)[1]
    k, case = np.array([2, 5, 9]), np.array([0, 7, 30])
    Z, s = layout.columns(W0, k, case), np.array([0.3, 0.5, 0.9])
    together = evaluate_columns(refine, 2, s, Z, k, W0[0, case], P[:, case])
    width = Z.shape[1] // len(case)
    for i in range(len(case)):
        Zi = Z[:, i * width : (i + 1) * width]
        alone = evaluate_dense(refine, s[i], Zi, k[i], W0[0, case[i]], P[:, case[i]])
        for ours, theirs in zip(together, alone):
            np.testing.assert_array_equal(ours[:, i], theirs.ravel())


def test_the_linearisation_agrees_with_superlu(cases):
    """CasADi's sparse QR (the batch's) against SuperLU (the sensitivities'), on dg/dw at a
    solution: the same solves and the same dw/dp."""
    tr, functions, P, Q, W0 = cases
    w, largest, _ = solve_cases(functions, W0[:, :1], Q[:, :1], None, None)
    assert largest[0] < newton.NEWTON_TOLERANCE
    w, p = w[:, 0], P[:, 0]
    linearised = Linearised(tr, w, p)
    jac_w, _ = evaluate(tr.jacobians, w, p)
    columns, rows = (np.array(v) for v in tr.jacobians.sparsity_out(0).get_ccs())
    A = scipy.sparse.csc_matrix((jac_w, rows, columns), shape=tr.jacobians.size_out(0))
    B = np.random.default_rng(0).normal(size=(tr.n_variables, 37))
    expected = scipy.sparse.linalg.splu(A).solve(B)
    np.testing.assert_allclose(linearised.solve(B), expected, rtol=1e-8, atol=1e-10 * np.abs(expected).max())
    S, expected = linearised.derivatives(), implicit_derivatives(tr, w, p)
    np.testing.assert_allclose(S, expected, rtol=1e-8, atol=1e-10 * np.abs(expected).max())
    some = np.array([7, 2, 30])  # a batch's prediction asks for the inputs it varies only
    np.testing.assert_array_equal(linearised.derivatives(some), S[:, some])


def test_broyden_steps_find_the_solutions_newton_finds(cases, monkeypatch):
    """From a first-order prediction: Broyden's steps from the anchor's Jacobian, against Newton
    with each case's own (no linearisation), to the same roots; and with too few steps the rest
    is left to Newton, which still gets there."""
    tr, functions, P, Q, W0 = cases
    exact, largest, forces = solve_cases(functions, W0, Q, None, None)
    assert np.all(largest < newton.NEWTON_TOLERANCE)
    linearised = Linearised(tr, exact[:, 0], P[:, 0])
    prediction = exact[:, :1] + linearised.derivatives() @ (P - P[:, :1])
    for steps in (newton.CHORD_STEPS, 1):
        monkeypatch.setattr(newton, "CHORD_STEPS", steps)
        # CHORD_STEPS take every case there: then Newton's finish is never called
        finish = functions if steps == 1 else functions._replace(finish=None)
        W, largest, found = solve_cases(finish, prediction, Q, linearised, 2)
        assert np.all(largest < newton.NEWTON_TOLERANCE)
        np.testing.assert_allclose(W, exact, rtol=1e-8, atol=1e-9)
        np.testing.assert_allclose(found, forces, rtol=1e-8)
        # both at residuals under 1e-10 (Newton stops there): t_f to about 1e-9
        np.testing.assert_allclose(W[0], exact[0], rtol=2e-9)


def test_a_case_whose_equations_are_not_finite_is_left_for_the_fallback(cases):
    tr, functions, P, Q, W0 = cases
    W = W0[:, :3].copy()
    W[5, 1] = np.nan
    anchor, _, _ = solve_cases(functions, W0[:, :1], Q[:, :1], None, None)
    linearised = Linearised(tr, anchor[:, 0], P[:, 0])
    _, largest, _ = solve_cases(functions, W, Q[:, :3], linearised, None)
    assert largest[1] == np.inf
    assert np.all(largest[[0, 2]] < newton.NEWTON_TOLERANCE)


def test_broyden_takes_fewer_evaluations_than_plain_chord_steps(cases, monkeypatch):
    """The steps' corrections pay: fewer evaluations of the equations, to the same roots."""
    tr, functions, P, Q, W0 = cases
    exact, _, _ = solve_cases(functions, W0, Q, None, None)
    linearised = Linearised(tr, exact[:, 0], P[:, 0])
    prediction = exact[:, :1] + linearised.derivatives() @ (P - P[:, :1])
    evaluated = []

    def counting(function, threads, *inputs):
        found = evaluate_columns(function, threads, *inputs)
        evaluated.append(found[0].shape[1])
        return found

    monkeypatch.setattr(newton, "evaluate_columns", counting)
    solved = {}
    for name, broyden in (("Broyden", newton._broyden), ("chord", lambda z, *_: z)):
        monkeypatch.setattr(newton, "_broyden", broyden)
        evaluated.clear()
        W, largest, _ = solve_cases(functions._replace(finish=None), prediction, Q, linearised, None)
        assert np.all(largest < newton.NEWTON_TOLERANCE)
        solved[name] = (sum(evaluated), W)
    assert solved["Broyden"][0] < solved["chord"][0]
    np.testing.assert_allclose(solved["Broyden"][1], solved["chord"][1], rtol=1e-8, atol=1e-9)
