"""What a solve returns: the filling time, the peak force, histories and the solver's report."""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from casadi_shock import plotting
from casadi_shock.errors import ProblemError
from casadi_shock.physics import equations
from casadi_shock.physics.parameters import Parameters
from casadi_shock.problem import units as unit_systems
from casadi_shock.problem.units import seconds
from casadi_shock.solver.history import History, Trajectory

#: The scalar results of a solve, as every result table and derivative names them.
RESULTS = ("filling_time", "max_force", "time_of_max_force", "final_velocity", "opening_shock_factor")
#: The numbers of a solve's report of itself, all dimensionless.
REPORT_NUMBERS = (
    "iterations",
    "continuity_residual",
    "velocity_error",
    "max_force_error",
    "time_of_max_force_error",
    "refinements",
)


@dataclass(frozen=True)
class Stage:
    """One stage of a chained opening: an inflation (with its own fill time), a reefed hold, or
    the open canopy after full inflation.

    Attributes
    ----------
    name
        "reefed 1", "hold 1", ..., "disreef" ("inflation" where unreefed), then "open".
    kind
        "inflation", "hold" or "open".
    start, end
        Its times, s after snatch.
    filling_time
        The inflation's t_f (its continuity equation's), s; None for a hold and the open phase.
    max_force, time_of_max_force
        The force's maximum over the stage (its ends included) and when, s after snatch.
    """

    name: str
    kind: str
    start: float
    end: float
    filling_time: float | None
    max_force: float
    time_of_max_force: float


@dataclass(frozen=True)
class SolverReport:
    """How the solve went.

    Attributes
    ----------
    status
        IPOPT's return status.
    iterations
        IPOPT's iteration count.
    continuity_residual
        Eq 27's residual, Q(1) - 1, from the independent re-integration at the solution's t_f.
    velocity_error
        abs(v(1) re-integrated - v(1) by collocation) / max(v_s, sqrt(g D_o)).
    verified_by
        The integrator that decided the check: "DOP853" (the fixed-step march) or "CVODES"
        (where the march's error bound left it undecided).
    max_force_error
        abs(F_max re-integrated - F_max) / F_max, by Eq 28 at the time of F_max.
    time_of_max_force_error
        How far the re-integrated force's maximum lies from the time of F_max, a share of t_f.
    mesh
        The discretisation the solution was found and verified on.
    refinements
        How many times the mesh asked for was refined, each after a failed verification.
    """

    status: str
    iterations: int
    continuity_residual: float
    velocity_error: float
    verified_by: str = "CVODES"
    max_force_error: float = 0.0
    time_of_max_force_error: float = 0.0
    mesh: str = ""
    refinements: int = 0


