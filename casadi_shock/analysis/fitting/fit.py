"""Fitting the area polynomial (and optionally the inflow) to a measured force trace.

One IPOPT problem holds the polynomials, every fill time and the collocation states, with the
collocation equations and Eq 27 as constraints, so t_f stays the fitted area's filling time. The
misfit is taken first against a spline of the trace, then at its samples, outside windows around
the force's jumps. The fitted problem is solved again; the standard errors are Gauss-Newton's,
sigma^2 (J^T J)^-1 (on the null space of a(1) = k where imposed), J by the implicit function
theorem. The docs' fit-area how-to explains the fit in words.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from casadi_shock.analysis.extraction import MAX_DEGREE
from casadi_shock.analysis.fitting import checks, objectives, starts
from casadi_shock.analysis.fitting import problem as fit_problem
from casadi_shock.analysis.fitting.options import ORIGIN_AFTER, ORIGIN_SAMPLES, FitOptions, options_of
from casadi_shock.analysis.fitting.result import AreaFit, fit_statistics, refuse_few_samples
from casadi_shock.errors import FitQualityWarning, ProblemError, SolverError, ipopt_failure, reason
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.physics.parameters import MIN_COEFFICIENTS
from casadi_shock.physics.stages import Structure, staged_vector
from casadi_shock.problem.measurements import Trace, read_trace
from casadi_shock.problem.problem import Problem
from casadi_shock.solver.collocated import Collocated
from casadi_shock.solver.single import collocate_problem, solve

#: Another misfit round is made only where a sample lies more than EXCURSION intervals outside
#: its own (neighbouring intervals' polynomials agree near their common end).
EXCURSION = 0.25


def fit_area(
    problem: Problem,
    trace: Trace | str | Path,
    degree: int | None = None,
    *,
    steady_end: bool = True,
    max_area: float | None = None,
    regularisation: float | None = None,
    fit_inflow: bool = False,
    fit_area_polynomial: bool = True,
    inflow_degree: int | None = None,
    window: float | None = None,
    collocation: Collocation | None = None,
    fit_origin: bool | None = None,
    options: FitOptions | None = None,
) -> AreaFit:
    """Fit the area polynomial of ``degree`` (and/or the inflow) so that the force matches a trace.

    Several starts are tried (:mod:`.starts`): the problem's polynomials, the same with t_f first
    held at times read off the trace, and a continuation from a low degree. The first fit that
    follows the record is kept, else the one of smallest rms; SolverError where none is found.

    Parameters
    ----------
    problem
        The system's data and starting polynomials (the inflow kept unless ``fit_inflow``); a
        reefed problem's [inflation] functions are fitted, the last stage's and its defaults'.
    trace
        A :class:`Trace` or a CSV file with columns ``time`` (s from snatch) and ``force``.
    degree
        Degree of the area polynomial; None: chosen by the Bayesian information criterion among
        the degrees from 3 up that the samples allow (:attr:`AreaFit.degrees`).
    steady_end
        Require a(1) = k (``model.steady_area_ratio``): the report's definition of t_f.
    max_area
        Optional upper bound on a(T) over [T_0, 1] (over-inflation).
    fit_inflow, fit_area_polynomial, inflow_degree
        Fit the inflow polynomial too (of ``inflow_degree``, default its own), or instead.
    regularisation, window, collocation, fit_origin
        The fields of a :class:`~casadi_shock.FitOptions`, for a call without ``options``
        (``fit_origin``: fit where the snatch lies on the trace's clock too).
    options
        The fit's settings (default: :class:`~casadi_shock.FitOptions`'s).
    """
    settings = options_of(
        FitOptions,
        options,
        "fit_area",
        regularisation=regularisation,
        window=window,
        collocation=collocation,
        fit_origin=fit_origin,
    )
    trace = trace if isinstance(trace, Trace) else read_trace(trace)
    cuts = [0.0, *(line.cutter_time for line in problem.reefing)]
    if trace.time[-1] <= cuts[-1]:
        raise ProblemError(checks.too_early(trace))
    # the model runs to the trace's end, every sample compared, or ends at full inflation
    problem = problem.with_until(float(trace.time[-1]) if settings.after_inflation else None)
    fitted, degrees = checks.fitted_degrees(problem, degree, inflow_degree, fit_area_polynomial, fit_inflow)
    others = degrees["inflow"] + 1 if "inflow" in fitted else 0
    ends_at_k = "area" in fitted and steady_end
    lowest = min(starts.LOWEST_DEGREE, degrees["area"] or starts.LOWEST_DEGREE)
    area_free = (degrees["area"] or lowest) + 1 if "area" in fitted else 0
    refuse_few_samples(len(trace.time), area_free + others - int(ends_at_k) + int(settings.fit_origin))
    checks.check_max_area(problem, ends_at_k, max_area)

    def attempt(start: Problem, area_degree: int, pin: float | None) -> AreaFit:
        chosen = {**degrees, "area": area_degree}
        return _attempt(start, trace, fitted, chosen, steady_end, max_area, settings, pin)

    def solved(start: Problem) -> tuple[float, float]:
        solution = solve(start.with_until(None), settings.collocation)
        return solution.filling_time, solution.time_of_max_force

    if "area" not in fitted:
        failures: list[starts.Failure] = []
        found = starts.best_of(attempt, starts.own_starts(problem, trace, solved), 1, failures)
        if found is None:
            raise starts.no_fit("of the inflow", failures)
    elif degrees["area"] is None:
        highest = starts.highest_degree(len(trace.time), others, steady_end, MAX_DEGREE)
        found = starts.choose_degree(attempt, problem, trace, highest, solved)
    else:
        found = starts.fit_degree(attempt, problem, trace, degrees["area"], solved)
    try:  # what the file's inputs predicted, for the plot
        found = dataclasses.replace(found, prediction=solve(problem, settings.collocation))
    except (ProblemError, SolverError):
        pass
    for text in found.warnings():
        warnings.warn(text, FitQualityWarning, stacklevel=2)
    return found


def _attempt(
    problem: Problem,
    trace: Trace,
    fitted: tuple[str, ...],
    degrees: dict[str, int],
    steady_end: bool,
    max_area: float | None,
    settings: FitOptions,
    pin: float | None,
) -> AreaFit:
    """One fit from the problem's polynomials, its first guide holding t_f at ``pin`` (None:
    free), then free, then the misfit at the samples."""
    setup = _setup(problem, trace, fitted, degrees, steady_end, max_area, settings)
    # Stage 1 reaches the optimum's basin: the force against a spline of the trace at t = t_f T
    # (rough in t_f through noise, so only the way in).
    tr = setup.shape.transcription
    guide = objectives.guide_data(tr, setup.timing(setup.x0), trace, settings.window)
    scale = _objective_at(setup, setup.shape, setup.x0, guide)
    x = setup.x0
    if pin is not None:
        x = _minimise(setup, setup.shape, x, guide, scale, pin)
        guide = objectives.guide_data(tr, setup.timing(x), trace, settings.window)
    x = _minimise(setup, setup.shape, x, guide, scale)
    return _result(setup, _misfit(setup, x, scale))


@dataclass(frozen=True)
class _Setup:
    """What a fit keeps fixed: the problem and its polynomials, the trace, the options, the guide's
    shape, the case's (staged) vector, IPOPT's start (w, the fitted values) and bounds."""

    problem: Problem
    trace: Trace
    options: FitOptions
    steady_end: bool
    max_area: float | None
    own: dict[str, np.ndarray]
    shape: fit_problem.FitShape
    vector: np.ndarray
    x0: np.ndarray
    x_bounds: tuple[np.ndarray, np.ndarray]

    @property
    def case(self) -> tuple[np.ndarray, float]:
        """The case's vector and the regularisation weight (:func:`.problem.parameter_vector`)."""
        return self.vector, self.options.regularisation

    def shift(self, x: np.ndarray) -> float:
        """Where the snatch lies on the trace's clock at IPOPT's x (0 where not fitted)."""
        return float(x[-1]) if self.shape.origin else 0.0

    def timing(self, x: np.ndarray) -> np.ndarray:
        """Every segment's span, scale and origin at IPOPT's x (the fill times lead it)."""
        tr = self.shape.transcription
        return tr.timing_at(x[: tr.n_variables], self.vector)


