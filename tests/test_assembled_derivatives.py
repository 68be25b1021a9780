"""The fit's and the calibration's NLP derivatives, assembled term by term, against CasADi's own
of the whole NLP."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

import casadi_shock as cs
from casadi_shock import Collocation, load_problem
from casadi_shock.analysis.calibration import calibrate, rounds
from casadi_shock.analysis.fitting import problem as fit_problem
from casadi_shock.numerics import separable
from casadi_shock.numerics.separable import Term
from casadi_shock.physics.stages import staged_vector
from casadi_shock.problem.measurements import Trace
from casadi_shock.solver.single import collocate_problem
from tests.conftest import PROBLEMS


def _case(name: str, until, fitted, slots, origin):
    """A shape of the fit on a problem of problems/, and a point of its unknowns and parameters
    near the problem's own solution (random data in the slots or the guide)."""
    rng = np.random.default_rng(7)
    problem = load_problem(PROBLEMS / name).with_until(until)
    solved = collocate_problem(problem, Collocation(inflation_intervals=6))
    structure = solved.transcription.structure
    n = max(8, structure.n_coefficients)
    structure = dataclasses.replace(structure, n_coefficients=n)
    if problem.chained:
        case = staged_vector(problem.parameters(), problem.lines(), n, until)
    else:
        case = problem.parameters().vector(n)
    shape = fit_problem.FitShape(solved.transcription.collocation, structure, fitted, slots, origin)
    own = dict(zip(("area", "inflow"), problem.inflation.polynomials()))
    values = [np.polynomial.polynomial.polyval(fit_problem.chebyshev(size - 1), own[k]) for k, size in fitted]
    w = solved.w * (1 + 0.02 * rng.standard_normal(solved.w.size))
    x = np.concatenate([w, *values, [0.01] * origin])
    end = 1.2 * float(solved.w[0])
    if slots is None:
        weights = rng.uniform(0, 1, shape.n_guide)
        spline = rng.uniform(0, 1, fit_problem.SPLINE_POINTS + 2)
        data = np.concatenate([weights, spline, [-0.05, end]])
    else:
        blocks = []
        timing = np.asarray(solved.transcription.timing(solved.w, solved.p))
        for (T_start, T_end, scale, start), layout, count in zip(
            timing.T, shape.transcription.layouts, slots
        ):
            size = layout.intervals * count
            t = start + scale * rng.uniform(T_start, T_end, size)  # within the segment's span
            blocks += [t, rng.uniform(0, 1, size), rng.uniform(0, 1, size)]
        data = np.concatenate(blocks)
    p = fit_problem.parameter_vector(case, 0.3, 0.5, data)
    return shape, x, p, rng


@pytest.mark.parametrize(
    ("name", "until", "fitted", "slots", "origin"),
    [
        ("g12d-64ft-205fps.toml", None, (("area", 7),), None, False),
        ("g12d-64ft-205fps.toml", None, (("area", 7), ("inflow", 4)), (4, 8), True),
        ("g12d-64ft-205fps.toml", 6.0, (("area", 6),), (4, 4, 4), True),
        ("g11a-100ft-4550lb-184fps-reefed.toml", None, (("area", 6),), None, True),
        ("g11a-100ft-4550lb-184fps-reefed.toml", None, (("area", 6),), "each", False),
    ],
)
def test_the_assembled_derivatives_are_casadis_own(name, until, fitted, slots, origin):
    """Term by term, the gradient of f, the Jacobian of g and the Hessian of lam_f f + lam_g . g
    equal CasADi's of the whole NLP at a point away from any solution: every entry (the
    Hessian's upper triangle, and nothing below it)."""
    if slots == "each":
        problem = load_problem(PROBLEMS / name)
        solved = collocate_problem(problem, Collocation(inflation_intervals=6))
        slots = (4,) * len(solved.transcription.layouts)
    shape, x, p, rng = _case(name, until, fitted, slots, origin)
    nlp, derivatives = fit_problem.fit_functions(shape)
    _agree(nlp, derivatives, x, p, rng)


