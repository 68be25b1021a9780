"""A fit's inputs checked before it starts: the fitted polynomials and degrees, the area's
bound, and a trace long enough to fit an opening."""

from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np

from casadi_shock.analysis.extraction import MAX_DEGREE
from casadi_shock.analysis.fitting import problem as fit_problem
from casadi_shock.errors import ProblemError
from casadi_shock.problem.measurements import Trace
from casadi_shock.problem.problem import Problem


def fitted_degrees(
    problem: Problem,
    degree: int | None,
    inflow_degree: int | None,
    fit_area_polynomial: bool,
    fit_inflow: bool,
) -> tuple[tuple[str, ...], dict[str, int | None]]:
    """The fitted polynomials and their degrees (the inflow's own by default; the area's None:
    to be chosen), checked."""
    fitted = tuple(name for name, on in (("area", fit_area_polynomial), ("inflow", fit_inflow)) if on)
    if not fitted:
        raise ProblemError("nothing to fit: fit the area, the inflow or both")
    if inflow_degree is None:
        inflow_degree = len(problem.inflation.polynomials()[1]) - 1
    for name, value in (("degree", degree), ("inflow degree", inflow_degree)):
        if value is None and name == "degree":
            continue
        if isinstance(value, bool) or not isinstance(value, Integral) or not 1 <= value <= MAX_DEGREE:
            raise ProblemError(f"{name} must be a whole number from 1 to {MAX_DEGREE}, got {value!r}")
    return fitted, {"area": None if degree is None else int(degree), "inflow": int(inflow_degree)}


def check_max_area(problem: Problem, ends_at_k: bool, max_area: float | None) -> None:
    """Refuse a bound on the area that no area, or no area ending at a(1) = k, meets."""
    if max_area is None:
        return
    if not (isinstance(max_area, Real) and math.isfinite(max_area) and max_area > fit_problem.SMALLEST_AREA):
        raise ProblemError(
            f"max_area must be a number above the smallest area {fit_problem.SMALLEST_AREA:g},"
            f" got {max_area!r}"
        )
    k = problem.model.steady_area_ratio
    if ends_at_k and max_area < k:
        raise ProblemError(
            f"max_area {max_area:g} is below model.steady_area_ratio = {k:g}, the area the fit"
            " must end at (steady_end)"
        )


def too_early(trace: Trace) -> str:
    """Why a trace that ends before an opening could end cannot be fitted."""
    return f"the trace ends {trace.time[-1]:.3g} s after snatch, too early to fit an opening"


def area_on_bounds(
    problem: Problem, area: tuple[float, ...] | None, steady_end: bool, max_area: float | None
) -> tuple[str, ...]:
    """Where a fitted area stops on one of its bounds over [T_0, 1], in words (none: it does not)."""
    if area is None:
        return ()
    T_0 = problem.model.drag_only_until
    T = T_0 + (1 - T_0) * np.linspace(0.0, 1.0, fit_problem.AREA_CHECKS)
    a = np.polynomial.polynomial.polyval(T, area)
    out = []
    if a.min() <= fit_problem.SMALLEST_AREA * (1 + 1e-3):
        out.append(
            f"the fitted area stops on its floor {fit_problem.SMALLEST_AREA:g} at T = {T[a.argmin()]:.3g}:"
            " the record asks for less; try a lower degree or another start"
        )
    inner = a[:-1] if steady_end else a  # a(1) = k = max_area is the constraint's, not the record's
    if max_area is not None and inner.max() >= max_area * (1 - 1e-6):
        out.append(
            f"the fitted area stops on max_area = {max_area:g} at T = {T[inner.argmax()]:.3g}:"
            " the record asks for more"
        )
    return tuple(out)
