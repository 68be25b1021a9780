"""Fitting the area polynomial (and optionally the inflow) to a measured force trace.

One IPOPT problem: the polynomial's coefficients, t_f and the collocation states are all decision
variables; the collocation equations and Eq 27 are constraints, so t_f stays the filling time of
the fitted area; the objective is the squared difference between the calculated force at the
history's grid points T and a smooth (cubic B-spline) interpolant of the trace at t = t_f T.
Around the jump at T_0 a window is left out of the objective: there the trace and the model
jump at places that only coincide at the optimum.

Afterwards the fitted problem is solved again by :func:`casadi_shock.solve` (a solution whose t_f
disagrees is an error), the residuals are taken at the trace's own samples, and the standard
errors of the coefficients and of t_f come from the Gauss-Newton covariance sigma^2 (J^T J)^-1
of those residuals, J by the implicit function theorem (with a(1) = k, on its null space).
"""

from __future__ import annotations

import csv
import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from casadi_shock import model
from casadi_shock.collocation import Collocation, transcription
from casadi_shock.errors import ProblemError, SolverError
from casadi_shock.extraction import MAX_DEGREE
from casadi_shock.parameters import MIN_COEFFICIENTS, SCALARS, Parameters
from casadi_shock.problem import Inflation, Problem
from casadi_shock.sensitivity import force_at_times, state_derivatives
from casadi_shock.solution import Solution
from casadi_shock.solver import collocate, solve

#: At most this many samples of the trace enter the fit (longer traces are averaged in runs).
MAX_POINTS = 400
#: The first stage's coarse average of the trace, and its samples per collocation interval.
COARSE_POINTS = 100
GUIDE_SAMPLES = 8
#: Rounds of IPOPT, each after assigning the samples to intervals at the last t_f; another round
#: is made only where a sample has come to lie more than EXCURSION intervals outside its own
#: (the polynomials of neighbouring intervals agree near their common end to the collocation's
#: accuracy, and so a polynomial a little past its interval is as good).
ROUNDS = 5
EXCURSION = 0.25
#: Points on [T_0, 1] at which the fitted area must stay positive (and below a bound).
AREA_CHECKS = 61
SMALLEST_AREA = 1e-4
#: A fitted area may wiggle more than the report's; the fit's default mesh is twice as fine.
FIT_COLLOCATION = Collocation(inflation_intervals=24)


@dataclass(frozen=True)
class Trace:
    """A measured force trace: time in seconds from snatch, force in the problem's unit."""

    time: np.ndarray
    force: np.ndarray

    def __post_init__(self) -> None:
        time = np.asarray(self.time, dtype=float)
        force = np.asarray(self.force, dtype=float)
        if time.ndim != 1 or time.shape != force.shape or len(time) < 10:
            raise ProblemError(
                "trace: time and force must be two columns of the same length, 10 rows or more"
            )
        if not (np.all(np.isfinite(time)) and np.all(np.isfinite(force))):
            raise ProblemError("trace: time and force must be finite numbers")
        if time[0] < 0 or np.any(np.diff(time) <= 0):
            raise ProblemError("trace: time must start at or after 0 and increase")
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "force", force)