def _setup(
    problem: Problem,
    trace: Trace,
    fitted: tuple[str, ...],
    degrees: dict[str, int],
    steady_end: bool,
    max_area: float | None,
    options: FitOptions,
) -> _Setup:
    """The fit's start: the starting polynomials solved on the options' mesh (refined where it
    fails its verification), and the guide's shape on the mesh that verified."""
    area0, inflow0 = (np.array(c, dtype=float) for c in problem.inflation.polynomials())
    own = {"area": area0, "inflow": inflow0}
    # The unknowns are the polynomials' values at Chebyshev points of [0, 1] (.problem).
    start = {
        name: np.polynomial.polynomial.polyval(fit_problem.chebyshev(degrees[name]), own[name])
        for name in fitted
    }
    if "area" in start and steady_end:  # start on a(1) = k, the last Chebyshev point being T = 1
        start["area"] = start["area"] * problem.model.steady_area_ratio / start["area"][-1]
    params = problem.parameters()
    n = max(MIN_COEFFICIENTS, degrees["area"] + 1, degrees["inflow"] + 1, len(area0), len(inflow0))
    found = _start_solve(problem, start, degrees["area"], options.collocation)
    sizes = tuple((name, len(values)) for name, values in start.items())
    structure = found.transcription.structure
    n = max(n, structure.n_coefficients)
    until = problem.deployment.until
    if problem.chained:
        structure = dataclasses.replace(structure, n_coefficients=n)
        vector = staged_vector(params, problem.lines(), n, until)
    else:
        structure, vector = Structure.unreefed(n, bool(problem.load.tethered)), params.vector(n)
    origin = options.fit_origin
    shape = fit_problem.FitShape(found.transcription.collocation, structure, sizes, origin=origin)
    x0 = np.concatenate([found.w, *start.values(), [0.0] * origin])
    lbx, ubx = np.full(x0.size, -np.inf), np.full(x0.size, np.inf)
    if origin:  # the snatch on the trace's clock, near its 0
        step = float(np.median(np.diff(trace.time)))
        t_f, T_0 = found.w[0], problem.model.drag_only_until
        lbx[-1] = -(T_0 * t_f + ORIGIN_SAMPLES * step)
        ubx[-1] = max(ORIGIN_SAMPLES * step, ORIGIN_AFTER * t_f)
    stages = found.transcription.n_stages
    lbx[:stages] = 1e-3 * found.w[:stages]
    # each reefed stage's inflation ends before its cutters fire, the last within the trace
    cuts = [0.0, *(line.cutter_time for line in problem.reefing)]
    ubx[:stages] = np.diff([*cuts, trace.time[-1]])
    if not np.all(lbx[:stages] < ubx[:stages]):
        raise ProblemError(checks.too_early(trace))
    return _Setup(problem, trace, options, steady_end, max_area, own, shape, vector, x0, (lbx, ubx))