def _agree(nlp: dict, derivatives: dict, x: np.ndarray, p: np.ndarray, rng) -> None:
    """The gradient of f, the Jacobian of g and (where given) the upper triangle of the Hessian of
    lam_f f + lam_g . g equal CasADi's of nlp at (x, p), random multipliers."""
    X, f, g = nlp["x"], nlp["f"], nlp["g"]
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.shape[0])
    exact = ca.Function(
        "exact",
        [X, nlp["p"], lam_f, lam_g],
        [ca.gradient(f, X), ca.jacobian(g, X), ca.hessian(lam_f * f + ca.dot(lam_g, g), X)[0]],
    )
    multipliers = (1.7, rng.standard_normal(g.shape[0]))
    theirs = [np.asarray(ca.densify(out)) for out in exact(x, p, *multipliers)]
    ours = [derivatives["grad_f"](x, p)[1], derivatives["jac_g"](x, p)[1]]
    if "hess_lag" in derivatives:
        hessian = derivatives["hess_lag"](x, p, *multipliers)
        assert hessian.sparsity().is_triu()
        ours.append(hessian)
    theirs[2] = np.triu(theirs[2])
    for mine, casadis in zip(ours, theirs):
        mine = np.asarray(ca.densify(mine))
        assert np.all(np.isfinite(casadis))
        assert mine == pytest.approx(casadis, rel=1e-9, abs=1e-11 * np.abs(casadis).max())


def _first_round(monkeypatch, *arguments, **keywords) -> rounds._Round:
    """The first round's problem of a calibration (its solve runs on)."""
    seen = []
    solve = rounds._Round.solve
    monkeypatch.setattr(rounds._Round, "solve", lambda self: seen.append(self) or solve(self))
    calibrate(*arguments, **keywords)
    return seen[0]


@pytest.mark.parametrize("traced", [False, True])
def test_the_calibrations_derivatives_are_casadis_own(monkeypatch, g12d_problem, traced):
    """The one problem's derivatives, with a measured maximum's position among the unknowns, or
    with a trace whose snatch instant is fitted (a quasi-Newton Hessian there: none is given)."""
    truth = g12d_problem.with_value("parachute.weight", 30.0)
    solved = cs.solve(truth)
    if traced:
        time = np.linspace(0.0, 1.1 * solved.filling_time, 120)
        trace = Trace(time, np.interp(time, solved.history.time, solved.history.force))
        keywords = {"traces": [trace], "origin": (-0.05, 0.05)}
        problem = dataclasses.replace(g12d_problem, measured=cs.Measured())
    else:
        keywords = {}
        measured = cs.Measured(max_force=solved.max_force, filling_time=solved.filling_time)
        problem = dataclasses.replace(g12d_problem, measured=measured)
    first = _first_round(monkeypatch, [problem], {"parachute.weight": (0.0, 60.0)}, **keywords)
    solver = first.nlp.solver
    X, P = ca.MX.sym("x", solver.size1_in("x0")), ca.MX.sym("p", solver.size1_in("p"))
    f, g = solver.oracle()(X, P)
    nlp = {"x": X, "p": P, "f": f, "g": g}
    given = [name for name in ("grad_f", "jac_g", "hess_lag") if not traced or name != "hess_lag"]
    names = {"grad_f": "nlp_grad_f", "jac_g": "nlp_jac_g", "hess_lag": "nlp_hess_l"}
    derivatives = {name: solver.get_function(names[name]) for name in given}
    x = first.x0 * (1 + 0.01 * np.random.default_rng(4).standard_normal(first.x0.size))
    _agree(nlp, derivatives, x, first.parameters, np.random.default_rng(5))


def test_a_shared_variable_counts_each_time_it_appears():
    """A term whose two local variables are one unknown (its second derivative twice over) and a
    term over two copies sharing a variable: the assembly sums what the chain rule sums."""
    x = ca.MX.sym("x", 3)
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    product = ca.Function("product", [a, b], [a**2 * b])
    twice = Term(product, (x[0], x[0]), ())
    pair = Term(product, (ca.horzcat(x[1], x[2]), x[0]), (), count=2)
    hessian = ca.Function("h", [x], [separable.hessian(x, [(twice, ca.DM(2.0)), (pair, ca.DM(1.0))])])
    point = np.array([0.5, 1.5, -2.0])
    symbol = ca.SX.sym("x", 3)
    total = 2 * symbol[0] ** 3 + symbol[1] ** 2 * symbol[0] + symbol[2] ** 2 * symbol[0]
    exact = ca.Function("e", [symbol], [ca.hessian(total, symbol)[0]])(point)
    assert np.asarray(ca.densify(hessian(point))) == pytest.approx(np.triu(np.asarray(exact)), rel=1e-14)