def read_trace(path: str | Path) -> Trace:
    """A trace from a CSV file with the columns ``time`` and ``force``."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            rows = list(csv.DictReader(handle))
    except OSError as error:
        raise ProblemError(f"{path}: cannot read the trace ({error.strerror})") from None
    if not rows or not {"time", "force"} <= set(rows[0]):
        raise ProblemError(f"{path}: the trace needs the columns 'time' and 'force'")
    try:
        time = [float(row["time"]) for row in rows]
        force = [float(row["force"]) for row in rows]
    except (TypeError, ValueError):
        raise ProblemError(f"{path}: every time and force must be a number") from None
    try:
        return Trace(np.array(time), np.array(force))
    except ProblemError as error:
        raise ProblemError(f"{path}: {error}") from None


@dataclass(frozen=True)
class AreaFit:
    """A fitted area (and inflow) polynomial and what it explains of the trace.

    Attributes
    ----------
    problem
        The problem with the fitted polynomials in place of its own.
    solution
        Its solve (the fitted force history, F_max, t_f).
    area, inflow
        Coefficients, ascending powers of T.
    standard_errors
        Of the fitted coefficients (area first, then inflow where fitted), Gauss-Newton.
    filling_time_error
        Standard error of t_f.
    covariance, factor
        Of the fitted coefficients; covariance = factor @ factor.T.
    trace, residuals
        The trace and the calculated minus measured force at its samples inside the opening
        (outside the window around T_0); ``used`` marks those samples.
    """

    problem: Problem
    solution: Solution
    area: tuple[float, ...]
    inflow: tuple[float, ...]
    fitted: tuple[str, ...]
    standard_errors: tuple[float, ...]
    filling_time_error: float
    covariance: np.ndarray
    factor: np.ndarray
    trace: Trace
    residuals: np.ndarray
    used: np.ndarray

    @property
    def filling_time(self) -> float:
        return self.solution.filling_time

    @property
    def rms_residual(self) -> float:
        return float(np.sqrt(np.mean(self.residuals**2)))

    def area_error(self, T: np.ndarray) -> np.ndarray:
        """Standard error of a(T) from the coefficients' covariance."""
        if "area" not in self.fitted:
            return np.zeros(len(np.atleast_1d(T)))
        powers = np.vander(np.atleast_1d(T), len(self.area), increasing=True)
        return np.linalg.norm(powers @ self.factor[: len(self.area)], axis=1)

    def summary(self) -> dict:
        n = len(self.area) if "area" in self.fitted else 0
        errors = list(self.standard_errors)
        return {
            "area": list(self.area),
            "inflow": list(self.inflow),
            "fitted": list(self.fitted),
            "filling_time": self.filling_time,
            "filling_time_error": self.filling_time_error,
            "rms_residual": self.rms_residual,
            "max_force": self.solution.max_force,
            "time_of_max_force": self.solution.time_of_max_force,
            "standard_errors": {"area": errors[:n], "inflow": errors[n:]},
            "samples": int(self.used.sum()),
        }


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
    window: float = 0.02,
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
    trace = trace if isinstance(trace, Trace) else read_trace(trace)
    fitted = tuple(name for name, on in (("area", fit_area_polynomial), ("inflow", fit_inflow)) if on)
    if not fitted:
        raise ProblemError("nothing to fit: fit the area, the inflow or both")
    area0, inflow0 = (np.array(c, dtype=float) for c in problem.inflation.polynomials())
    inflow_degree = len(inflow0) - 1 if inflow_degree is None else inflow_degree
    _check_options(degree, inflow_degree, regularisation, max_area)

    # The unknowns are the polynomials' values at Chebyshev points of [0, 1], not their monomial
    # coefficients: values of order 0.01 to 1 are well scaled for IPOPT, coefficients of degree 7
    # or more (up to 1e5, cancelling) are not. coefficients = basis @ values.
    degrees = {"area": degree, "inflow": inflow_degree}
    own = {"area": area0, "inflow": inflow0}
    nodes = {name: _chebyshev(degrees[name]) for name in fitted}
    to_coefficients = {name: np.linalg.inv(np.vander(nodes[name], increasing=True)) for name in fitted}
    start = {name: np.polynomial.polynomial.polyval(nodes[name], own[name]) for name in fitted}
    if "area" in fitted and steady_end:  # start on a(1) = k, the last Chebyshev point being T = 1
        start["area"] = start["area"] * problem.model.steady_area_ratio / start["area"][-1]
    params = problem.parameters()
    n = max(MIN_COEFFICIENTS, degree + 1, inflow_degree + 1, len(area0), len(inflow0))
    collocation = collocation or FIT_COLLOCATION
    tr = transcription(collocation, n)
    # Start from the solve of the starting polynomials themselves, so that IPOPT starts feasible.
    starting = {name: tuple(to_coefficients[name] @ start[name]) for name in fitted}
    try:
        found = collocate(_with(problem, starting).parameters(), collocation)
    except (ProblemError, SolverError) as error:
        raise ProblemError(f"the starting polynomials of degree {degree} do not solve: {error}") from None

    unknown = {name: ca.SX.sym(name, len(start[name])) for name in fitted}
    polynomials = {name: ca.mtimes(ca.DM(to_coefficients[name]), unknown[name]) for name in fitted}
    area = polynomials.get("area", ca.DM(area0))
    inflow = polynomials.get("inflow", ca.DM(inflow0))
    p = ca.vertcat(*[float(getattr(params, name)) for name in SCALARS], _pad(area, n), _pad(inflow, n))
    w = ca.SX.sym("w", tr.n_variables)
    P = Parameters(**{name: getattr(params, name) for name in SCALARS}, area=area, inflow=inflow)
    T0 = params.drag_only_until

    penalty = regularisation * _curvature(area, T0) if regularisation else 0
    constraints = _constraints(tr, w, p, P, "area" in fitted, steady_end, max_area)
    x = ca.vertcat(w, *unknown.values())
    solution_x = np.concatenate([found.w, *(start[name] for name in fitted)])
    lbx = np.full(x.shape[0], -np.inf)
    ubx = np.full(x.shape[0], np.inf)
    lbx[0], ubx[0] = 1e-3 * found.w[0], trace.time[-1]
    bounds = (lbx, ubx)
    # Stage 1, to reach the optimum's basin: the calculated force against a spline through a
    # coarse average of the trace at t = t_f T. Smooth in t_f where the trace is, but through
    # noise the spline is rough in t_f, so it is only the way in.
    coarse = _binned(trace, COARSE_POINTS)
    guide = _guide(tr, w, p, coarse, T0, window) + penalty
    scale = _objective_at(x, guide, solution_x)
    solution_x = _minimise(x, guide, constraints, bounds, solution_x, scale)
    # Stage 2, the least-squares fit itself: the calculated force at the trace's own samples
    # (averaged in runs past MAX_POINTS), each on the interval it falls in at the last t_f.
    times, forces = _binned(trace, MAX_POINTS)
    spans = [tuple(float(v) for v in layout.phase.span(params.vector(n))) for layout in tr.layouts]
    assignment = None
    for round_ in range(ROUNDS):
        current = _assign(tr, params, times, float(solution_x[0]), window)
        if (
            assignment is not None
            and _excursion(tr, spans, times, float(solution_x[0]), assignment) < EXCURSION
        ):
            break
        assignment = current
        misfit = _misfit(tr, w, p, spans, times, forces, assignment) + penalty
        if round_ == 0:  # one scale for every round: later ones start at the optimum, near 0
            scale = max(_objective_at(x, misfit, solution_x), scale * 1e-12)
        solution_x = _minimise(x, misfit, constraints, bounds, solution_x, scale)
    coefficients, offset = {}, tr.n_variables
    for name in fitted:
        values = solution_x[offset : offset + len(start[name])]
        coefficients[name] = tuple(float(c) for c in to_coefficients[name] @ values)
        offset += len(start[name])
    fitted_area = coefficients.get("area", tuple(area0))
    fitted_inflow = coefficients.get("inflow", tuple(inflow0))
    try:
        fitted_problem = dataclasses.replace(
            problem, inflation=Inflation(area=fitted_area, inflow=fitted_inflow)
        )
    except ProblemError as error:
        raise SolverError(f"the fitted polynomials are not a valid problem: {error}") from None
    solution = solve(fitted_problem, collocation)
    if abs(solution.filling_time / solution_x[0] - 1) > 1e-6:
        raise SolverError(
            f"the fit's t_f {solution_x[0]:.6g} s is not the solve's {solution.filling_time:.6g} s"
            " for the fitted polynomials"
        )
    return _statistics(fitted_problem, solution, trace, fitted, coefficients, steady_end, window, collocation)


