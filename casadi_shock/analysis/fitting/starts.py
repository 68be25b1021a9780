"""Where a fit starts, and which of its fits it keeps: the problem's own polynomials, the same
with t_f first held at a time read off the record, and a continuation up from a low degree; the
degree itself chosen by the Bayesian information criterion where the caller gives none.

Each start runs the whole fit (:func:`.fit.fit_area`'s ``attempt``) and ends in a verified
solve, or in an error that says how it failed. A fit that follows the record (no quality
warning) ends the search; otherwise every start is tried and the smallest rms kept.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from casadi_shock.analysis.fitting.result import SPARE_SAMPLES, AreaFit
from casadi_shock.errors import ProblemError, SolverError
from casadi_shock.problem.measurements import Trace
from casadi_shock.problem.problem import Problem

#: The degree a continuation and a degree choice start from.
LOWEST_DEGREE = 3
#: A degree choice stops after this many degrees in a row that do not lower the criterion.
PATIENCE = 2
#: A start from the record is tried only where its t_f differs from every earlier start's by more
#: than this share.
DISTINCT = 0.03

#: One fit from a start: (its polynomials' problem, degree, t_f to hold first or None) -> AreaFit.
Attempt = Callable[[Problem, int, "float | None"], AreaFit]


@dataclass(frozen=True)
class Start:
    """A fit's start: whose polynomials, the t_f its first guide holds (None: the polynomials'
    own), and in words."""

    problem: Problem
    pin: float | None
    label: str


@dataclass(frozen=True)
class DegreeChoice:
    """A degree tried by a degree choice: its rms residual (the force's unit) and Bayesian
    information criterion, both None where no fit of it was found."""

    degree: int
    rms_residual: float | None
    criterion: float | None


def information_criterion(fit: AreaFit) -> float:
    """Schwarz's Bayesian information criterion of a least-squares fit: n ln(RSS / n) + p ln n
    over its n compared samples and p free parameters (smaller is better)."""
    n = len(fit.residuals)
    rss = max(float(fit.residuals @ fit.residuals), np.finfo(float).tiny)
    return n * math.log(rss / n) + fit.parameters * math.log(n)


def record_times(trace: Trace, end: float) -> tuple[float, float]:
    """The times of a record's peak and of its steepest fall after it (where the canopy's
    mass-derivative force ends), from snatch to ``end``, of a running mean over a few samples."""
    inside = (trace.time >= 0) & (trace.time <= end)
    time, force = trace.time[inside], trace.force[inside]
    width = max(3, 2 * (len(time) // 80) + 1)
    if len(time) < 2 * width:
        return float(time[np.argmax(force)]), float("nan")
    smooth = np.convolve(force, np.ones(width) / width, mode="valid")
    middle = time[width // 2 : width // 2 + smooth.size]
    peak = int(np.argmax(smooth))
    slope = np.gradient(smooth[peak:], middle[peak:]) if smooth.size - peak > 2 else np.zeros(1)
    return float(middle[peak]), float(middle[peak + int(np.argmin(slope))])


def own_starts(
    problem: Problem, trace: Trace, solved: Callable[[Problem], tuple[float, float]]
) -> list[Start]:
    """The problem's own polynomials, then (for an unreefed opening) the same with t_f first held
    at the record's estimates: its peak time over the start's T of peak, and its steepest fall.
    ``solved(problem)`` gives a start's t_f and time of peak force (s)."""
    starts = [Start(problem, None, "the problem's polynomials")]
    if problem.reefing:
        return starts
    try:
        t_f, t_peak = solved(problem)
    except (ProblemError, SolverError):
        return starts
    peak, fall = record_times(trace, float(trace.time[-1]))
    held = [t_f]
    for value, why in ((peak * t_f / t_peak, "the record's peak"), (fall, "the record's steepest fall")):
        if math.isfinite(value) and value > 0 and all(abs(value / t - 1) > DISTINCT for t in held):
            held.append(value)
            starts.append(Start(problem, value, f"t_f held first at {value:.4g} s, from {why}"))
    return starts


@dataclass(frozen=True)
class Failure:
    """A start that found no fit: its label, why, and whether the start itself could not be made
    (its polynomials do not solve on the trace: the caller's to change)."""

    label: str
    reason: str
    unusable: bool


def best_of(attempt: Attempt, starts: list[Start], degree: int, failures: list[Failure]) -> AreaFit | None:
    """The first fit of ``degree`` that follows the record, else the one of smallest rms (None:
    none found); each start that fails adds its reason to ``failures``."""
    found, unusable = [], []
    for start in starts:
        if any(start.problem is problem for problem in unusable):
            continue  # its polynomials do not solve on the trace, held t_f or not
        try:
            fit = attempt(start.problem, degree, start.pin)
        except (ProblemError, SolverError) as error:
            failures.append(Failure(start.label, str(error), isinstance(error, ProblemError)))
            if isinstance(error, ProblemError):
                unusable.append(start.problem)
            continue
        fit = dataclasses.replace(fit, start=start.label)
        if not fit.warnings():
            return fit
        found.append(fit)
    return min(found, key=lambda fit: fit.rms_residual) if found else None


