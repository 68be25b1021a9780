"""Unknown inputs estimated from tests: bounded weighted least squares.

:func:`calibrate` estimates named inputs within bounds from the tests' measured F_max, t_f and
force traces, minimising half the sum of the squared residuals (computed - measured) / sigma.
``ipopt`` is one IPOPT problem of every test's collocation (:mod:`.problem`, in the rounds of
:mod:`.rounds`); ``least-squares`` is scipy's trust-region reflective search on the verified
solves, its Jacobian exact by the implicit function theorem. Either estimate is then solved and
verified test by test. The docs' calibrate how-to explains both in words.
"""

from __future__ import annotations

import numpy as np

from casadi_shock.analysis.calibration import rounds
from casadi_shock.analysis.calibration.options import CalibrationOptions
from casadi_shock.analysis.calibration.result import Calibration, calibration_result
from casadi_shock.analysis.calibration.rounds import ORIGIN
from casadi_shock.analysis.fitting.objectives import used_samples
from casadi_shock.analysis.fitting.options import options_of
from casadi_shock.analysis.sensitivity import (
    force_at_times,
    sensitivities_at,
    state_derivatives,
)
from casadi_shock.errors import ProblemError, SolverError
from casadi_shock.problem.keys import input_keys, parameter_derivatives
from casadi_shock.problem.measurements import Trace
from casadi_shock.problem.problem import Problem
from casadi_shock.solver.single import as_problem


def calibrate(
    problems: list[Problem | str] | Problem | str,
    unknowns: dict[str, tuple[float, float]],
    *,
    separate: tuple[str, ...] = (),
    traces: list[Trace | None] | None = None,
    uncertainty: float | None = None,
    method: str | None = None,
    origin: tuple[float, float] | None = None,
    options: CalibrationOptions | None = None,
) -> Calibration:
    """Estimate ``unknowns`` (dotted key -> (low, high)) from the tests' measurements.

    Parameters
    ----------
    problems
        The tests, each with its ``[measured]`` F_max and/or t_f (or a trace).
    unknowns
        The inputs to estimate and their bounds, each from the problem's value held inside them.
    separate
        Keys of ``unknowns`` estimated per test (the others are shared by all tests).
    traces
        Per test, a force trace (or None); every sample is a measurement.
    origin
        Bounds (s) of each trace's snatch instant on its clock, fitted as unknown ``origin[i]``
        (model time = trace time - origin); None: snatch at the trace's time 0.
    uncertainty, method
        The fields of a :class:`~casadi_shock.CalibrationOptions`, for a call without ``options``.
    options
        The calibration's settings (default: :class:`~casadi_shock.CalibrationOptions`'s).
    """
    settings = options_of(CalibrationOptions, options, "calibrate", uncertainty=uncertainty, method=method)
    problems, traces = _tests(problems, traces)
    traced = [j for j, trace in enumerate(traces) if trace is not None]
    _check_unknowns(unknowns, separate, origin, traced)
    method = _method(settings.method)
    fitted = {**unknowns, **({ORIGIN: origin} if origin is not None else {})}
    vector = _layout(problems, fitted, separate, traced)
    measured = _measurements(problems, traces, settings.uncertainty)
    if not measured:
        raise ProblemError("calibrate: the tests have no measured F_max, t_f or trace")
    model = _Model(problems, traces, vector[1], measured, settings.window)
    names, _, low, high, start = vector
    status = ""
    if method == "ipopt":
        try:
            x, evaluations, status = _by_one_problem(problems, vector, measured, settings)
        except rounds.Unsettled as error:
            if settings.method is not None:
                raise SolverError(f"calibrate: {error}; --method least-squares searches otherwise") from None
            # e.g. F_max switching between two peaks at the estimate: the one IPOPT problem
            # follows one peak's interval, the least-squares search the verified solves
            method, status = "least-squares", f"after the one IPOPT problem: {error}; "
    if method == "least-squares":
        from scipy.optimize import least_squares  # not at import: the cold commands do not use it

        found = least_squares(model.residuals, start, jac=model.jacobian, bounds=(low, high), x_scale="jac")
        x, evaluations, status = found.x, int(found.nfev), status + str(found.message)
    how = (evaluations, status, method)
    return calibration_result(names, np.clip(x, low, high), model, (low, high), how, problems[0].units)


def _tests(problems, traces) -> tuple[list[Problem], list[Trace | None]]:
    """The tests as problems, each with its trace or None; ProblemError where they do not fit."""
    problems = [as_problem(p) for p in (problems if isinstance(problems, (list, tuple)) else [problems])]
    if not problems:
        raise ProblemError("calibrate: give at least one test")
    traces = list(traces) if traces is not None else [None] * len(problems)
    if len(traces) != len(problems):
        raise ProblemError("calibrate: give one trace (or None) per test")
    for i, (problem, trace) in enumerate(zip(problems, traces)):
        if trace is not None and not isinstance(trace, Trace):
            raise ProblemError(
                f"calibrate: test {i + 1}'s trace must be a Trace (casadi_shock.read_trace), got"
                f" {type(trace).__name__}"
            )
    if len({problem.units for problem in problems}) > 1:
        raise ProblemError("calibrate: the tests mix imperial and SI units; give them in one system")
    return problems, traces