def _check_options(degree: int, inflow_degree: int, regularisation: float, max_area: float | None) -> None:
    for name, value in (("degree", degree), ("inflow degree", inflow_degree)):
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_DEGREE:
            raise ProblemError(f"{name} must be a whole number from 1 to {MAX_DEGREE}, got {value!r}")
    if not (
        isinstance(regularisation, (int, float)) and math.isfinite(regularisation) and regularisation >= 0
    ):
        raise ProblemError(f"regularisation must be a number >= 0, got {regularisation!r}")
    if max_area is not None and not (math.isfinite(max_area) and max_area > 0):
        raise ProblemError(f"max_area must be a positive number, got {max_area!r}")


def _curvature(area: ca.SX, T0: float) -> ca.SX:
    """The integral of a''(T)^2 over [T_0, 1], by Gauss-Legendre quadrature."""
    if area.shape[0] <= 2:
        return ca.SX(0)
    second = ca.vertcat(*[(j + 2) * (j + 1) * area[j + 2] for j in range(area.shape[0] - 2)])
    points, weights = np.polynomial.legendre.leggauss(20)
    T = T0 + (1 - T0) * (points + 1) / 2
    return sum(wt * (1 - T0) / 2 * model.polynomial(second, t) ** 2 for t, wt in zip(T, weights))


