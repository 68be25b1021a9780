"""A verified collocation solution: its stages, their force maxima and those maxima's checks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from casadi_shock.numerics.peaks import Peak
from casadi_shock.numerics.transcription import Transcription
from casadi_shock.physics.parameters import Parameters
from casadi_shock.solver.peak_check import PeakVerification
from casadi_shock.solver.verification import Verification


@dataclass(frozen=True)
class StagePeak:
    """A stage of the results (an unreefed opening's one inflation, a reefed one's inflation or
    hold), its force maximum and that maximum's check."""

    name: str
    kind: str  # "inflation", "hold" or "open"
    segments: tuple[int, ...]
    start: float
    end: float
    filling_time: float | None
    peak: Peak  # its T is the segment's own
    time_of_max_force: float
    held: bool  # at an end of its segment, where the maximiser cannot move
    check: PeakVerification

    @property
    def max_force(self) -> float:
        return self.peak.force

    @property
    def segment(self) -> int:
        return self.peak.phase

    @property
    def interval(self) -> int:
        return self.peak.interval

    @property
    def s(self) -> float:
        return self.peak.s


@dataclass(frozen=True)
class Collocated:
    """A verified collocation solution, with what results, histories and sensitivities need."""

    transcription: Transcription
    params: Parameters
    p: np.ndarray
    w: np.ndarray
    stats: dict
    check: Verification
    stages: tuple[StagePeak, ...]
    refinements: int = 0

    @property
    def peak_stage(self) -> StagePeak:
        """The stage whose force maximum is the opening's."""
        return max(self.stages, key=lambda stage: stage.max_force)

    @property
    def peak(self) -> Peak:
        return self.peak_stage.peak

    @property
    def full_inflation(self) -> float:
        """The end of the last inflation, s after snatch (the open phase, if any, follows)."""
        return [stage for stage in self.stages if stage.kind != "open"][-1].end

    @property
    def final_velocity(self) -> float:
        return float(self.transcription.final_velocity(self.w, self.p))


@dataclass(frozen=True)
class Failure:
    """What failed a solution's verification, and the segments of a force maximum that failed."""

    message: str
    segments: tuple[int, ...] = ()
