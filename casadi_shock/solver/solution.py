"""What a solve returns: the filling time, the peak force, histories and the solver's report."""

from __future__ import annotations

import csv
import functools
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from casadi_shock.errors import ProblemError
from casadi_shock.numerics.interpolation import evaluate, sample
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.numerics.transcription import transcription
from casadi_shock.physics import equations
from casadi_shock.physics.parameters import Parameters, tethered_of
from casadi_shock.physics.phases import OUTPUTS
from casadi_shock.problem.units import seconds

#: The scalar results of a solve, as every result table and derivative names them.
RESULTS = ("filling_time", "max_force", "time_of_max_force", "final_velocity", "opening_shock_factor")
#: Samples per phase for the histories (the drag-only phase is short and smooth).
HISTORY_SAMPLES = (40, 200)

#: Columns of :class:`History`, in CSV order, with their units by unit system.
HISTORY_UNITS = {
    "time": ("s", "s"),
    "T": ("-", "-"),
    "force": ("lbf", "N"),
    "velocity": ("ft/s", "m/s"),
    "angle": ("deg", "deg"),
    "included_mass": ("slug", "kg"),
    "apparent_mass": ("slug", "kg"),
    "volume": ("ft^3", "m^3"),
    "inlet_diameter": ("ft", "m"),
    "filled_share": ("-", "-"),
    "stage": ("-", "-"),
}


@dataclass(frozen=True)
class History:
    """The opening on a dense grid of dimensionless time.

    T_0 appears twice: once as the end of the drag-only phase and once as the start of the
    inflation, so that the force's jump at T_0 shows. Before T_0 the canopy only drags: the
    included and apparent masses, volume and inlet diameter are zero there. ``filled_share`` is
    Q(T), the share of V_max - V(T_0) brought in by the inflow (Eq 27 says Q(1) = 1).
    """

    time: np.ndarray
    T: np.ndarray
    force: np.ndarray
    velocity: np.ndarray
    angle: np.ndarray
    included_mass: np.ndarray
    apparent_mass: np.ndarray
    volume: np.ndarray
    inlet_diameter: np.ndarray
    filled_share: np.ndarray
    #: A reefed opening's stage of every sample (1, 2, ... in the order of ``Solution.stages``);
    #: None for an unreefed one. Its T is then the stage's own, its inlet diameter the skirt's.
    stage: np.ndarray | None = None

    def columns(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name) for name in HISTORY_UNITS if getattr(self, name) is not None}


@dataclass(frozen=True)
class Trajectory:
    """What the histories are computed from: the discretisation, the case's parameter vector
    (polynomials of ``n_coefficients`` terms) and the solution's decision vector."""

    collocation: Collocation
    n_coefficients: int
    p: np.ndarray
    w: np.ndarray

    def history(self, T: np.ndarray | None = None) -> History:
        """The histories on the default grid (T None) or at the given dimensionless times."""
        tr = transcription(self.collocation, self.n_coefficients, tethered_of(self.p))
        filling_time = float(self.w[0])
        if T is None:
            phases = sample(tr, self.w, self.p, history_samples(self.collocation))
            states = [phase["x"] for phase in phases]
            T = np.concatenate([phase["T"] for phase in phases])
            x = np.concatenate([states[0], states[1][:2]], axis=1)
            outputs = np.concatenate([phase["outputs"] for phase in phases], axis=1)
            share = np.concatenate([np.zeros(states[0].shape[1]), states[1][2]])
        else:
            found = evaluate(tr, self.w, self.p, T)
            x, outputs, share = found["x"], found["outputs"], found["filled_share"]
        return History(
            time=filling_time * T,
            T=T,
            velocity=x[0],
            angle=np.degrees(x[1]),
            filled_share=share,
            **dict(zip(OUTPUTS, outputs)),
        )


def history_samples(collocation: Collocation) -> tuple[int, int]:
    """Samples per interval, by phase, of the histories' grid."""
    return tuple(max(4, math.ceil(total / n)) for total, n in zip(HISTORY_SAMPLES, collocation.intervals))