def _constraints(
    tr, w: ca.SX, p: ca.SX, P: Parameters, area_fitted: bool, steady_end: bool, max_area: float | None
) -> tuple[ca.SX, np.ndarray, np.ndarray]:
    """The collocation equations with Eq 27; for a fitted area, a(1) = k and its bounds."""
    g = [tr.residuals(w, p)]
    lbg, ubg = [np.zeros(tr.n_variables)], [np.zeros(tr.n_variables)]
    if area_fitted:
        if steady_end:
            g.append(model.area_ratio(P, 1.0) - P.steady_area_ratio)
            lbg.append([0.0])
            ubg.append([0.0])
        checks = np.linspace(P.drag_only_until, 1, AREA_CHECKS)
        g.append(ca.vertcat(*[model.area_ratio(P, t) for t in checks]))
        lbg.append(np.full(AREA_CHECKS, SMALLEST_AREA))
        ubg.append(np.full(AREA_CHECKS, np.inf if max_area is None else max_area))
    return ca.vertcat(*g), np.concatenate(lbg), np.concatenate(ubg)


def _with(problem: Problem, polynomials: dict[str, tuple[float, ...]]) -> Problem:
    """The problem with some of its polynomials replaced."""
    area, inflow = problem.inflation.polynomials()
    chosen = {"area": tuple(area), "inflow": tuple(inflow), **polynomials}
    return dataclasses.replace(problem, inflation=Inflation(**chosen))


def _chebyshev(degree: int) -> np.ndarray:
    """degree + 1 Chebyshev-Lobatto points of [0, 1]."""
    return (1 - np.cos(np.pi * np.arange(degree + 1) / degree)) / 2


def _pad(c, n: int):
    return ca.vertcat(c, ca.DM.zeros(n - c.shape[0]))


def _objective_at(x: ca.SX, objective: ca.SX, x0: np.ndarray) -> float:
    return float(ca.Function("f", [x], [objective])(x0))


def _minimise(
    x: ca.SX, objective: ca.SX, constraints: tuple, bounds: tuple, x0: np.ndarray, scale: float
) -> np.ndarray:
    """IPOPT on the fit from x0, the objective divided by ``scale`` (its value at a start).

    Unscaled, a misfit of order 1e-3 would be outweighed by the barrier terms of the area's
    bounds, and IPOPT would push the area off the data.
    """
    g, lbg, ubg = constraints
    solver = ca.nlpsol(
        "fit_area",
        "ipopt",
        {"x": x, "f": objective / scale, "g": g},
        {
            "print_time": False,
            "show_eval_warnings": False,  # IPOPT backs off steps that leave the canopy's shape
            "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-10, "mu_init": 1e-4, "max_iter": 500},
        },
    )
    result = solver(x0=x0, lbx=bounds[0], ubx=bounds[1], lbg=lbg, ubg=ubg)
    stats = solver.stats()
    if not stats["success"]:
        raise SolverError(
            f"the fit did not converge: {stats['return_status']} after {stats['iter_count']} iterations"
        )
    return np.asarray(result["x"]).ravel()


def _guide(tr, w: ca.SX, p: ca.SX, coarse: tuple[np.ndarray, np.ndarray], T0: float, window: float) -> ca.SX:
    """Mean square of (calculated - spline of the trace at t_f T) / max|trace| on the history grid."""
    times, forces = coarse
    spline = ca.interpolant("trace", "bspline", [times], forces)
    scale = float(np.max(np.abs(forces)))
    total, count = 0, 0
    for phase, layout in enumerate(tr.layouts):
        for k, s in zip(*tr.sample_positions(phase, GUIDE_SAMPLES)):
            Z = ca.reshape(w[tr.block(phase, int(k))], layout.phase.n_states, layout.n_points)
            T, _, outputs = tr.values[phase](s, Z, k, w[0], p)
            if abs(float(ca.evalf(T)) - T0) < window:
                continue
            total += ((outputs[0] - spline(w[0] * T)) / scale) ** 2
            count += 1
    return total / count


def _binned(trace: Trace, most: int) -> tuple[np.ndarray, np.ndarray]:
    """The trace, averaged over runs of consecutive samples where it has more than ``most``."""
    group = math.ceil(len(trace.time) / most)
    usable = len(trace.time) // group * group
    if group == 1:
        return trace.time, trace.force
    shape = (-1, group)
    return trace.time[:usable].reshape(shape).mean(axis=1), trace.force[:usable].reshape(shape).mean(axis=1)


def _assign(tr, params: Parameters, times: np.ndarray, filling_time: float, window: float) -> np.ndarray:
    """Each sample's phase and interval at this t_f (-1: outside the opening or near T_0)."""
    T0 = params.drag_only_until
    T = times / filling_time
    out = np.full((len(times), 2), -1)
    for phase, (inside, k, _) in enumerate(tr.locate(params.vector(tr.n_coefficients), np.minimum(T, 1.0))):
        chosen = np.flatnonzero(inside)
        out[chosen, 0] = phase
        out[chosen, 1] = k
    out[(T > 1) | (np.abs(T - T0) < window)] = -1
    return out


