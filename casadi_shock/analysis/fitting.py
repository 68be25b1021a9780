"""Fitting the area polynomial (and optionally the inflow) to a measured force trace.

One IPOPT problem: the polynomial's coefficients, t_f and the collocation states are all decision
variables; the collocation equations and Eq 27 are constraints, so t_f stays the filling time of
the fitted area; the objective is the squared difference between the calculated force at the
history's grid points T and a smooth (cubic B-spline) interpolant of the trace at t = t_f T.
Around the jump at T_0 a window is left out of the objective: there the trace and the model
jump at places that only coincide at the optimum. The IPOPT problems are built once per shape
with the trace and the case as parameters (:mod:`.fit_problem`), so a later fit of the same
discretisation and degree does no symbolic work.

Afterwards the fitted problem is solved again by :func:`casadi_shock.solve` (a solution whose t_f
disagrees is an error), the residuals are taken at the trace's own samples, and the standard
errors of the coefficients and of t_f come from the Gauss-Newton covariance sigma^2 (J^T J)^-1
of those residuals, J by the implicit function theorem (with a(1) = k, on its null space).
"""

from __future__ import annotations

import dataclasses
import math
from numbers import Integral, Real
from pathlib import Path

import numpy as np

from casadi_shock.analysis import fit_objectives as objectives
from casadi_shock.analysis import fit_problem
from casadi_shock.analysis.extraction import MAX_DEGREE
from casadi_shock.analysis.fit_result import AreaFit, fit_statistics
from casadi_shock.errors import ProblemError, SolverError, reason
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.physics.parameters import MIN_COEFFICIENTS
from casadi_shock.problem.measurements import Trace, read_trace
from casadi_shock.problem.problem import Problem
from casadi_shock.solver.single import collocate, solve

MAX_POINTS = 400
#: Rounds of IPOPT, each after assigning the samples to intervals at the last t_f; another round
#: is made only where a sample has come to lie more than EXCURSION intervals outside its own
#: (the polynomials of neighbouring intervals agree near their common end to the collocation's
#: accuracy, and so a polynomial a little past its interval is as good).
ROUNDS = 5
EXCURSION = 0.25
#: A fitted area may wiggle more than the report's; the fit's default mesh is twice as fine.
FIT_COLLOCATION = Collocation(inflation_intervals=24)


