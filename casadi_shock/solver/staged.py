"""A reefed opening, from a problem to a verified solution: every stage's fill time from IPOPT.

The guess marches the stages one after the other with CVODES, each stage's t_f found to a few
digits by secant steps on its continuity equation; IPOPT then solves the whole chain at once
(:mod:`casadi_shock.numerics.transcription`). The solution is verified as an unreefed one is: every
segment is integrated again by CVODES at the solution's fill times, and each stage's continuity
residual, the velocity at every boundary and each stage's force maximum and its time are
checked. A mesh that fails is refined (twice the intervals in the segments whose error is
largest) as the options' refinement allows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from casadi_shock.errors import ProblemError, SolverError
from casadi_shock.numerics.collocation import speed_scale_of
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.numerics.peaks import held, locate_peak
from casadi_shock.numerics.transcription import Transcription, chain_transcription
from casadi_shock.physics.parameters import SCALARS, Parameters
from casadi_shock.physics.stages import KINDS, Structure
from casadi_shock.solver.history import Trajectory
from casadi_shock.solver.ipopt import ipopt_solver
from casadi_shock.solver.options import SolveOptions, solve_options
from casadi_shock.solver.peak_check import segment_peak_check
from casadi_shock.solver.solution import Solution, SolverReport, Stage, shock_factor
from casadi_shock.solver.staged_guess import staged_guess
from casadi_shock.solver.verification import march_segment


@dataclass(frozen=True)
class StagePeak:
    """A stage of the results (an inflation stage or a hold) and its force maximum."""

    name: str
    kind: str  # "inflation" or "hold"
    segments: tuple[int, ...]
    start: float
    end: float
    filling_time: float | None
    max_force: float
    time_of_max_force: float
    # where: segment, interval, local s; held at a segment's end
    segment: int
    interval: int
    s: float
    held: bool
    force_error: float = 0.0
    time_error: float = 0.0


@dataclass(frozen=True)
class StagedCollocated:
    """A verified staged solution with what results, histories and sensitivities need."""

    transcription: Transcription
    p: np.ndarray
    w: np.ndarray
    stats: dict
    stages: tuple[StagePeak, ...]
    continuity_residuals: tuple[float, ...]
    velocity_error: float
    refinements: int = 0

    @property
    def timing(self) -> np.ndarray:
        return np.asarray(self.transcription.timing(self.w, self.p))

    @property
    def final_velocity(self) -> float:
        tr = self.transcription
        return float(tr.layouts[-1].final(self.w)[0] * speed_scale_of(self.p))

    @property
    def peak(self) -> StagePeak:
        """The stage whose force maximum is the opening's."""
        return max(self.stages, key=lambda stage: stage.max_force)


def collocate_staged(
    structure: Structure, p: np.ndarray, mesh: Collocation | None = None, options: SolveOptions | None = None
) -> StagedCollocated:
    """Solve and verify a staged case (its staged parameter vector ``p``)."""
    mesh = mesh or Collocation()
    options = solve_options(options)
    limits = options.refinement
    tried = []
    fill = None
    for refinements in range(limits.refinements + 1):
        tr = chain_transcription(structure, mesh)
        start, fill = staged_guess(tr, p, fill)
        solver = ipopt_solver(tr, options.ipopt)
        result = solver(x0=start, p=p, lbg=0, ubg=0)
        stats = solver.stats()
        w = np.asarray(result["x"]).ravel()
        if stats["success"] and np.all(np.isfinite(w)):
            _check_cutters(tr, w, p)
            found = _verified(tr, p, w, stats, refinements, options.tolerance)
            if not isinstance(found, str):
                return found
            tried.append(f"{mesh.describe(reefed=True)}: failed verification: {found}")
            fill = w[: tr.n_stages]
            mesh = mesh.refined_kinds(_worst_kinds(tr, p, w))
        else:
            tried.append(f"{mesh.describe(reefed=True)}: IPOPT stopped with {stats['return_status']}")
            mesh = mesh.refined_kinds()
        if mesh.most_intervals > limits.most_intervals:
            break  # a mesh this fine takes long to build, and has not helped a coarser one
    raise SolverError(f"IPOPT did not find verified fill times on any mesh tried ({'; '.join(tried)})")


def _worst_kinds(tr: Transcription, p: np.ndarray, w: np.ndarray) -> tuple[str, ...]:
    """The kinds of segment to refine: those whose own error (each segment integrated from its
    collocated start, its end compared with the collocated end) is at least a tenth of the
    largest."""
    timing = np.asarray(tr.timing(w, p))
    speed = speed_scale_of(p)  # the states' scale
    errors: dict[str, float] = {}
    for index, (segment, layout) in enumerate(zip(tr.segments, tr.layouts)):
        start = np.asarray(layout.nodes(w)[0, 0], dtype=float).copy()
        end = np.asarray(layout.final(w), dtype=float).copy()
        start[0] *= speed
        end[0] *= speed
        try:
            found = march_segment(segment, start, timing[:3, index], p).ravel()
        except SolverError:
            return KINDS
        scale = np.array([speed, 1.0, 1.0])[: segment.n_states]
        errors[segment.kind] = max(errors.get(segment.kind, 0.0), float(np.max(np.abs(found - end) / scale)))
    worst = max(errors.values())
    if not np.isfinite(worst) or worst == 0:
        return KINDS
    return tuple(kind for kind, error in errors.items() if error >= 0.1 * worst)


