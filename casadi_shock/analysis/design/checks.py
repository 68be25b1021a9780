"""What :func:`~casadi_shock.optimise` refuses, each in one line: unknown inputs and results,
empty or inverted bounds, bounds that make no valid case."""

from __future__ import annotations

import numbers

import numpy as np

from casadi_shock.errors import ProblemError, SolverError, did_you_mean
from casadi_shock.problem.keys import input_keys
from casadi_shock.solver.single import solve_case


def goal_of(minimise, maximise) -> tuple[str, int]:
    """The objective's name, and 1 to minimise it or -1 to maximise it."""
    if (minimise is None) == (maximise is None):
        raise ProblemError("optimise: give one result to minimise or to maximise")
    goal = minimise if minimise is not None else maximise
    if not isinstance(goal, str):
        raise ProblemError(f"optimise: the result to optimise must be a name, got {goal!r}")
    return goal, 1 if minimise is not None else -1


def choices_of(problem, choose) -> tuple[list[str], np.ndarray, np.ndarray]:
    """The chosen inputs' keys and bounds (low < high, both finite)."""
    if not isinstance(choose, dict) or not choose:
        raise ProblemError("optimise: choose at least one input, as {key: (low, high)}")
    known = input_keys(problem)
    keys, low, high = [], [], []
    for key, bounds in choose.items():
        if key not in known:
            raise ProblemError(
                f"optimise: unknown input {key!r}{did_you_mean(str(key), known)}"
                " (`casadi-shock keys` lists them)"
            )
        lo, hi = _pair(f"optimise: {key}'s bounds", bounds)
        if lo is None or hi is None or not lo < hi:
            raise ProblemError(f"optimise: {key}'s bounds must be two numbers, low < high, got {bounds!r}")
        keys.append(key)
        low.append(lo)
        high.append(hi)
    return keys, np.array(low), np.array(high)


def limits_of(subject_to) -> dict[str, tuple[float | None, float | None]]:
    if subject_to is None:
        return {}
    if not isinstance(subject_to, dict):
        raise ProblemError("optimise: subject_to must map result names to (low, high)")
    out = {}
    for name, bounds in subject_to.items():
        lo, hi = _pair(f"optimise: {name}'s limits", bounds)
        if lo is None and hi is None:
            raise ProblemError(f"optimise: {name}'s limits are both None: give a low or a high one")
        if lo is not None and hi is not None and not lo <= hi:
            raise ProblemError(f"optimise: {name}'s limits are inverted: {lo:g} > {hi:g}")
        out[str(name)] = (lo, hi)
    return out


def _pair(what: str, bounds) -> tuple[float | None, float | None]:
    try:
        lo, hi = bounds
    except (TypeError, ValueError):
        raise ProblemError(f"{what} must be a pair (low, high), got {bounds!r}") from None
    out = []
    for value in (lo, hi):
        if value is None:
            out.append(None)
        elif isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value):
            raise ProblemError(f"{what} must be finite numbers or None, got {bounds!r}")
        else:
            out.append(float(value))
    return out[0], out[1]


def inside(value: float, lo: float, hi: float) -> float:
    """A start: the problem's value, held inside its bounds (by a thousandth of their width)."""
    return min(max(value, lo + 1e-3 * (hi - lo)), hi - 1e-3 * (hi - lo))


def check_bounds(problem, keys, low, high, start) -> None:
    """Each bound with the other inputs at their starts must make a valid case that solves."""
    for i, key in enumerate(keys):
        for bound in (low[i], high[i]):
            values = start.copy()
            values[i] = bound
            try:
                solved(problem, keys, values, f"{key} = {bound:g}")
            except (ProblemError, SolverError) as error:
                message = str(error).removeprefix("optimise: ")
                raise ProblemError(
                    f"optimise: {key}'s bound {bound:g} makes no valid case (the other inputs at their"
                    f" starts): {message}"
                ) from None


def solved(problem, keys: list[str], values: np.ndarray, what: str):
    """The verified solve of the problem at the inputs' values."""
    case = problem.with_values(dict(zip(keys, map(float, values))))
    try:
        return solve_case(case)
    except SolverError as error:
        raise SolverError(f"optimise: {what} could not be solved: {error}") from None