def fit_area(
    problem: Problem,
    trace: Trace | str | Path,
    degree: int = 8,
    *,
    steady_end: bool = True,
    max_area: float | None = None,
    regularisation: float = 0.0,
    fit_inflow: bool = False,
    fit_area_polynomial: bool = True,
    inflow_degree: int | None = None,
    window: float = objectives.WINDOW,
    collocation: Collocation | None = None,
) -> AreaFit:
    """Fit the area polynomial of ``degree`` (and/or the inflow) so that the force matches a trace.

    Parameters
    ----------
    problem
        The system's data; its area and inflow functions are the starting point, and the inflow
        is kept unless ``fit_inflow``.
    trace
        A :class:`Trace` or a CSV file with columns ``time`` (s from snatch) and ``force``.
    degree
        Degree of the area polynomial.
    steady_end
        Require a(1) = k (``model.steady_area_ratio``): the report's definition of t_f.
    max_area
        Optional upper bound on a(T) over [T_0, 1] (over-inflation).
    regularisation
        Weight of the integral of a''(T)^2 over [T_0, 1], for high degrees (0: none).
    fit_inflow, fit_area_polynomial, inflow_degree
        Fit the inflow polynomial too (of ``inflow_degree``, default its own), or instead.
    window
        Half-width in T of the window around T_0 left out of the fit.
    """
    if problem.reefing:
        raise ProblemError(
            "fit-area fits the functions of an unreefed opening; this problem has [[reefing]] tables"
            " (fitting a staged opening is not built)"
        )
    trace = trace if isinstance(trace, Trace) else read_trace(trace)
    fitted = tuple(name for name, on in (("area", fit_area_polynomial), ("inflow", fit_inflow)) if on)
    if not fitted:
        raise ProblemError("nothing to fit: fit the area, the inflow or both")
    area0, inflow0 = (np.array(c, dtype=float) for c in problem.inflation.polynomials())
    inflow_degree = len(inflow0) - 1 if inflow_degree is None else inflow_degree
    _check_options(degree, inflow_degree, regularisation, max_area, window)
    degree, inflow_degree, regularisation = int(degree), int(inflow_degree), float(regularisation)
    k = problem.model.steady_area_ratio
    if "area" in fitted and steady_end and max_area is not None and max_area < k:
        raise ProblemError(
            f"max_area {max_area:g} is below model.steady_area_ratio = {k:g}, the area the fit"
            " must end at (steady_end)"
        )

    # The unknowns are the polynomials' values at Chebyshev points of [0, 1] (fit_problem).
    degrees = {"area": degree, "inflow": inflow_degree}
    own = {"area": area0, "inflow": inflow0}
    start = {
        name: np.polynomial.polynomial.polyval(fit_problem.chebyshev(degrees[name]), own[name])
        for name in fitted
    }
    if "area" in fitted and steady_end:  # start on a(1) = k, the last Chebyshev point being T = 1
        start["area"] = start["area"] * problem.model.steady_area_ratio / start["area"][-1]
    to_coefficients = {name: fit_problem.to_coefficients(len(start[name])) for name in fitted}
    params = problem.parameters()
    n = max(MIN_COEFFICIENTS, degree + 1, inflow_degree + 1, len(area0), len(inflow0))
    # Start from the solve of the starting polynomials themselves, so that IPOPT starts feasible.
    starting = {name: tuple(to_coefficients[name] @ start[name]) for name in fitted}
    try:
        found = collocate(problem.with_polynomials(**starting).parameters(), collocation or FIT_COLLOCATION)
    except (ProblemError, SolverError) as error:
        raise ProblemError(f"the starting polynomials of degree {degree} do not solve: {error}") from None
    # The fit's mesh is the one the start verified on (a mesh that did not was refined).
    collocation = found.transcription.collocation
    guide_shape = fit_problem.FitShape(
        collocation, n, bool(problem.load.tethered), tuple((name, len(start[name])) for name in fitted)
    )
    tr = guide_shape.transcription

    case = (params.vector(n), regularisation)
    x0 = np.concatenate([found.w, *(start[name] for name in fitted)])
    lbx = np.full(x0.size, -np.inf)
    ubx = np.full(x0.size, np.inf)
    lbx[0], ubx[0] = 1e-3 * found.w[0], trace.time[-1]
    if not lbx[0] < ubx[0]:
        raise ProblemError(f"the trace ends {trace.time[-1]:.3g} s after snatch, too early to fit an opening")
    bounds = (steady_end, max_area, (lbx, ubx))
    # Stage 1, to reach the optimum's basin: the calculated force against a spline through a
    # coarse average of the trace at t = t_f T. Smooth in t_f where the trace is, but through
    # noise the spline is rough in t_f, so it is only the way in.
    guide = objectives.guide_data(tr, params, trace, window)
    scale = _objective_at(guide_shape, x0, case, guide)
    x0 = _minimise(guide_shape, x0, case, guide, scale, bounds)
    # Stage 2, the least-squares fit itself: the calculated force at the trace's own samples
    # (averaged in runs past MAX_POINTS), each on the interval it falls in at the last t_f.
    times, forces = objectives.binned(trace, MAX_POINTS)
    spans = [tuple(float(v) for v in layout.phase.span(params.vector(n))) for layout in tr.layouts]
    assignment, misfit_scale = None, None
    for _ in range(ROUNDS):
        current = objectives.assign(tr, params, times, float(x0[0]), window)
        if (
            assignment is not None
            and objectives.excursion(tr, spans, times, float(x0[0]), assignment) < EXCURSION
        ):
            break
        assignment = current
        shape = dataclasses.replace(guide_shape, slots=objectives.slots_for(tr, assignment))
        data = objectives.misfit_data(shape, params, times, forces, assignment, float(x0[0]))
        if misfit_scale is None:  # one scale for every round: later ones start at the optimum, near 0
            misfit_scale = max(_objective_at(shape, x0, case, data), scale * 1e-12)
        x0 = _minimise(shape, x0, case, data, misfit_scale, bounds)
    solution_x = x0
    if solution_x[0] >= (1 - 1e-6) * trace.time[-1]:  # t_f held at its bound, the trace's end
        # (a trace that ends exactly at full inflation has no sample past it to fix t_f by: its
        # fit's t_f came back 8e-7 short, against 1e-11 for one that runs 1% longer)
        raise ProblemError(
            f"the fit's t_f ran to the trace's last sample ({trace.time[-1]:.4g} s): give a trace"
            " that runs past full inflation (this one ends at or before it)"
        )
    coefficients, offset = {}, tr.n_variables
    for name in fitted:
        values = solution_x[offset : offset + len(start[name])]
        coefficients[name] = tuple(float(c) for c in to_coefficients[name] @ values)
        offset += len(start[name])
    fitted_area = coefficients.get("area", tuple(area0))
    fitted_inflow = coefficients.get("inflow", tuple(inflow0))
    try:
        fitted_problem = problem.with_polynomials(area=fitted_area, inflow=fitted_inflow)
    except ProblemError as error:
        raise SolverError(f"the fitted polynomials are not a valid problem: {error}") from None
    solution = solve(fitted_problem, collocation)
    if abs(solution.filling_time / solution_x[0] - 1) > 1e-6:
        raise SolverError(
            f"the fit's t_f {solution_x[0]:.6g} s is not the solve's {solution.filling_time:.6g} s"
            " for the fitted polynomials"
        )
    return fit_statistics(
        fitted_problem, solution, trace, fitted, coefficients, steady_end, window, collocation
    )