def _start_solve(
    problem: Problem, start: dict[str, np.ndarray], degree: int, collocation: Collocation
) -> Collocated:
    """The solve of the starting polynomials themselves, so that IPOPT starts feasible; run on to
    the trace's end (``deployment.until``), which their opening must end before."""
    starting = {name: tuple(fit_problem.to_coefficients(len(v)) @ v) for name, v in start.items()}
    until = problem.deployment.until
    try:
        starting_problem = problem.with_polynomials(**starting)
        opening = collocate_problem(starting_problem.with_until(None), collocation) if until else None
    except (ProblemError, SolverError) as error:
        raise ProblemError(f"the starting polynomials of degree {degree} do not solve: {error}") from None
    if opening is not None and opening.full_inflation >= until:
        raise ProblemError(
            f"the starting polynomials' opening ends {opening.full_inflation:.4g} s after snatch, after"
            f" the trace's last sample ({until:.4g} s): give a trace that runs past full inflation, or"
            " start from polynomials that open sooner"
        )
    try:
        return collocate_problem(starting_problem, collocation, opening=opening)
    except (ProblemError, SolverError) as error:
        raise ProblemError(f"the starting polynomials of degree {degree} do not solve: {error}") from None


def _misfit(setup: _Setup, x0: np.ndarray, guide_scale: float) -> np.ndarray:
    """Stage 2, the least-squares fit itself: the calculated force at the trace's own samples
    (averaged in runs past ``most_samples``), each on the interval it falls in at the last t_f,
    from x0, in rounds while a sample leaves its interval. A fitted origin compares the samples
    before the trace's 0 too, from the earliest it may reach: where it moves the snatch back among
    them, they hold it there."""
    tr, window = setup.shape.transcription, setup.options.window
    earliest = setup.x_bounds[0][-1] if setup.shape.origin else 0.0
    times, forces = objectives.binned(*setup.trace.samples_from(earliest), setup.options.most_samples)
    assignment, scale = None, None
    for _ in range(setup.options.rounds):
        timing, shift = setup.timing(x0), setup.shift(x0)
        current = objectives.assign(tr, timing, times - shift, window)
        if assignment is not None and objectives.excursion(tr, timing, times - shift, assignment) < EXCURSION:
            break
        assignment = current
        shape = dataclasses.replace(setup.shape, slots=objectives.slots_for(tr, assignment))
        data = objectives.misfit_data(tr, shape.slots, timing, times, forces, assignment, shift=shift)
        if scale is None:  # one scale for every round: later ones start at the optimum, near 0
            scale = max(_objective_at(setup, shape, x0, data), guide_scale * 1e-12)
        x0 = _minimise(setup, shape, x0, data, scale)
    return x0