def _excursion(tr, spans: list, times: np.ndarray, filling_time: float, assignment: np.ndarray) -> float:
    """How far (in intervals) any sample now lies outside the interval it was assigned to."""
    worst = 0.0
    for (phase, k), time in zip(assignment, times):
        if phase < 0:
            continue
        start, end = spans[phase]
        s = (time / filling_time - start) / ((end - start) / tr.layouts[phase].intervals) - k
        worst = max(worst, -s, s - 1)
    return worst


def _misfit(
    tr, w: ca.SX, p: ca.SX, spans: list, times: np.ndarray, forces: np.ndarray, assignment: np.ndarray
) -> ca.SX:
    """Mean square of (calculated - measured) / max|measured| over the assigned samples.

    A sample is evaluated on the polynomial of the interval it was assigned to at the last t_f;
    as t_f moves in between it may lie a little outside it, where the polynomial extends smoothly.
    """
    scale = float(np.max(np.abs(forces)))
    total, count = 0, 0
    for (phase, k), time, force in zip(assignment, times, forces):
        if phase < 0:
            continue
        layout = tr.layouts[phase]
        start, end = spans[phase]
        h = (end - start) / layout.intervals
        s = (time / w[0] - start) / h - k
        block = w[tr.block(phase, int(k))]
        Z = ca.reshape(block, layout.phase.n_states, layout.n_points)
        _, _, outputs = tr.values[phase](s, Z, k, w[0], p)
        total += ((outputs[0] - force) / scale) ** 2
        count += 1
    if count == 0:
        raise ProblemError("trace: no samples within the opening")
    return total / count


def _statistics(
    problem: Problem,
    solution: Solution,
    trace: Trace,
    fitted: tuple[str, ...],
    coefficients: dict[str, tuple[float, ...]],
    steady_end: bool,
    window: float,
    collocation: Collocation,
) -> AreaFit:
    """Residuals at the trace's samples and the Gauss-Newton covariance of the coefficients."""
    params = problem.parameters()
    found = collocate(params, collocation)
    n = found.transcription.n_coefficients
    T0 = params.drag_only_until
    T = trace.time / solution.filling_time
    used = (trace.time <= solution.filling_time) & (np.abs(T - T0) >= window)
    W = state_derivatives(found)
    force, gradient = force_at_times(found, trace.time[used], W)
    residuals = force - trace.force[used]

    columns, constraint = [], []
    for name in fitted:
        first = len(SCALARS) + (0 if name == "area" else n)
        for index in range(len(coefficients[name])):
            columns.append(first + index)
            constraint.append(1.0 if (name == "area" and steady_end) else 0.0)
    J = gradient[:, columns]
    dtf = W[0][columns]
    basis = np.eye(len(columns))
    if any(constraint):  # a(1) = sum of the area coefficients = k: stay on its null space
        _, _, vt = np.linalg.svd(np.array([constraint]))
        basis = vt[1:].T
    # (J^T J)^-1 from the SVD of J, so that the covariance is positive semi-definite however
    # ill-conditioned the monomial basis makes J.
    _, singular, vt = np.linalg.svd(J @ basis, full_matrices=False)
    dof = max(len(residuals) - len(singular), 1)
    sigma = math.sqrt(float(residuals @ residuals) / dof)
    kept = singular > singular[0] * 1e-14
    factor = basis @ vt[kept].T / singular[kept] * sigma  # covariance = factor @ factor.T
    covariance = factor @ factor.T
    return AreaFit(
        problem=problem,
        solution=solution,
        area=tuple(params.area),
        inflow=tuple(params.inflow),
        fitted=fitted,
        standard_errors=tuple(np.linalg.norm(factor, axis=1)),
        filling_time_error=float(np.linalg.norm(dtf @ factor)),
        covariance=covariance,
        factor=factor,
        trace=trace,
        residuals=residuals,
        used=used,
    )


def write_problem(problem: Problem, path: str | Path) -> None:
    """Write a problem as a problem file (TOML) that :func:`casadi_shock.load_problem` reads."""
    import tomli_w

    data: dict = {"name": problem.name, "units": problem.units}
    for section in ("parachute", "load", "deployment", "inflation", "model", "measured"):
        values = {k: v for k, v in dataclasses.asdict(getattr(problem, section)).items() if v is not None}
        values = {k: list(v) if isinstance(v, tuple) else v for k, v in values.items()}
        if values:
            data[section] = values
    Path(path).write_text(tomli_w.dumps(data), encoding="utf-8")
