"""What a fit of the area (and inflow) polynomial to a force trace found, and how well it is
known: residuals at the trace's samples and the Gauss-Newton covariance of the coefficients."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from casadi_shock import plotting
from casadi_shock.analysis.fitting.objectives import used_samples
from casadi_shock.analysis.sensitivity import force_at_times, state_derivatives
from casadi_shock.errors import ProblemError
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.physics.parameters import coefficient_index
from casadi_shock.problem.measurements import Trace
from casadi_shock.problem.problem import Problem
from casadi_shock.solver.single import collocate_problem
from casadi_shock.solver.solution import Solution

#: The fewest samples a fit leaves over its free parameters: fewer cannot tell a fit from noise.
SPARE_SAMPLES = 5
#: A fit's rms residual above this many times the record's own noise says that the model does not
#: follow the record; so does a lag-1 correlation of the residuals above RESIDUAL_CORRELATION,
#: where the rms is above QUALITY_FLOOR of the peak (below it the residuals are the solver's).
NOISE_TIMES = 3.0
RESIDUAL_CORRELATION = 0.5
QUALITY_FLOOR = 1e-4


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
        Standard error of t_f (of a reefed opening's time from snatch to full inflation).
    stage_filling_time_errors
        A reefed opening's: the standard error of every inflation stage's t_f, in time order.
    covariance, factor
        Of the fitted coefficients; covariance = factor @ factor.T.
    trace, residuals
        The trace and the calculated minus measured force at its samples inside the opening
        (outside the windows around the force's jumps); ``used`` marks those samples.
    parameters
        The free parameters fitted (the coefficients, less one where a(1) = k fixes it).
    noise
        The record's own noise, from its samples' second differences (the force's unit).
    residual_correlation
        The residuals' correlation from one sample to the next (near 0: noise).
    on_bounds
        Where the fitted area stops on one of its bounds (its floor, ``max_area``), in words.
    origin, origin_error
        Where a fitted origin put the snatch on the given trace's clock (s; None: not fitted),
        and its standard error; ``trace`` is then on the model's clock, from that snatch.
    prediction
        The solve of the problem's own polynomials over the trace (None where they do not solve):
        what the file's inputs predicted.
    degree
        The fitted area polynomial's degree (0: the area was not fitted).
    start
        The start the fit was found from, in words.
    degrees
        Where the degree was chosen: a :class:`~casadi_shock.analysis.fitting.starts.DegreeChoice`
        for every degree tried (its rms and information criterion); empty where it was given.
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
    stage_filling_time_errors: tuple[float, ...] = ()
    parameters: int = 0
    noise: float = 0.0
    residual_correlation: float = 0.0
    on_bounds: tuple[str, ...] = ()
    origin: float | None = None
    origin_error: float = 0.0
    prediction: Solution | None = None
    degree: int = 0
    start: str = ""
    degrees: tuple = ()

    @property
    def rms_share(self) -> float:
        """The rms residual as a share of the trace's peak force."""
        return self.rms_residual / float(np.max(np.abs(self.trace.force)))

    @property
    def measured_max_force(self) -> float:
        """The trace's largest sample (the force's unit)."""
        return float(np.max(self.trace.force))

    @property
    def filling_time(self) -> float:
        return self.solution.filling_time

    @property
    def time_name(self) -> str:
        """What :attr:`filling_time` is: "t_f", or a reefed opening's "opening time"."""
        return "opening time" if self.stage_filling_time_errors else "t_f"

    @property
    def rms_residual(self) -> float:
        return float(np.sqrt(np.mean(self.residuals**2)))

    def area_error(self, T: np.ndarray) -> np.ndarray:
        """Standard error of a(T) from the coefficients' covariance."""
        if "area" not in self.fitted:
            return np.zeros(len(np.atleast_1d(T)))
        powers = np.vander(np.atleast_1d(T), len(self.area), increasing=True)
        return np.linalg.norm(powers @ self.factor[: len(self.area)], axis=1)

    def to_dict(self) -> dict:
        """The fit as JSON-ready values, with ``units``, the unit of every number by its field's
        name (the coefficients are dimensionless)."""
        n = len(self.area) if "area" in self.fitted else 0
        errors = list(self.standard_errors)
        force = self.solution.unit("max_force")
        units = {"area": "1", "inflow": "1", "filling_time": "s", "filling_time_error": "s"}
        units.update(rms_residual=force, max_force=force, time_of_max_force="s", samples="1")
        units.update(rms_share="1", parameters="1", noise=force, residual_correlation="1", degree="1")
        units.update(measured_max_force=force, criterion="1", origin="s", origin_error="s")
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
            "parameters": self.parameters,
            "rms_share": self.rms_share,
            "noise": self.noise,
            "residual_correlation": self.residual_correlation,
            "measured_max_force": self.measured_max_force,
            "origin": self.origin,
            "origin_error": self.origin_error,
            "degree": self.degree,
            "start": self.start,
            "degrees": [
                {"degree": c.degree, "rms_residual": c.rms_residual, "criterion": c.criterion}
                for c in self.degrees
            ],
            **({"stages": self._stages()} if self.stage_filling_time_errors else {}),
            "unit_system": self.problem.units,
            "units": units,
        }

    def _stages(self) -> list[dict]:
        """A reefed opening's inflation stages: name, t_f and its standard error (s)."""
        inflations = [stage for stage in self.solution.stages if stage.kind == "inflation"]
        return [
            {"name": stage.name, "filling_time": stage.filling_time, "filling_time_error": error}
            for stage, error in zip(inflations, self.stage_filling_time_errors)
        ]

    def describe(self) -> str:
        """The fitted coefficients with their standard errors, t_f, F_max and the residual."""
        summary = self.to_dict()
        force = self.solution.unit("max_force")
        lines = [f"fitted {', '.join(self.fitted)} to {summary['samples']} samples of the trace"]
        for name in self.fitted:
            errors = summary["standard_errors"][name]
            lines.append(f"{name} polynomial, ascending powers of T (coefficient, standard error):")
            lines += [
                f"  T^{n:<2d} {c: .8g}  +- {e:.2g}" for n, (c, e) in enumerate(zip(summary[name], errors))
            ]
        if self.stage_filling_time_errors:
            lines.append(f"opening time {self.filling_time:.5g} s +- {self.filling_time_error:.2g} s")
            for stage in self._stages():
                fill, error = stage["filling_time"], stage["filling_time_error"]
                lines.append(f"  {stage['name']}: t_f = {fill:.5g} s +- {error:.2g} s")
        else:
            lines.append(f"filling time t_f = {self.filling_time:.5g} s +- {self.filling_time_error:.2g} s")
        lines.append(
            f"F_max = {self.solution.max_force:.6g} {force} at t = {self.solution.time_of_max_force:.4g} s"
        )
        lines.append(
            f"rms residual {self.rms_residual:.4g} {force} ({self.rms_share:.2%} of the peak), the record's"
            f" own noise about {self.noise:.3g} {force}; {summary['samples']} samples for"
            f" {self.parameters} free parameters; residuals' correlation {self.residual_correlation:.2f}"
        )
        lines.append(f"measured peak {self.measured_max_force:.6g} {force}; found from {self.start}")
        if self.origin is not None:
            lines.append(
                f"snatch at {self.origin:+.4g} s +- {self.origin_error:.2g} s on the trace's clock (fitted)"
            )
        if self.degrees:
            tried = ", ".join(
                f"{c.degree}: " + ("no fit" if c.criterion is None else f"{c.criterion:.1f}")
                for c in self.degrees
            )
            lines.append(f"degree {self.degree} chosen by the information criterion (BIC) of {tried}")
        lines += [f"warning: {text}" for text in self.warnings()]
        return "\n".join(lines)

    def warnings(self) -> list[str]:
        """What the residuals and bounds say of the fit's quality, each in one line (none: it
        follows the record)."""
        out = list(self.on_bounds)
        if self.rms_share <= QUALITY_FLOOR:
            return out
        force = self.solution.unit("max_force")
        if self.noise > 0 and self.rms_residual > NOISE_TIMES * self.noise:
            out.append(
                f"the rms residual {self.rms_residual:.3g} {force} is {self.rms_residual / self.noise:.1f}"
                f" times the record's own noise ({self.noise:.3g} {force}): the model does not follow"
                " the record's shape"
            )
        if self.residual_correlation > RESIDUAL_CORRELATION:
            out.append(
                f"the residuals are correlated from sample to sample ({self.residual_correlation:.2f}):"
                " the model does not follow the record's shape; try another degree or start"
            )
        return out

    def __repr__(self) -> str:
        force = self.solution.unit("max_force")
        return (
            f"<AreaFit of {', '.join(self.fitted)} to {int(self.used.sum())} samples:"
            f" {self.time_name} = {self.filling_time:.5g} s, rms residual {self.rms_residual:.4g} {force}>"
        )

    def _repr_html_(self) -> str:
        force = self.solution.unit("max_force")
        rows = [
            ("fitted", ", ".join(self.fitted)),
            ("samples", str(int(self.used.sum()))),
            ("filling time t_f", f"{self.filling_time:.5g} +- {self.filling_time_error:.2g} s"),
            ("F_max", f"{self.solution.max_force:.6g} {force}"),
            ("rms residual", f"{self.rms_residual:.4g} {force}"),
        ]
        return plotting.html_table("AreaFit", rows)

    def plot(self, ax=None):
        """The trace's samples (and the record before its filter), the fitted force history and
        the problem's own prediction over time after snatch, with the measured and fitted
        peaks, on ``ax`` (a new figure's where None); returns the Axes."""
        force = self.solution.unit("max_force")
        ax = plotting.axes(ax)
        trace = self.trace
        if trace.unfiltered is not None:
            ax.plot(trace.time, trace.unfiltered, color="0.8", linewidth=0.6, label="record, unfiltered")
        name = f"record, {trace.filter}" if trace.filter else "record"
        ax.plot(trace.time, trace.force, ".", markersize=2, color="0.4", label=name)
        history = self.solution.history
        label = f"fit, {self.time_name} = {self.filling_time:.4g} s"
        ax.plot(history.time, history.force, color="C0", label=label)
        if self.prediction is not None:
            own = self.prediction.history
            ax.plot(own.time, own.force, "--", color="C2", linewidth=1, label="the problem's own polynomials")
        peak = int(np.argmax(trace.force))
        ax.plot(
            trace.time[peak],
            trace.force[peak],
            "v",
            color="0.2",
            label=f"measured peak {trace.force[peak]:.4g} {force}",
        )
        ax.plot(
            self.solution.time_of_max_force,
            self.solution.max_force,
            "^",
            color="C0",
            label=f"fitted F_max {self.solution.max_force:.4g} {force}",
        )
        ax.set_xlabel(plotting.label("time after snatch", "s"))
        ax.set_ylabel(plotting.label("force", force))
        ax.set_title(f"rms residual {self.rms_residual:.3g} {force}")
        ax.legend(fontsize="small")
        ax.grid(alpha=0.3)
        return ax


