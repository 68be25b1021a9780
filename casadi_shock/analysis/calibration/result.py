"""What a calibration found (:func:`casadi_shock.calibrate`): the estimates at the verified
solves, their statistics, and how they are shown.

Standard errors are Gauss-Newton's, (J^T J)^-1 of the weighted Jacobian J at the estimate. An
unknown is not identifiable where it moves along a direction of the unknowns (in units of their
bounds' widths, so the verdict is free of units) whose singular value is below IDENTIFIABLE of
the largest (its standard error is then infinite, its correlations NaN), where its standard
error is wider than its bounds, or where it ends on a bound (within ON_BOUND of their width): the
measurements then ask for a value beyond it, which the standard error does not describe.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from casadi_shock import plotting
from casadi_shock.analysis.calibration.rounds import ORIGIN
from casadi_shock.problem import units as unit_systems
from casadi_shock.problem.catalogue import input_unit

#: Singular values below this share of the largest leave a direction of the unknowns undetermined.
IDENTIFIABLE = 1e-8
#: An estimate this share of its bounds' width from one of them ends on it.
ON_BOUND = 1e-6


@dataclass(frozen=True)
class Calibration:
    """What :func:`calibrate` found.

    Attributes
    ----------
    values, standard_errors
        Each unknown's estimate and Gauss-Newton standard error, by name (a separate unknown's
        name is ``key[i]``, i the test's place from 1).
    correlation
        The unknowns' correlation matrix, in the order of ``values``.
    residuals
        Per measurement: (label, measured, computed, weighted residual).
    identifiable
        Per unknown: whether the measurements determine it (never where it ends on a bound).
    on_bound
        Per unknown: "low" or "high" where its estimate ends on that bound, else "".
    cost, evaluations, status
        Half the sum of squared weighted residuals; IPOPT's iterations (``ipopt``) or the
        least-squares search's function evaluations; and the method's last status.
    method
        ``ipopt`` or ``least-squares``.
    units
        The tests' unit system: :meth:`unit` gives each unknown's unit.
    """

    values: dict[str, float]
    standard_errors: dict[str, float]
    correlation: np.ndarray
    residuals: list[tuple[str, float, float, float]]
    identifiable: dict[str, bool]
    cost: float
    evaluations: int
    status: str
    method: str = "ipopt"
    units: str = "imperial"
    on_bound: dict[str, str] | None = None

    def unit(self, name: str) -> str:
        """The unit of an unknown by its name (``key`` or ``key[i]``; a trace's snatch instant
        in s)."""
        key = name.partition("[")[0]
        return "s" if key == ORIGIN else input_unit(key, self.units)

    def measurement_unit(self, label: str) -> str:
        """The unit of a measurement by its label ("max_force of test 1", "trace 2 at 0.5 s")."""
        result = "max_force" if label.startswith("trace") else label.partition(" of ")[0]
        return unit_systems.result_unit(result, self.units)

    def to_dict(self) -> dict:
        """The result as JSON-ready values (an infinite standard error and a NaN correlation are
        null), each estimate and measurement with its unit."""
        return {
            "values": self.values,
            "standard_errors": {name: _finite(e) for name, e in self.standard_errors.items()},
            "value_units": {name: self.unit(name) for name in self.values},
            "correlation": [[_finite(c) for c in row] for row in self.correlation.tolist()],
            "identifiable": self.identifiable,
            "on_bound": dict(self.on_bound or {}),
            "residuals": [
                {
                    "measurement": label,
                    "measured": a,
                    "computed": b,
                    "unit": self.measurement_unit(label),
                    "weighted": r,
                }
                for label, a, b, r in self.residuals
                if not label.startswith("trace")
            ],
            "trace_rms": _trace_rms(self.residuals),
            "cost": self.cost,
            "evaluations": self.evaluations,
            "status": self.status,
            "method": self.method,
            "unit_system": self.units,
            "units": {"weighted": "1", "trace_rms": "1", "cost": "1", "evaluations": "1", "correlation": "1"},
        }

    def describe(self) -> str:
        lines = [f"{'unknown':32s} {'estimate':>12s} {'std. error':>12s} {'unit':8s}"]
        for name, value in self.values.items():
            note = "" if self.identifiable[name] else "   not identifiable from these measurements"
            if (self.on_bound or {}).get(name):
                note = f"   on its {self.on_bound[name]} bound: not identifiable; widen it"
            lines.append(
                f"{name:32s} {value:12.6g} {self.standard_errors[name]:12.3g} {self.unit(name):8s}{note}"
            )
        lines.append(f"{'measurement':32s} {'measured':>12s} {'computed':>12s} {'unit':8s} {'weighted':>9s}")
        for label, measured, computed, weighted in self.residuals:
            if not label.startswith("trace"):
                unit = self.measurement_unit(label)
                lines.append(f"{label:32s} {measured:12.6g} {computed:12.6g} {unit:8s} {weighted:9.3f}")
        rms = _trace_rms(self.residuals)
        if rms is not None:
            lines.append(f"force traces: rms weighted residual {rms:.3f}")
        if len(self.values) > 1:
            lines.append("correlation: " + np.array2string(self.correlation, precision=3))
        steps = "IPOPT iterations" if self.method == "ipopt" else "evaluations"
        lines.append(f"cost {self.cost:.4g} after {self.evaluations} {steps} ({self.status})")
        return "\n".join(lines)

    def __repr__(self) -> str:
        values = ", ".join(f"{name} = {value:.6g} {self.unit(name)}" for name, value in self.values.items())
        return f"<Calibration ({self.method}): {values}>"

    def _repr_html_(self) -> str:
        rows = []
        for name, value in self.values.items():
            note = "" if self.identifiable[name] else " (not identifiable)"
            rows.append((name, f"{value:.6g} +- {self.standard_errors[name]:.3g} {self.unit(name)}{note}"))
        rows.append(("method", f"{self.method}: {self.status}"))
        return plotting.html_table("Calibration", rows)

    def plot(self, ax=None):
        """Each measured F_max and t_f beside the calibrated solve's, as a share of the
        measured, on ``ax`` (a new figure's where None); returns the Axes."""
        rows = [(label, a, b) for label, a, b, _ in self.residuals if not label.startswith("trace")]
        ax = plotting.axes(ax)
        positions = np.arange(len(rows))
        ax.barh(positions, [b / a - 1 if a else np.nan for _, a, b in rows], color="C0")
        ax.set_yticks(positions, [label for label, _, _ in rows])
        ax.axvline(0, color="black", linewidth=0.8)
        ax.set_xlabel("computed / measured - 1")
        ax.set_title("calibrated solves against the measurements")
        ax.grid(axis="x", alpha=0.3)
        return ax


def _finite(value: float) -> float | None:
    return value if np.isfinite(value) else None


def _trace_rms(residuals) -> float | None:
    found = [r for label, _, _, r in residuals if label.startswith("trace")]
    return float(np.sqrt(np.mean(np.square(found)))) if found else None


def _covariance(J: np.ndarray, widths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(J^T J)^-1 over the determined directions, in the unknowns' own units, and the unknowns an
    undetermined direction moves by more than 0.1 of its length."""
    scaled = J * widths
    _, singular, vt = np.linalg.svd(scaled)
    largest = singular.max() if singular.size else 0.0
    rank = int(np.sum(singular > IDENTIFIABLE * largest)) if largest > 0 else 0
    weak = np.zeros(len(widths), dtype=bool)
    for direction in vt[rank:]:
        weak |= np.abs(direction) > 0.1
    # (J^T J)^-1 over the same determined directions: V diag(1 / s^2) V^T
    determined = vt[:rank]
    covariance = (determined.T / singular[:rank] ** 2) @ determined * np.outer(widths, widths)
    return covariance, weak


def calibration_result(names, x, model, bounds: tuple, how: tuple, units: str) -> Calibration:
    """The estimate x solved and verified test by test (``model``: the calibration's residuals and
    Jacobian from the verified solves), with its statistics; ``bounds``: the unknowns' (low,
    high); ``how``: (evaluations, status, method)."""
    low, high = (np.asarray(b, dtype=float) for b in bounds)
    widths = high - low
    on_bound = {
        name: "low"
        if x[i] - low[i] <= ON_BOUND * widths[i]
        else "high"
        if high[i] - x[i] <= ON_BOUND * widths[i]
        else ""
        for i, name in enumerate(names)
    }
    weighted = model.residuals(x)
    covariance, weak = _covariance(model.jacobian(x), widths)
    errors = np.sqrt(np.clip(np.diag(covariance), 0, None))
    errors[weak] = np.inf
    scale = np.where((errors > 0) & np.isfinite(errors), errors, 1.0)
    correlation = covariance / np.outer(scale, scale)
    correlation[weak, :] = correlation[:, weak] = np.nan
    identifiable = {
        name: bool(not weak[index] and errors[index] < widths[index] and not on_bound[name])
        for index, name in enumerate(names)
    }
    residuals = [
        (
            f"{what} of test {test + 1}" if what != "trace" else f"trace {test + 1} at {t:.4g} s",
            measured,
            float(computed),
            float(r),
        )
        for (test, what, measured, _, t), computed, r, counted in zip(
            model.measured, model.computed, weighted, model.counted
        )
        if counted  # a trace's samples outside the opening and around the jump at T_0 do not
    ]
    evaluations, status, method = how
    return Calibration(
        values=dict(zip(names, map(float, x))),
        standard_errors=dict(zip(names, map(float, errors))),
        correlation=correlation,
        residuals=residuals,
        identifiable=identifiable,
        cost=float(np.sum(weighted**2) / 2),
        evaluations=int(evaluations),
        status=str(status),
        method=method,
        units=units,
        on_bound=on_bound,
    )