def _result(setup: _Setup, x: np.ndarray) -> AreaFit:
    """The fitted polynomials from IPOPT's x, solved again and checked, with their statistics."""
    trace, tr = setup.trace, setup.shape.transcription
    full = objectives.opening_end(setup.timing(x), tr.last_inflation)
    if full >= (1 - 1e-6) * trace.time[-1]:  # held at the trace's end
        # (a trace that ends at full inflation has no sample past it to fix t_f by)
        what = "last stage" if tr.n_lines else "t_f"
        raise ProblemError(
            f"the fit's {what} ran to the trace's last sample ({trace.time[-1]:.4g} s): give a trace"
            " that runs past full inflation (this one ends at or before it)"
        )
    low = setup.x_bounds[0][: tr.n_stages]
    if np.any(x[: tr.n_stages] <= low * (1 + 1e-6)):
        raise SolverError(
            f"the fit's t_f stopped on its lower bound ({low.min():.3g} s, a thousandth of the"
            " start's): start from polynomials whose opening is nearer the record's"
        )
    coefficients, offset = {}, tr.n_variables
    for name, size in setup.shape.fitted:
        coefficients[name] = tuple(
            float(c) for c in fit_problem.to_coefficients(size) @ x[offset : offset + size]
        )
        offset += size
    polynomials = {name: coefficients.get(name, tuple(setup.own[name])) for name in ("area", "inflow")}
    try:
        fitted_problem = setup.problem.with_polynomials(**polynomials)
    except ProblemError as error:
        raise SolverError(f"the fitted polynomials are not a valid problem: {error}") from None
    collocation = setup.shape.collocation
    solution = solve(fitted_problem, collocation)
    fills = [stage.filling_time for stage in solution.stages if stage.kind == "inflation"]
    for fitted_fill, solved in zip(x[: tr.n_stages], fills or [solution.filling_time]):
        if abs(solved / fitted_fill - 1) > 1e-6:
            raise SolverError(
                f"the fit's t_f {fitted_fill:.6g} s is not the solve's {solved:.6g} s"
                " for the fitted polynomials"
            )
    fitted = tuple(coefficients)
    window = setup.options.window
    on_bounds = checks.area_on_bounds(
        setup.problem, coefficients.get("area"), setup.steady_end, setup.max_area
    )
    origin = setup.shift(x) if setup.shape.origin else None
    if origin is not None:
        low, high = setup.x_bounds[0][-1], setup.x_bounds[1][-1]
        if not low * (1 - 1e-6) < origin < high * (1 - 1e-6):
            on_bounds += (
                f"the fitted origin stops on its bound ({origin:+.4g} s on the trace's clock):"
                " give the trace's origin nearer the snatch",
            )
        trace = trace.shifted(origin)  # on the model's clock, from snatch
    fit = fit_statistics(
        fitted_problem,
        solution,
        trace,
        fitted,
        coefficients,
        setup.steady_end,
        window,
        collocation,
        on_bounds,
        origin,
    )
    degree = len(coefficients["area"]) - 1 if "area" in coefficients else 0
    return dataclasses.replace(fit, degree=degree)