def fit_degree(attempt: Attempt, problem: Problem, trace: Trace, degree: int, solved) -> AreaFit:
    """The best fit of ``degree``: from the problem's own starts, then by continuation from
    LOWEST_DEGREE; SolverError, naming every start and how it failed, where none is found."""
    failures: list[Failure] = []
    fit = best_of(attempt, own_starts(problem, trace, solved), degree, failures)
    if fit is not None and not fit.warnings():
        return fit
    if degree > LOWEST_DEGREE:
        degrees = range(LOWEST_DEGREE, degree + 1)
        ladder, choices = _ladder(attempt, problem, trace, degrees, solved, stop=False, tried=degree)
        climbed = ladder.get(degree)
        if climbed is not None:
            fit = climbed if fit is None or climbed.rms_residual < fit.rms_residual else fit
        elif fit is None:
            reached = f"reached degree {max(ladder)}" if ladder else "found no fit at any degree"
            failed = [c for c in choices if isinstance(c, Failure)]
            last = [c for c in failed if c.label.startswith(f"degree {degree},")]
            why = last[0].reason if last else "no start"
            # where no degree's start could be made either, the problem is the caller's to change
            unusable = not ladder and bool(failed) and all(c.unusable for c in failed)
            failures.append(
                Failure(f"the continuation from degree {LOWEST_DEGREE}", f"{reached}; {why}", unusable)
            )
    if fit is None:
        raise no_fit(f"of degree {degree}", failures)
    return fit


def choose_degree(attempt: Attempt, problem: Problem, trace: Trace, highest: int, solved) -> AreaFit:
    """The fit of the degree, from LOWEST_DEGREE up to ``highest``, of least information
    criterion, each degree started from the one below's fit; its ``degrees`` lists every degree
    tried."""
    ladder, choices = _ladder(attempt, problem, trace, range(LOWEST_DEGREE, highest + 1), solved, stop=True)
    if not ladder:
        failures = [c for c in choices if isinstance(c, Failure)]
        raise no_fit(f"of degree {LOWEST_DEGREE} to {highest}", failures)
    best = min(ladder.values(), key=information_criterion)
    return dataclasses.replace(best, degrees=tuple(c for c in choices if isinstance(c, DegreeChoice)))


def _ladder(attempt: Attempt, problem: Problem, trace: Trace, degrees: range, solved, stop: bool, tried=None):
    """Fits of each degree in turn, each started from the fit below (or where that fails, or at
    the first degree, from the problem's own starts, which have been ``tried`` at that degree
    already); with ``stop``, ending PATIENCE degrees after the criterion's least. Returns
    {degree: fit} and, per degree tried, a DegreeChoice (then its starts' Failures)."""
    ladder: dict[int, AreaFit] = {}
    choices: list = []
    below: AreaFit | None = None
    best, since = math.inf, 0
    for degree in degrees:
        failures: list[Failure] = []
        if below is None:
            fit = best_of(attempt, own_starts(problem, trace, solved), degree, failures)
        else:
            fit = best_of(
                attempt, [Start(below.problem, None, f"the degree-{below.degree} fit")], degree, failures
            )
            if fit is None and degree != tried:  # the fit below led nowhere: start afresh
                fit = best_of(attempt, own_starts(problem, trace, solved), degree, failures)
        if fit is None:
            labelled = [dataclasses.replace(f, label=f"degree {degree}, {f.label}") for f in failures]
            choices += [DegreeChoice(degree, None, None), *labelled]
            since += 1
        else:
            criterion = information_criterion(fit)
            ladder[degree], below = fit, fit
            choices.append(DegreeChoice(degree, fit.rms_residual, criterion))
            best, since = (criterion, 0) if criterion < best else (best, since + 1)
        if stop and since >= PATIENCE and ladder:
            break
    return ladder, choices


def highest_degree(samples: int, fitted_others: int, steady_end: bool, most: int) -> int:
    """The highest area degree a degree choice tries: ``most``, or fewer where the samples leave
    fewer than SPARE_SAMPLES over the parameters (``fitted_others``: the inflow's, if fitted)."""
    room = samples - SPARE_SAMPLES - fitted_others + int(steady_end) - 1
    return max(min(most, room), 1)


def no_fit(what: str, failures: list[Failure]) -> ProblemError | SolverError:
    """The one-line error of a fit that found nothing: a ProblemError where no start could be made
    (the first's reason), else a SolverError naming each start and how it failed (starts that
    failed alike together), and what to try."""
    if failures and all(failure.unusable for failure in failures):
        return ProblemError(failures[0].reason)
    alike: dict[str, list[str]] = {}
    for failure in failures:
        alike.setdefault(failure.reason, []).append(failure.label)
    tried = "; ".join(f"{' and '.join(labels)}: {reason}" for reason, labels in alike.items())
    return SolverError(
        f"no fit {what} found: {tried or 'no start could be made'}. Try a lower degree, regularisation"
        " (e.g. 1e-6), a window that ends sooner after the peak, or a problem whose polynomials open"
        " nearer the record"
    )
