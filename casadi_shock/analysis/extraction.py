"""Inflow extraction: the report's inverse step (Sections II.A, II.C and III).

The motion (Eqs 20-23) is integrated at a given t_f for v(T); for T >= T_0 the net inflow
velocity v_in* follows from the volume's rate (Eqs 5, 19), and b(T) = v_in*/v is fitted with a
least-squares polynomial (degree up to 10, as the report's subroutine). Eq 27 with the extracted
b gives back that t_f exactly when a(1) = k, else off by the volume V(1) - V_max that the area
curve adds or leaves out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from casadi_shock.errors import ProblemError, SolverError
from casadi_shock.physics import equations
from casadi_shock.physics.phases import canopy
from casadi_shock.problem.measurements import read_area_csv
from casadi_shock.problem.problem import Problem
from casadi_shock.solver.single import solve
from casadi_shock.solver.verification import integrate

#: The report's subroutine fitted polynomials "up to a maximum of 10".
MAX_DEGREE = 10
#: Points on [T_0, 1] at which b(T) is computed and fitted.
SAMPLES = 401


@dataclass(frozen=True)
class PolynomialFit:
    """A least-squares polynomial: coefficients in ascending powers of T and its residuals."""

    coefficients: tuple[float, ...]
    rms: float
    max_error: float

    @property
    def degree(self) -> int:
        return len(self.coefficients) - 1

    def __call__(self, T: np.ndarray) -> np.ndarray:
        return np.polynomial.polynomial.polyval(T, self.coefficients)


def fit_polynomial(T: np.ndarray, values: np.ndarray, degree: int) -> PolynomialFit:
    """Least-squares polynomial of ``degree`` through (T, values), in ascending powers of T.

    The fit is made in a scaled variable (numpy's ``Polynomial.fit``) for conditioning and then
    converted to powers of T, the form of the report's Tables III-VII.
    """
    _check_degree("degree", degree)
    T = np.asarray(T, dtype=float)
    values = np.asarray(values, dtype=float)
    if T.ndim != 1 or T.shape != values.shape:
        raise ProblemError(
            f"T and values must be two lists of one length, got shapes {T.shape} and {values.shape}"
        )
    if not (np.all(np.isfinite(T)) and np.all(np.isfinite(values))):
        raise ProblemError("T and values must be finite numbers: a NaN or infinity is among them")
    if len(T) <= degree:
        raise ProblemError(f"a polynomial of degree {degree} needs more than {degree} points, got {len(T)}")
    fit = np.polynomial.Polynomial.fit(T, values, degree)
    coefficients = np.zeros(degree + 1)
    converted = fit.convert().coef
    coefficients[: len(converted)] = converted
    residual = np.polynomial.polynomial.polyval(T, coefficients) - values
    largest = float(np.max(np.abs(residual)))
    # the rms in units of the largest error: the squares of errors near 1e300 overflow
    scaled = residual / largest if largest > 0 else residual
    return PolynomialFit(
        coefficients=tuple(float(c) for c in coefficients),
        rms=largest * float(np.sqrt(np.mean(scaled**2))) if largest > 0 else 0.0,
        max_error=largest,
    )


def _check_degree(name: str, degree: int) -> None:
    if isinstance(degree, bool) or not isinstance(degree, int) or not 0 <= degree <= MAX_DEGREE:
        raise ProblemError(f"{name} must be a whole number from 0 to {MAX_DEGREE}, got {degree!r}")


@dataclass(frozen=True)
class InflowExtraction:
    """An extracted inflow function and its round trip.

    Attributes
    ----------
    filling_time
        The t_f that went in.
    area
        The area polynomial used (the problem's, or the fit of measured points).
    area_fit
        The fit of the measured area points, where they were given.
    T, velocity, inflow_velocity, inflow_ratio
        On [T_0, 1]: v from the motion at t_f, v_in* (Eqs 5, 19) and b = v_in*/v.
    inflow
        The least-squares polynomial fit of b.
    roundtrip_filling_time
        t_f from solving Eq 27 with the area polynomial and the fitted inflow.
    volume_mismatch
        V(1) / V_max - 1: the volume the area curve ends with against Eq 27's V_max.
    """

    filling_time: float
    area: tuple[float, ...]
    area_fit: PolynomialFit | None
    T: np.ndarray
    velocity: np.ndarray
    inflow_velocity: np.ndarray
    inflow_ratio: np.ndarray
    inflow: PolynomialFit
    roundtrip_filling_time: float
    volume_mismatch: float
    units: str = "imperial"

    @property
    def roundtrip_error(self) -> float:
        """Relative difference of the round trip's t_f from the t_f that went in."""
        return self.roundtrip_filling_time / self.filling_time - 1

    def to_dict(self) -> dict:
        """The extraction as JSON-ready values, with ``units``, the unit of every number by its
        field's name."""
        out = {
            "filling_time": self.filling_time,
            "inflow": list(self.inflow.coefficients),
            "fit_rms": self.inflow.rms,
            "fit_max_error": self.inflow.max_error,
            "roundtrip_filling_time": self.roundtrip_filling_time,
            "roundtrip_error": self.roundtrip_error,
            "area": list(self.area),
            "volume_mismatch": self.volume_mismatch,
        }
        if self.area_fit is not None:
            out["area_fit_rms"] = self.area_fit.rms
        out["unit_system"] = self.units
        out["units"] = {
            "filling_time": "s",
            "roundtrip_filling_time": "s",
            **dict.fromkeys(("inflow", "fit_rms", "fit_max_error", "roundtrip_error", "area"), "1"),
            **dict.fromkeys(("volume_mismatch", "area_fit_rms"), "1"),
        }
        return out

    def __repr__(self) -> str:
        return (
            f"<InflowExtraction at t_f = {self.filling_time:g} s: degree {self.inflow.degree},"
            f" round trip t_f = {self.roundtrip_filling_time:.5g} s>"
        )

    def describe(self) -> str:
        """The extracted inflow function, its fit and its round trip, as text."""
        lines = [f"inflow function b(T) = v_in*/v, degree {self.inflow.degree}, ascending powers of T:"]
        lines += [f"  T^{n:<2d} {c: .10f}" for n, c in enumerate(self.inflow.coefficients)]
        lines.append(f"fit residual: rms {self.inflow.rms:.3g}, max {self.inflow.max_error:.3g}")
        if self.area_fit is not None:
            lines.append(f"area fit residual: rms {self.area_fit.rms:.3g} (degree {self.area_fit.degree})")
        lines.append(
            f"round trip: Eq 27 with this inflow gives t_f = {self.roundtrip_filling_time:.5g} s"
            f" ({100 * self.roundtrip_error:+.3f}% of {self.filling_time:g} s)"
        )
        if abs(self.volume_mismatch) > 1e-3:
            lines.append(
                f"note: the area curve ends with V(1) {100 * self.volume_mismatch:+.1f}% of V_max"
                " (a(1) is not model.steady_area_ratio), so the round trip cannot return t_f exactly"
            )
        return "\n".join(lines)


def extract_inflow(
    problem: Problem,
    filling_time: float,
    degree: int = 10,
    area_csv: str | Path | None = None,
    area_degree: int = 10,
) -> InflowExtraction:
    """Extract the inflow function b(T) of a system from its area function and filling time.

    Parameters
    ----------
    problem
        The system's data; its area function is used unless ``area_csv`` is given.
    filling_time
        t_f in seconds, as measured.
    degree
        Degree of the least-squares polynomial fitted to b(T) (the report: 10).
    area_csv
        Measured points (T, S_p/S_o), fitted first with a polynomial of ``area_degree``.

    Returns
    -------
    InflowExtraction
        The fitted inflow polynomial, its residuals and the round trip's t_f.
    """
    if problem.reefing:
        raise ProblemError(
            "extract-inflow works on an unreefed opening; this problem has [[reefing]] tables"
            " (each stage's functions are the problem's own)"
        )
    if isinstance(filling_time, bool) or not isinstance(filling_time, (int, float)):
        raise ProblemError(f"filling time must be a number, got {filling_time!r}")
    if not (math.isfinite(filling_time) and filling_time > 0):
        raise ProblemError(f"filling time must be a positive number of seconds, got {filling_time}")
    _check_degree("degree", degree)
    area_fit = None
    if area_csv is not None:
        area_fit = fit_polynomial(*read_area_csv(area_csv), area_degree)
        problem = problem.with_polynomials(area=area_fit.coefficients)
    params = problem.parameters()
    n = params.n_coefficients()
    p = params.vector(n)

    T0 = params.drag_only_until
    s = np.linspace(0.0, 1.0, SAMPLES)
    T = T0 + (1 - T0) * s
    try:
        velocity = integrate(p, float(filling_time), tuple(s))[0]
    except RuntimeError:
        velocity = np.array([np.nan])
    if not np.all(np.isfinite(velocity) & (velocity > 0)):
        raise SolverError(
            f"the motion at t_f = {filling_time:g} s cannot be integrated up to T = 1 with a positive"
            " speed (at this t_f the load may stall before the canopy fills), so no inflow function"
            " follows from it"
        )
    volume_rate = np.asarray(canopy(n).map(len(T))(T, p)[2]).ravel()
    inflow_velocity = np.array(
        [equations.net_inflow_velocity(params, t, rate, filling_time) for t, rate in zip(T, volume_rate)]
    )
    with np.errstate(over="ignore", invalid="ignore"):
        ratio = inflow_velocity / velocity
    if not np.all(np.isfinite(ratio)):
        raise ProblemError(
            f"filling time {filling_time:g} s: the inflow that fills the canopy in it overflows a"
            " float, out of any parachute's range"
        )
    inflow = fit_polynomial(T, ratio, degree)

    roundtrip = solve(problem.with_polynomials(inflow=inflow.coefficients))
    end_diameter = equations.projected_diameter(params, equations.area_ratio(params, 1.0))
    end_volume = equations.canopy_volume(params, end_diameter)
    return InflowExtraction(
        filling_time=float(filling_time),
        area=tuple(params.area),
        area_fit=area_fit,
        T=T,
        velocity=velocity,
        inflow_velocity=inflow_velocity,
        inflow_ratio=ratio,
        inflow=inflow,
        roundtrip_filling_time=roundtrip.filling_time,
        volume_mismatch=float(end_volume / equations.max_volume(params) - 1),
        units=problem.units,
    )