def _check_cutters(tr: Transcription, w: np.ndarray, p: np.ndarray) -> None:
    timing = np.asarray(tr.timing(w, p))
    for index, segment in enumerate(tr.segments):
        if segment.kind == "hold" and timing[2, index] < 0:
            end = timing[3, index]
            line = segment.stage + 1
            raise ProblemError(
                f"reefing.{line}.cutter_time: the cutters fire at {end + timing[2, index]:.4g} s,"
                f" before the reefed inflation ends at {end:.4g} s"
            )


# --- verification and peaks -------------------------------------------------------------


def _verified(tr, p, w, stats, refinements, tolerance) -> StagedCollocated | str:
    """The verified solution, or what failed its verification."""
    timing = np.asarray(tr.timing(w, p))
    speed = speed_scale_of(p)  # the states' scale
    state = np.array([p[SCALARS.index("velocity")], p[SCALARS.index("angle")]])
    starts, residuals, worst_v = [], [], 0.0
    for index, (segment, layout) in enumerate(zip(tr.segments, tr.layouts)):
        if segment.fills:
            state = np.array([state[0], state[1], state[2] if segment.kind == "taut" else 0.0])
        state = state[: segment.n_states]
        starts.append(state)
        try:
            end = march_segment(segment, state, timing[:3, index], p).ravel()
        except SolverError as error:
            raise SolverError(f"verification: {error}") from None
        collocated = np.asarray(layout.final(w), dtype=float).copy()
        collocated[0] *= speed
        worst_v = max(worst_v, abs(end[0] - collocated[0]) / speed)
        if segment.kind in ("taut", "inflation"):
            residuals.append(float(end[2] - 1))
        state = end
    if (
        not np.all(np.isfinite(residuals))
        or max(abs(r) for r in residuals) > tolerance
        or worst_v > tolerance
    ):
        listed = ", ".join(f"{r:.2e}" for r in residuals)
        return f"continuity residuals {listed}, velocity mismatch {worst_v:.2e}"
    stages = []
    for name, kind, indices in tr.result_stages():
        peak = locate_peak(tr, w, p, indices, end_tie=tolerance)
        index, k, s, T, F = peak.phase, peak.interval, peak.s, peak.T, peak.force
        at_end = held(tr, index, k, s)
        bounds = [timing[0, index], T, timing[2, index]]
        check = segment_peak_check(tr.segments[index], starts[index], bounds, p, F, at_end, tolerance)
        error, time_error = check.force_error, check.time_error
        if error > tolerance or time_error > tolerance:
            return f"{name}: force maximum off by {error:.2e}, its time by {time_error:.2e}"
        first, last = indices[0], indices[-1]
        start = timing[3, first] + timing[2, first] * timing[0, first]
        end = timing[3, last] + timing[2, last] * timing[1, last]
        fill = float(w[tr.segments[first].stage]) if kind == "inflation" else None
        stages.append(
            StagePeak(
                name=name,
                kind=kind,
                segments=indices,
                start=float(start),
                end=float(end),
                filling_time=fill,
                max_force=float(F),
                time_of_max_force=float(timing[3, index] + timing[2, index] * T),
                segment=index,
                interval=k,
                s=s,
                held=at_end,
                force_error=error,
                time_error=time_error,
            )
        )
    return StagedCollocated(tr, p, w, stats, tuple(stages), tuple(residuals), worst_v, refinements)


def staged_solution(found: StagedCollocated, params: Parameters, units: str) -> Solution:
    """The Solution of a verified staged case."""
    peak, tr = found.peak, found.transcription
    return Solution(
        filling_time=found.stages[-1].end,
        max_force=peak.max_force,
        time_of_max_force=peak.time_of_max_force,
        final_velocity=found.final_velocity,
        opening_shock_factor=shock_factor(params, peak.max_force),
        units=units,
        solver=SolverReport(
            status=found.stats["return_status"],
            iterations=int(found.stats["iter_count"]),
            continuity_residual=max(found.continuity_residuals, key=abs),
            velocity_error=found.velocity_error,
            verified_by="CVODES",
            max_force_error=peak.force_error,
            time_of_max_force_error=peak.time_error,
            mesh=found.transcription.collocation.describe(reefed=True),
            refinements=found.refinements,
        ),
        _trajectory=Trajectory(tr.structure, tr.collocation, found.p, found.w),
        stages=tuple(
            Stage(s.name, s.kind, s.start, s.end, s.filling_time, s.max_force, s.time_of_max_force)
            for s in found.stages
        ),
    )