@dataclass(frozen=True)
class Solution:
    """The opening shock of one case, in the problem's units.

    Attributes
    ----------
    filling_time
        t_f, s; for a reefed opening, from snatch to full inflation (each stage's in ``stages``).
    max_force, time_of_max_force
        F_max (Eq 28) and when it occurs, s after snatch (over every stage, the open phase's too).
    final_velocity
        v at T = 1 (at full inflation).
    opening_shock_factor
        X = F_max / (0.5 rho v_s^2 C_Dp S_pmax); None when the steady drag is zero.
    units
        The unit system, "imperial" (ft, lbf, slug, s) or "SI" (m, kg, N, s); see :meth:`unit`.
    solver
        Status, iterations and verification.
    history
        The dense histories (computed on first access).
    name
        The problem's name.
    measured_max_force, measured_filling_time
        The problem's measured values, where it has them.
    stages
        A reefed opening's stages in time order, and the open phase where the solve runs on past
        full inflation (``until``); empty for the report's opening.
    """

    filling_time: float
    max_force: float
    time_of_max_force: float
    final_velocity: float
    opening_shock_factor: float | None
    units: str
    solver: SolverReport
    _trajectory: Trajectory = field(repr=False, compare=False)
    name: str = ""
    measured_max_force: float | None = None
    measured_filling_time: float | None = None
    stages: tuple[Stage, ...] = ()

    @property
    def end_time(self) -> float:
        """The end of the histories, s after snatch: full inflation, or ``until``."""
        return self.stages[-1].end if self.stages else self.filling_time

    @property
    def reefed(self) -> bool:
        return any(stage.kind == "hold" for stage in self.stages)

    @property
    def stage_of_max_force(self) -> int | None:
        """Which of ``stages`` holds F_max (None for an unreefed opening)."""
        if not self.stages:
            return None
        return max(range(len(self.stages)), key=lambda i: self.stages[i].max_force)

    @property
    def descent_speed(self) -> float:
        """The steady descent speed under the open canopy at the deployment's density
        (:func:`~casadi_shock.physics.equations.descent_speed`), in the speed's unit."""
        p = self._trajectory.p
        return float(
            equations.descent_speed(Parameters.of_column(p, self._trajectory.structure.n_coefficients))
        )

    def unit(self, result: str) -> str:
        """The unit of a result by its name (``"max_force"``: "lbf" or "N")."""
        return unit_systems.result_unit(result, self.units)

    @functools.cached_property
    def history(self) -> History:
        """The dense histories, evaluated on the collocation polynomials at first use."""
        return dataclasses.replace(self._trajectory.history(), units=self.units)

    def history_at(self, T: np.ndarray | None = None, *, time: np.ndarray | None = None) -> History:
        """The histories at an unreefed opening's dimensionless T in [0, 1], or at ``time`` in s
        after snatch up to :attr:`end_time`; a time on a boundary is taken just after it."""
        if (T is None) == (time is None):
            raise ProblemError("history_at takes T or time, one of them")
        if T is not None:
            if self.reefed:
                raise ProblemError(
                    "a reefed opening's T is each stage's own: give history_at the times (time=, in s)"
                )
            T = _times(T, 1.0, "T must be a one-dimensional array of times in [0, 1]")
            if self.stages:  # run on past full inflation: its clock is in seconds
                return self.history_at(time=T * self.filling_time)
            return dataclasses.replace(self._trajectory.history(T), units=self.units)
        end = self.end_time
        message = (
            f"time must be a one-dimensional array of times in [0, {end:.6g}] s (to the end of the solve)"
        )
        time = _times(time, end, message)
        return dataclasses.replace(self._trajectory.history_at_times(time), units=self.units)

    def units_of_fields(self) -> dict[str, str]:
        """The unit of every number of :meth:`to_dict`, by its field's name."""
        out = {result: self.unit(result) for result in RESULTS}
        out.update(dict.fromkeys(REPORT_NUMBERS, "1"))
        if self.stages:
            out.update(start="s", end="s")
        return out

    def to_dict(self) -> dict:
        """The results as a JSON-ready dict: the scalar results, the solver's report, any measured
        values and stages, the unit system, and ``units``: each number's unit by field."""
        out = {
            "name": self.name,
            "filling_time": self.filling_time,
            "max_force": self.max_force,
            "time_of_max_force": self.time_of_max_force,
            "final_velocity": self.final_velocity,
            "opening_shock_factor": self.opening_shock_factor,
            "unit_system": self.units,
            "solver": asdict(self.solver),
        }
        measured = {
            "max_force": self.measured_max_force,
            "filling_time": self.measured_filling_time,
        }
        if any(value is not None for value in measured.values()):
            out["measured"] = measured
        if self.stages:
            out["stages"] = [asdict(stage) for stage in self.stages]
            out["stage_of_max_force"] = self.stages[self.stage_of_max_force].name
        out["units"] = self.units_of_fields()
        return out

    def describe(self) -> str:
        """A short human summary."""
        force, speed = self.unit("max_force"), self.unit("final_velocity")
        lines = [self.name] if self.name else []
        if self.stages:
            lines += self._describe_stages(force)
        if self.reefed:
            first = f"opening time        t     = {seconds(self.filling_time)} s (snatch to full inflation)"
            where = f" ({self.stages[self.stage_of_max_force].name})"
        else:
            first = f"filling time        t_f   = {seconds(self.filling_time)} s"
            where = f" (T = {self.time_of_max_force / self.filling_time:.4f})"
            if self.stages:
                where = f" ({self.stages[self.stage_of_max_force].name})"
        lines += [
            first,
            f"maximum force       F_max = {self.max_force:.6g} {force}"
            f" at t = {seconds(self.time_of_max_force)} s{where}",
            f"velocity at T = 1   v     = {self.final_velocity:.5g} {speed}",
        ]
        if self.opening_shock_factor is not None:
            lines.append(f"opening-shock factor X   = {self.opening_shock_factor:.4f}")
        if self.measured_max_force is not None:
            deviation = 100 * (self.max_force / self.measured_max_force - 1)
            lines.append(
                f"measured F_max            {self.measured_max_force:.6g} {force}"
                f" (calculated {deviation:+.1f}%)"
            )
        if self.measured_filling_time is not None:
            lines.append(f"measured t_f              {self.measured_filling_time:.4g} s")
        s = self.solver
        lines.append(
            f"solver: {s.status}, {s.iterations} iteration{'' if s.iterations == 1 else 's'};"
            f" Eq 27 residual {s.continuity_residual:.1e} ({s.verified_by}),"
            f" F_max {s.max_force_error:.1e}"
        )
        if s.refinements:
            lines.append(
                f"mesh refined {s.refinements} times to {s.mesh}, where the coarser failed verification"
            )
        return "\n".join(lines)

    def _describe_stages(self, force: str) -> list[str]:
        lines = [f"{'stage':10s} {'from':>8s} {'to':>8s} {'fill time':>10s} {'F_max':>12s} {'at':>8s}"]
        for stage in self.stages:
            fill = "" if stage.filling_time is None else f"{seconds(stage.filling_time)} s"
            lines.append(
                f"{stage.name:10s} {seconds(stage.start, 6)} s {seconds(stage.end, 6)} s {fill:>10s}"
                f" {stage.max_force:8.6g} {force} {seconds(stage.time_of_max_force, 6)} s"
            )
        return lines

    def __repr__(self) -> str:
        name = f" {self.name!r}" if self.name else ""
        kind = "opening time" if self.reefed else "t_f"
        return (
            f"<Solution{name}: {kind} = {seconds(self.filling_time)} s, F_max = {self.max_force:.6g}"
            f" {self.unit('max_force')} at {seconds(self.time_of_max_force)} s>"
        )

    def _repr_html_(self) -> str:
        force = self.unit("max_force")
        rows = [
            ("opening time" if self.reefed else "filling time t_f", f"{seconds(self.filling_time)} s"),
            ("maximum force F_max", f"{self.max_force:.6g} {force}"),
            ("time of F_max", f"{seconds(self.time_of_max_force)} s"),
            ("velocity at full inflation", f"{self.final_velocity:.5g} {self.unit('final_velocity')}"),
        ]
        if self.opening_shock_factor is not None:
            rows.append(("opening-shock factor X", f"{self.opening_shock_factor:.4f}"))
        rows += [(f"{stage.name}: F_max", f"{stage.max_force:.6g} {force}") for stage in self.stages]
        rows.append(("solver", f"{self.solver.status}, verified by {self.solver.verified_by}"))
        return plotting.html_table(self.name or "Solution", rows)

    def plot(self, ax=None, measured: bool = True, trace=None, **style):
        """The force history with F_max marked (and any measured F_max and t_f, a reefed opening's
        stages, a measured ``trace``'s samples behind it) on ``ax`` (a new figure's where None),
        ``style`` for its line; returns the Axes."""
        style = {"color": "C0", "label": "calculated", **style}
        if trace is not None:
            ax = plotting.axes(ax)
            peak = float(np.max(trace.force))
            label = f"record, peak {peak:.6g} {self.unit('max_force')}"
            ax.plot(trace.time, trace.force, ".", markersize=2, color="0.6", label=label, zorder=1)
        ax = self.history.plot("force", ax=ax, **style)
        force = self.unit("max_force")
        label = f"F_max = {self.max_force:.6g} {force}"
        ax.plot(self.time_of_max_force, self.max_force, "o", color=style["color"], label=label)
        if measured and self.measured_max_force is not None:
            ax.axhline(
                self.measured_max_force,
                color="C3",
                linestyle="--",
                label=f"measured F_max = {self.measured_max_force:.6g} {force}",
            )
        if measured and self.measured_filling_time is not None:
            ax.axvline(
                self.measured_filling_time, color="C3", linestyle=":", linewidth=1, label="measured t_f"
            )
        for number, stage in enumerate(self.stages):
            if number:
                ax.axvline(stage.start, color="0.5", linestyle="--", linewidth=0.8)
            where = {"xycoords": ("data", "axes fraction"), "xytext": (3, -12), "textcoords": "offset points"}
            ax.annotate(stage.name, (stage.start, 1.0), **where, fontsize="x-small", color="0.3")
            ax.plot(stage.time_of_max_force, stage.max_force, "v", color="0.3", markersize=4)
        ax.set_title(self.name or "opening shock")
        ax.legend(loc="best", fontsize="small")
        return ax

    def write_csv(self, path: str | Path) -> None:
        """Write the histories, one row per time, units in the header."""
        self.history.write_csv(path)