def _check_unknowns(unknowns, separate, origin, traced) -> None:
    """Refuse no unknowns, a separate key that is not one, and an origin without a trace."""
    if not unknowns:
        raise ProblemError("calibrate: name at least one unknown")
    if ORIGIN in unknowns:
        raise ProblemError(
            f"calibrate: {ORIGIN!r} is not an input; a trace's snatch instant is fitted with"
            " origin=(LOW, HIGH) (--fit-origin=LOW:HIGH)"
        )
    for key in separate:
        if key not in unknowns:
            raise ProblemError(f"calibrate: {key!r} is separate but not an unknown")
    if origin is not None and not traced:
        raise ProblemError("calibrate: a snatch instant is fitted to a trace; give one")


def _method(chosen: str | None) -> str:
    """The method: the one chosen, else ``ipopt``."""
    return chosen or "ipopt"


def _by_one_problem(problems, vector, measured, options: CalibrationOptions):
    """The ``ipopt`` method's estimate, IPOPT's iterations and its last status
    (:func:`.rounds.estimate`); :class:`.rounds.Unsettled` where its rounds do not settle."""
    names, slots, low, high, start = vector
    keys = [name.partition("[")[0] for name in names]
    layout = rounds.Unknowns(keys, slots, low, high, problems[0].units)
    rows = [[m[1:] for m in measured if m[0] == j] for j in range(len(problems))]
    try:
        return rounds.estimate(problems, layout, start, rows, options)
    except rounds.Unsettled:
        raise
    except SolverError as error:
        raise SolverError(f"calibrate: {error}") from None
    except ProblemError as error:  # e.g. a trace with no sample within the opening
        message = str(error)
        raise ProblemError(message if message.startswith("calibrate") else f"calibrate: {message}") from None


def _layout(problems, unknowns, separate, traced):
    """The vector of unknowns: its names, each test's (key -> index), bounds and start (a
    trace's snatch instant, ORIGIN, is one per trace, from 0)."""
    names, slots, low, high, start = [], [dict() for _ in problems], [], [], []
    box = {key: _bounds(key, bounds) for key, bounds in unknowns.items()}
    for i, problem in enumerate(problems):
        test = problem.name or f"test {i + 1}"
        known = input_keys(problem)
        for key in box:
            if key != ORIGIN and key not in known:
                raise ProblemError(f"calibrate: {key!r} is not an input of {test}")
        # the search may reach either bound of an unknown (the others at their starts): both valid
        inputs = {key: _inside(problem.value(key), *box[key]) for key in box if key != ORIGIN}
        for key in inputs:
            for bound in box[key]:
                try:
                    problem.with_values({**inputs, key: bound})
                except ProblemError as error:
                    raise ProblemError(
                        f"calibrate: {key}'s bound {bound:g} does not suit {test} (the other"
                        f" unknowns at their starts): {error}"
                    ) from None
    for key, (lo, hi) in box.items():
        tests = traced if key == ORIGIN else range(len(problems)) if key in separate else [None]
        for i in tests:
            names.append(key if i is None else f"{key}[{i + 1}]")
            for j in range(len(problems)) if i is None else [i]:
                slots[j][key] = len(names) - 1
            value = 0.0 if key == ORIGIN else problems[0 if i is None else i].value(key)
            low.append(lo)
            high.append(hi)
            start.append(_inside(value, lo, hi))
    return names, slots, np.array(low), np.array(high), np.array(start)


def _inside(value: float, lo: float, hi: float) -> float:
    """An unknown's start: its value, held inside its bounds (by a thousandth of their width)."""
    return min(max(value, lo + 1e-3 * (hi - lo)), hi - 1e-3 * (hi - lo))