@dataclass(frozen=True)
class Stage:
    """One stage of a reefed opening: an inflation (with its own fill time) or a hold.

    Attributes
    ----------
    name
        "reefed 1", "hold 1", ..., "disreef".
    kind
        "inflation" or "hold".
    start, end
        Its times, s after snatch.
    filling_time
        The inflation's t_f (its continuity equation's), s; None for a hold.
    max_force, time_of_max_force
        The force's maximum over the stage (its ends' own values included) and when, s after snatch.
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
        |v(1) re-integrated - v(1) by collocation| / v_s.
    verified_by
        The integrator that decided the check: "DOP853" (the explicit march in fixed steps) or
        "CVODES" (where the march's error bound left it undecided); see
        :mod:`casadi_shock.solver.verification`.
    max_force_error
        |F_max re-integrated - F_max| / F_max: Eq 28 on the re-integrated state at the time of F_max.
    time_of_max_force_error
        How far the re-integrated force's maximum lies from the time of F_max, a share of t_f.
    mesh
        The discretisation the solution was found and verified on.
    refinements
        How many times that mesh was refined from the one asked for, each time because the
        coarser one failed verification.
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
        t_f, s; for a reefed opening, the time from snatch to full inflation (the end of its last
        stage; each stage's own fill time is in ``stages``).
    max_force, time_of_max_force
        F_max (Eq 28) and when it occurs, s after snatch (over every stage of a reefed opening).
    final_velocity
        v at T = 1 (at full inflation).
    opening_shock_factor
        X = F_max / (0.5 rho v_s^2 C_Dp S_pmax); None when the steady drag is zero.
    units
        "imperial" or "SI".
    solver
        Status, iterations and verification.
    history
        The dense histories (computed on first access).
    name
        The problem's name.
    measured_max_force, measured_filling_time
        The problem's measured values, where it has them.
    stages
        A reefed opening's stages in time order (empty for an unreefed one).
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
    def stage_of_max_force(self) -> int | None:
        """Which of ``stages`` holds F_max (None for an unreefed opening)."""
        if not self.stages:
            return None
        return max(range(len(self.stages)), key=lambda i: self.stages[i].max_force)

    @functools.cached_property
    def history(self) -> History:
        """The dense histories, evaluated on the collocation polynomials at first use."""
        return self._trajectory.history()

    def history_at(self, T: np.ndarray) -> History:
        """The histories at given dimensionless times T in [0, 1] (T_0 is taken after the jump)."""
        if self.stages:
            raise ProblemError(
                "a reefed opening's histories are on its own grid (history); T is each stage's own"
            )
        T = np.asarray(T, dtype=float)
        if T.ndim != 1 or np.any(~np.isfinite(T)) or np.any((T < 0) | (T > 1)):
            raise ProblemError("T must be a one-dimensional array of times in [0, 1]")
        return self._trajectory.history(T)

    def summary(self) -> dict:
        """The scalar results as a JSON-ready dict."""
        out = {
            "name": self.name,
            "filling_time": self.filling_time,
            "max_force": self.max_force,
            "time_of_max_force": self.time_of_max_force,
            "final_velocity": self.final_velocity,
            "opening_shock_factor": self.opening_shock_factor,
            "units": self.units,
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
        return out

    def describe(self) -> str:
        """A short human summary."""
        force, _ = _unit_pair("force", self.units)
        speed, _ = _unit_pair("velocity", self.units)
        lines = [self.name] if self.name else []
        if self.stages:
            lines += self._describe_stages(force)
        if self.stages:
            first = f"opening time        t     = {seconds(self.filling_time)} s (snatch to full inflation)"
            where = f" ({self.stages[self.stage_of_max_force].name})"
        else:
            first = f"filling time        t_f   = {seconds(self.filling_time)} s"
            where = f" (T = {self.time_of_max_force / self.filling_time:.4f})"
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

    def write_csv(self, path: str | Path) -> None:
        """Write the histories, one row per time, units in the header."""
        columns = self.history.columns()
        header = [f"{name} [{_unit_pair(name, self.units)[0]}]" for name in columns]
        with open(path, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(header)
            for row in zip(*columns.values()):
                writer.writerow([repr(float(value)) for value in row])


def _unit_pair(column: str, units: str) -> tuple[str, str]:
    imperial, si = HISTORY_UNITS[column]
    return (imperial, si) if units == "imperial" else (si, imperial)


def shock_factor(params: Parameters, max_force: float) -> float | None:
    """The opening-shock factor X of a peak force; None where it is undefined (no steady drag)."""
    if not equations.steady_drag_area(params):
        return None
    factor = float(equations.opening_shock_factor(params, max_force))
    return factor if math.isfinite(factor) else None