def fit_statistics(
    problem: Problem,
    solution: Solution,
    trace: Trace,
    fitted: tuple[str, ...],
    coefficients: dict[str, tuple[float, ...]],
    steady_end: bool,
    window: float,
    collocation: Collocation,
    on_bounds: tuple[str, ...] = (),
    origin: float | None = None,
) -> AreaFit:
    """Residuals at the trace's samples (on the model's clock) and the Gauss-Newton covariance of
    the coefficients, and of the fitted ``origin`` (the snatch on the trace's own clock) where
    given."""
    params = problem.parameters()
    found = collocate_problem(problem, collocation)
    tr = found.transcription
    n = tr.n_coefficients
    used = used_samples(tr, tr.timing_at(found.w, found.p), trace.time, window)
    W = state_derivatives(found)
    force, gradient, rate = force_at_times(found, trace.time[used], W)
    residuals = force - trace.force[used]

    columns, constraint = [], []
    for name in fitted:
        for index in range(len(coefficients[name])):
            columns.append(coefficient_index(name, index, n))
            constraint.append(1.0 if (name == "area" and steady_end) else 0.0)
    J = gradient[:, columns]
    fills = W[: tr.n_stages][:, columns]  # every stage's fill time; the last ends the opening
    if origin is not None:  # F(t - origin): d/d origin = -dF/dt; no fill time moves with it
        J = np.column_stack([J, -rate])
        fills = np.column_stack([fills, np.zeros(len(fills))])
        constraint.append(0.0)
    free = len(constraint) - (1 if any(constraint) else 0)
    refuse_few_samples(len(residuals), free)
    basis = np.eye(len(constraint))
    if any(constraint):  # a(1) = sum of the area coefficients = k: stay on its null space
        _, _, vt = np.linalg.svd(np.array([constraint]))
        basis = vt[1:].T
    # (J^T J)^-1 from J's SVD: positive semi-definite however ill-conditioned the monomials make J
    _, singular, vt = np.linalg.svd(J @ basis, full_matrices=False)
    dof = max(len(residuals) - len(singular), 1)
    sigma = math.sqrt(float(residuals @ residuals) / dof)
    kept = singular > singular[0] * 1e-14
    factor = basis @ vt[kept].T / singular[kept] * sigma
    covariance = factor @ factor.T
    fit = AreaFit(
        problem=problem,
        solution=solution,
        area=tuple(params.area),
        inflow=tuple(params.inflow),
        fitted=fitted,
        standard_errors=tuple(np.linalg.norm(factor[: len(columns)], axis=1)),
        filling_time_error=float(np.linalg.norm(fills[-1] @ factor)),
        covariance=covariance,
        factor=factor,
        trace=trace,
        residuals=residuals,
        used=used,
        stage_filling_time_errors=tuple(np.linalg.norm(fills @ factor, axis=1)) if tr.n_lines else (),
        parameters=free,
        noise=record_noise(trace.force[used]),
        residual_correlation=_lag_correlation(residuals),
        on_bounds=on_bounds,
        origin=origin,
        origin_error=0.0 if origin is None else float(np.linalg.norm(factor[-1])),
    )
    return fit


def refuse_few_samples(samples: int, parameters: int) -> None:
    """ProblemError where a fit would leave fewer than SPARE_SAMPLES samples over its parameters."""
    if samples - parameters < SPARE_SAMPLES:
        raise ProblemError(
            f"the fit has {parameters} free parameters for {samples} samples, fewer than"
            f" {SPARE_SAMPLES} left over to tell it from the noise: give more samples or a lower degree"
        )


def record_noise(force: np.ndarray) -> float:
    """A record's own noise: the robust deviation of its second differences over sqrt(6) (white
    noise's), an upper bound where the signal curves within a few samples."""
    if len(force) < 3:
        return 0.0
    second = np.diff(force, 2)
    return float(1.4826 * np.median(np.abs(second - np.median(second))) / math.sqrt(6))


def _lag_correlation(residuals: np.ndarray) -> float:
    """The correlation of each residual with the next (in time order)."""
    centred = residuals - residuals.mean()
    power = float(centred @ centred)
    return float(centred[:-1] @ centred[1:] / power) if power > 0 and len(centred) > 2 else 0.0