def _bounds(setup: _Setup, shape: fit_problem.FitShape, pin: float | None = None) -> dict:
    """IPOPT's bounds: on x (t_f held at ``pin`` where given, within its bounds), and on g (the
    collocation equations, then for a fitted area a(1) = k where ``steady_end`` and a(T) within
    [SMALLEST_AREA, max_area])."""
    n = shape.transcription.n_variables
    lbg, ubg = [np.zeros(n)], [np.zeros(n)]
    if any(name == "area" for name, _ in shape.fitted):
        end = 0.0 if setup.steady_end else np.inf
        top = np.inf if setup.max_area is None else setup.max_area
        lbg += [[-end], np.full(fit_problem.AREA_CHECKS, fit_problem.SMALLEST_AREA)]
        ubg += [[end], np.full(fit_problem.AREA_CHECKS, top)]
    lbx, ubx = setup.x_bounds
    if pin is not None:
        lbx, ubx = lbx.copy(), ubx.copy()
        lbx[0] = ubx[0] = min(max(pin, 1.01 * lbx[0]), 0.99 * ubx[0])
    return {"lbx": lbx, "ubx": ubx, "lbg": np.concatenate(lbg), "ubg": np.concatenate(ubg)}


def _objective_at(setup: _Setup, shape: fit_problem.FitShape, x0: np.ndarray, data: np.ndarray) -> float:
    p = fit_problem.parameter_vector(*setup.case, 1.0, data)
    return float(fit_problem.fit_nlp_for(shape, setup.options).objective(x0, p))


def _minimise(
    setup: _Setup,
    shape: fit_problem.FitShape,
    x0: np.ndarray,
    data: np.ndarray,
    scale: float,
    pin: float | None = None,
) -> np.ndarray:
    """IPOPT on the fit of ``shape`` from x0 with the stage's data, the objective divided by
    ``scale`` (its value at a start: unscaled, the area bounds' barrier outweighs the misfit),
    an unreefed t_f held at ``pin`` where given."""
    p = fit_problem.parameter_vector(*setup.case, scale, data)
    nlp = fit_problem.fit_nlp_for(shape, setup.options)
    try:
        result = nlp.solver(x0=x0, p=p, **_bounds(setup, shape, pin))
    except RuntimeError as error:  # CasADi's refusal of the problem, e.g. crossed bounds
        raise SolverError(f"the fit could not be solved: {reason(error)}") from None
    stats = nlp.solver.stats()
    if not stats["success"]:
        raise SolverError(f"the fit did not converge: {ipopt_failure(stats)}")
    return np.asarray(result["x"]).ravel()