def _bounds(key: str, bounds) -> tuple[float, float]:
    """An unknown's (low, high) as numbers, low < high; ProblemError otherwise."""
    try:
        lo, hi = (float(b) for b in bounds)
    except (TypeError, ValueError):
        raise ProblemError(f"calibrate: {key} needs bounds (LOW, HIGH), got {bounds!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise ProblemError(f"calibrate: {key} needs bounds LOW < HIGH, got {bounds!r}")
    return lo, hi


def _measurements(problems, traces, uncertainty):
    """(test, what, measured, sigma, times) for every measurement."""
    out = []
    for i, (problem, trace) in enumerate(zip(problems, traces)):
        if problem.measured.max_force is not None:
            value = problem.measured.max_force
            out.append((i, "max_force", value, uncertainty * value, None))
        if problem.measured.filling_time is not None:
            value = problem.measured.filling_time
            out.append((i, "filling_time", value, uncertainty * value, None))
        if trace is not None:
            sigma = uncertainty * float(np.max(np.abs(trace.force)))  # > 0: a Trace has a positive peak
            for t, force in zip(trace.time, trace.force):
                out.append((i, "trace", float(force), sigma, float(t)))
    return out


class _Model:
    """The tests' computed measurements and their exact derivatives, remembered by the unknowns."""

    def __init__(self, problems, traces, slots, measured, window: float):
        self.problems, self.traces, self.slots, self.measured = problems, traces, slots, measured
        self.window = window
        self._at = None
        #: Per measurement, whether it counts (a trace's samples outside the computed opening and
        #: around the jump at T_0 do not: their residual is 0), at the last unknowns evaluated.
        self.counted = np.ones(len(measured), dtype=bool)

    def _evaluate(self, x: np.ndarray) -> None:
        if self._at is not None and np.array_equal(self._at[0], x):
            return
        values = np.zeros(len(self.measured))
        jacobian = np.zeros((len(self.measured), len(x)))
        for i, problem in enumerate(self.problems):
            slot = self.slots[i]
            keys = [key for key in slot if key != ORIGIN]
            case = problem.with_values({key: float(x[slot[key]]) for key in keys})
            shift = float(x[slot[ORIGIN]]) if ORIGIN in slot else 0.0
            rows = [r for r, m in enumerate(self.measured) if m[0] == i]
            samples = [self.measured[r] for r in rows]
            computed, gradient, rate, counted = _computed(case, keys, samples, shift, self.window)
            traced = np.array([self.measured[r][1] == "trace" for r in rows], dtype=bool)
            if traced.any() and not counted[traced].any():
                raise ProblemError(
                    f"calibrate: trace of test {i + 1}: no samples within the opening, outside the windows"
                    " at the force's jumps"
                )
            values[rows] = computed
            self.counted[rows] = counted
            for k, key in enumerate(keys):
                jacobian[rows, slot[key]] += gradient[:, k]
            if ORIGIN in slot:  # the model's time is the trace's minus the origin
                jacobian[rows, slot[ORIGIN]] -= rate
        sigma = np.array([m[3] for m in self.measured])
        measured = np.array([m[2] for m in self.measured])
        self.computed = values
        self._at = (x.copy(), (values - measured) / sigma, jacobian / sigma[:, None])

    def residuals(self, x):
        self._evaluate(x)
        return self._at[1]

    def jacobian(self, x):
        self._evaluate(x)
        return self._at[2]


def _computed(problem: Problem, keys: list[str], rows, shift: float, window: float) -> tuple[np.ndarray, ...]:
    """One test's computed measurements (its F_max and t_f, then its trace's samples at the
    model's times t - shift), their derivatives by the unknowns, dF/dt at the samples and
    whether each counts (outside the ``window`` around the force's jumps): one verified solve
    and one dw/dp for all of them."""
    traced = any(r[1] == "trace" for r in rows)
    try:
        problem, collocated = rounds.traced_solve(problem, [r[4] for r in rows if r[1] == "trace"], shift)
        # dw/dp for a trace's samples and an unreefed test's history; otherwise adjoint rows
        W = state_derivatives(collocated) if traced or not problem.reefing else None
        found = sensitivities_at(problem, collocated, keys, W)
    except SolverError as error:
        raise SolverError(f"calibrate: {problem.name or 'a test'}: {error}") from None
    single = [what for _, what, *_ in rows if what != "trace"]
    values = [found.values[what] for what in single]
    gradient = np.array([[found.derivatives[what][key] for key in keys] for what in single])
    rate = np.zeros(len(rows))
    counted = np.ones(len(rows), dtype=bool)
    times = np.array([r[4] for r in rows if r[1] == "trace"]) - shift
    if times.size:
        tr = collocated.transcription
        dp = parameter_derivatives(problem, keys, tr.n_coefficients)[1]
        # a sample outside the computed opening or around a jump of the force has residual 0
        used = used_samples(tr, tr.timing_at(collocated.w, collocated.p), times, window)
        force = np.array([r[2] for r in rows if r[1] == "trace"])
        dF, dF_dt = np.zeros((len(times), len(keys))), np.zeros(len(times))
        if used.any():
            force[used], gradient_used, dF_dt[used] = force_at_times(collocated, times[used], W)
            dF[used] = gradient_used @ dp
        values += list(force)
        gradient = np.vstack([gradient.reshape(len(single), len(keys)), dF])
        rate[len(single) :] = dF_dt
        counted[len(single) :] = used
    gradient = np.asarray(gradient, dtype=float).reshape(len(rows), len(keys))
    return np.array(values), gradient, rate, counted