def shock_factor(params: Parameters, max_force: float) -> float | None:
    """The opening-shock factor X of a peak force; None where it is undefined (no steady drag)."""
    if not equations.steady_drag_area(params):
        return None
    factor = float(equations.opening_shock_factor(params, max_force))
    return factor if math.isfinite(factor) else None


def _times(values, end: float, message: str) -> np.ndarray:
    try:
        found = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ProblemError(message) from None
    if found.ndim != 1 or np.any(~np.isfinite(found)) or np.any((found < 0) | (found > end)):
        raise ProblemError(message)
    return found


def stage_key(stage) -> str:
    """A stage's name as the prefix of its results: "reefed_1", "hold_1", "disreef", "open"."""
    return stage.name.replace(" ", "_")


def stage_results(stages) -> dict[str, float]:
    """Each stage's fill time (inflations only), force maximum and its time, by name
    (``<stage>.filling_time``, ``<stage>.max_force``, ``<stage>.time_of_max_force``)."""
    out = {}
    for stage in stages:
        key = stage_key(stage)
        if stage.filling_time is not None:
            out[f"{key}.filling_time"] = stage.filling_time
        out[f"{key}.max_force"] = stage.max_force
        out[f"{key}.time_of_max_force"] = stage.time_of_max_force
    return out
