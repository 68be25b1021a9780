"""What a staged solve returns: the Solution with its stages, and the histories of a reefed
opening."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from casadi_shock.numerics.transcription import Transcription
from casadi_shock.physics.parameters import Parameters
from casadi_shock.physics.phases import OUTPUTS
from casadi_shock.solver.history import History
from casadi_shock.solver.solution import Solution, SolverReport, Stage, shock_factor
from casadi_shock.solver.staged import StagedCollocated, _interval_states, result_stages

#: Samples per interval of a staged opening's histories.
HISTORY_PER_INTERVAL = 12


@dataclass(frozen=True)
class StagedTrajectory:
    """What a reefed opening's histories are computed from."""

    transcription: Transcription
    p: np.ndarray
    w: np.ndarray

    def history(self) -> History:
        """Every segment sampled on its intervals' polynomials, the boundaries twice (each
        side's value) so that the force's jumps at T_0, at each stage's end and at each cut show."""
        tr, w, p = self.transcription, self.w, self.p
        timing = np.asarray(tr.timing(w, p))
        number = {index: i + 1 for i, (_, _, indices) in enumerate(result_stages(tr)) for index in indices}
        columns: dict[str, list] = {name: [] for name in ("time", "T", "x", "outputs", "share", "stage")}
        for index, (segment, layout) in enumerate(zip(tr.segments, tr.layouts)):
            function = tr.interval_function(index)
            T_start, T_end, scale, origin = timing[:, index]
            for k in range(layout.intervals):
                last = k == layout.intervals - 1
                s = np.linspace(0.0, 1.0, HISTORY_PER_INTERVAL + 1)[: None if last else -1]
                mapped = function.map(len(s))
                T, x, outputs, _, _ = (
                    np.asarray(v)
                    for v in mapped(s, _interval_states(tr, w, p, index, k), k, T_start, T_end, scale, p)
                )
                T = T.ravel()
                columns["T"].append(T)
                columns["time"].append(origin + scale * T)
                columns["x"].append(x[:2])
                columns["outputs"].append(outputs)
                share = (
                    x[2] if segment.fills else np.full(len(T), 0.0 if segment.kind == "drag_only" else 1.0)
                )
                columns["share"].append(share)
                columns["stage"].append(np.full(len(T), number[index]))
        x = np.concatenate(columns["x"], axis=1)
        outputs = np.concatenate(columns["outputs"], axis=1)
        return History(
            time=np.concatenate(columns["time"]),
            T=np.concatenate(columns["T"]),
            velocity=x[0],
            angle=np.degrees(x[1]),
            filled_share=np.concatenate(columns["share"]),
            stage=np.concatenate(columns["stage"]),
            **dict(zip(OUTPUTS, outputs)),
        )


def staged_solution(found: StagedCollocated, params: Parameters, units: str) -> Solution:
    """The Solution of a verified staged case."""
    peak = found.peak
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
        _trajectory=StagedTrajectory(found.transcription, found.p, found.w),
        stages=tuple(
            Stage(s.name, s.kind, s.start, s.end, s.filling_time, s.max_force, s.time_of_max_force)
            for s in found.stages
        ),
    )


def stage_key(stage) -> str:
    """A stage's name as the prefix of its results: "reefed_1", "hold_1", "disreef"."""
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