def _check_options(
    degree: int, inflow_degree: int, regularisation: float, max_area: float | None, window: float
) -> None:
    for name, value in (("degree", degree), ("inflow degree", inflow_degree)):
        if isinstance(value, bool) or not isinstance(value, Integral) or not 1 <= value <= MAX_DEGREE:
            raise ProblemError(f"{name} must be a whole number from 1 to {MAX_DEGREE}, got {value!r}")
    if not (
        isinstance(regularisation, Real)
        and not isinstance(regularisation, bool)
        and math.isfinite(regularisation)
        and regularisation >= 0
    ):
        raise ProblemError(f"regularisation must be a number >= 0, got {regularisation!r}")
    if isinstance(window, bool) or not isinstance(window, Real) or not 0 <= window < 0.5:
        raise ProblemError(f"window must be a half-width in T from 0 to less than 0.5, got {window!r}")
    if max_area is not None and not (math.isfinite(max_area) and max_area > fit_problem.SMALLEST_AREA):
        raise ProblemError(
            f"max_area must be a number above the smallest area {fit_problem.SMALLEST_AREA:g},"
            f" got {max_area!r}"
        )


def _bounds(shape: fit_problem.FitShape, steady_end: bool, max_area: float | None, x_bounds: tuple) -> dict:
    """IPOPT's bounds: on x, and on g (the collocation equations, then for a fitted area
    a(1) = k where ``steady_end`` and a(T) within [SMALLEST_AREA, max_area])."""
    n = shape.transcription.n_variables
    lbg, ubg = [np.zeros(n)], [np.zeros(n)]
    if any(name == "area" for name, _ in shape.fitted):
        end = 0.0 if steady_end else np.inf
        lbg += [[-end], np.full(fit_problem.AREA_CHECKS, fit_problem.SMALLEST_AREA)]
        ubg += [[end], np.full(fit_problem.AREA_CHECKS, np.inf if max_area is None else max_area)]
    return {"lbx": x_bounds[0], "ubx": x_bounds[1], "lbg": np.concatenate(lbg), "ubg": np.concatenate(ubg)}


def _objective_at(shape: fit_problem.FitShape, x0: np.ndarray, case: tuple, data: np.ndarray) -> float:
    p = fit_problem.parameter_vector(*case, 1.0, data)
    return float(fit_problem.fit_nlp(shape).objective(x0, p))


def _minimise(
    shape: fit_problem.FitShape, x0: np.ndarray, case: tuple, data: np.ndarray, scale: float, bounds: tuple
) -> np.ndarray:
    """IPOPT on the fit from x0 (w and the values), with the case (its vector and the
    regularisation weight) and the stage's data, the objective divided by ``scale`` (its value
    at a start).

    Unscaled, a misfit of order 1e-3 would be outweighed by the barrier terms of the area's
    bounds, and IPOPT would push the area off the data.
    """
    p = fit_problem.parameter_vector(*case, scale, data)
    nlp = fit_problem.fit_nlp(shape)
    try:
        result = nlp.solver(x0=x0, p=p, **_bounds(shape, *bounds))
    except RuntimeError as error:  # CasADi's refusal of the problem, e.g. crossed bounds
        raise SolverError(f"the fit could not be solved: {reason(error)}") from None
    stats = nlp.solver.stats()
    if not stats["success"]:
        raise SolverError(
            f"the fit did not converge: {stats['return_status']} after {stats['iter_count']} iterations"
        )
    return np.asarray(result["x"]).ravel()
