"""A solution's histories: the opening on a dense grid of dimensionless time, each column with
its unit, for printing, CSV, pandas and plots."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from casadi_shock import plotting
from casadi_shock.numerics.interpolation import evaluate, evaluate_times, sample
from casadi_shock.numerics.transcription import Transcription, chain_transcription
from casadi_shock.physics.phases import OUTPUTS
from casadi_shock.problem import units as unit_systems

#: Samples per phase for the histories (the drag-only phase is short and smooth).
HISTORY_SAMPLES = (40, 200)


@dataclass(frozen=True)
class History:
    """The opening on a dense grid of dimensionless time.

    T_0 appears twice (the drag-only phase's end, the inflation's start) so that the force's jump
    shows; before it the included and apparent masses, volume and inlet diameter are zero.
    ``filled_share`` is Q(T), the share of V_max - V(T_0) brought in (Eq 27: Q(1) = 1).
    :meth:`unit` gives each column's unit in ``units``.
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
    #: The problem's unit system, "imperial" or "SI".
    units: str = "imperial"

    def columns(self) -> dict[str, np.ndarray]:
        """The columns by name, in CSV order."""
        return {
            name: getattr(self, name)
            for name in unit_systems.HISTORY_QUANTITIES
            if getattr(self, name) is not None
        }

    def unit(self, column: str) -> str:
        """The unit of a column ("1" for a dimensionless one)."""
        return unit_systems.unit(unit_systems.HISTORY_QUANTITIES[column], self.units)

    def units_of_columns(self) -> dict[str, str]:
        """Every column's unit, by name."""
        return {name: self.unit(name) for name in self.columns()}

    def __len__(self) -> int:
        return len(self.time)

    def __repr__(self) -> str:
        columns = ", ".join(f"{name} [{unit}]" for name, unit in self.units_of_columns().items())
        span = f"t {self.time[0]:.4g} to {self.time[-1]:.4g} s" if len(self) else "empty"
        return f"<History: {len(self)} samples, {span}; {columns}>"

    def _repr_html_(self) -> str:
        rows = [("samples", str(len(self)))]
        rows += [
            (f"{name} [{unit}]", f"{getattr(self, name).min():.5g} to {getattr(self, name).max():.5g}")
            for name, unit in self.units_of_columns().items()
        ]
        return plotting.html_table("History", rows)

    def to_pandas(self):
        """The histories as a pandas DataFrame, one column per history, the units in
        ``frame.attrs["units"]`` (pandas must be installed)."""
        return unit_systems.to_frame(self.columns(), self.units_of_columns())

    def write_csv(self, path) -> None:
        """Write the histories, one row per sample, each column's unit in the header."""
        unit_systems.write_table(path, self.columns(), self.units_of_columns())

    def plot(self, column: str = "force", ax=None, **style):
        """One history over time after snatch on ``ax`` (a new figure's where None); returns
        the Axes."""
        if column not in self.columns() or column == "time":
            raise ValueError(f"no history {column!r}: plot one of {', '.join(list(self.columns())[1:])}")
        ax = plotting.axes(ax)
        ax.plot(self.time, getattr(self, column), **style)
        ax.set_xlabel(plotting.label("time after snatch", "s"))
        ax.set_ylabel(plotting.label(column.replace("_", " "), self.unit(column)))
        ax.grid(alpha=0.3)
        return ax


class Trajectory:
    """What the histories are computed from: the transcription (not pickled: a copy builds it
    again from structure and mesh), the parameter vector and the decision vector."""

    def __init__(self, transcription: Transcription, p: np.ndarray, w: np.ndarray) -> None:
        self.structure, self.collocation = transcription.structure, transcription.collocation
        self.p, self.w = p, w
        self._transcription: Transcription | None = transcription

    @property
    def transcription(self) -> Transcription:
        if getattr(self, "_transcription", None) is None:
            self._transcription = chain_transcription(self.structure, self.collocation)
        return self._transcription

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_transcription": None}

    def history(self, T: np.ndarray | None = None) -> History:
        """The histories on the default grid (T None), or at an unreefed opening's dimensionless
        times T; the default grid holds each boundary twice, so that the force's jumps show."""
        tr = self.transcription
        if T is not None:
            found = evaluate(tr, self.w, self.p, T)
            x, outputs, share = found["x"], found["outputs"], found["filled_share"]
            time, stage = float(self.w[0]) * np.asarray(T, dtype=float), None
        else:
            segments = sample(tr, self.w, self.p, history_samples(tr))
            timing = tr.timing_at(self.w, self.p)
            for index, seg in enumerate(segments):  # a segment ends where the next begins, exactly
                seg["T"][-1] = timing[1, index]
            T = np.concatenate([segment["T"] for segment in segments])
            time = np.concatenate(
                [timing[3, i] + timing[2, i] * part["T"] for i, part in enumerate(segments)]
            )
            x = np.concatenate([segment["x"][:2] for segment in segments], axis=1)
            outputs = np.concatenate([segment["outputs"] for segment in segments], axis=1)
            share = np.concatenate([_filled_share(kind, part) for kind, part in zip(tr.segments, segments)])
            number = _stage_numbers(tr)
            stage = None
            if number is not None:
                stage = np.concatenate(
                    [np.full(len(part["T"]), number[i]) for i, part in enumerate(segments)]
                )
        return _history(time, T, x, outputs, share, stage)

    def history_at_times(self, time: np.ndarray) -> History:
        """The histories at real times (s after snatch) of any opening."""
        tr = self.transcription
        found = evaluate_times(tr, self.w, self.p, time)
        x, outputs, at = found["x"], found["outputs"], found["segment"]
        share = np.zeros(len(at))
        for index in np.unique(at).tolist():
            inside = at == index
            part = {"T": found["T"][inside], "x": x[:, inside]}
            share[inside] = _filled_share(tr.segments[index], part)
        number = _stage_numbers(tr)
        stage = None if number is None else np.array([number[i] for i in at.tolist()])
        return _history(np.asarray(time, dtype=float), found["T"], x, outputs, share, stage)


def _stage_numbers(tr: Transcription) -> dict[int, int] | None:
    """Each segment's stage, 1, 2, ... in the order of ``Solution.stages`` (None: unreefed)."""
    if not tr.chained:
        return None
    return {i: n + 1 for n, (_, _, indices) in enumerate(tr.result_stages()) for i in indices}


def _history(time, T, x, outputs, share, stage) -> History:
    """A History of the states x (v, theta, ...) and the outputs' rows at the samples."""
    return History(
        time=time,
        T=T,
        velocity=x[0],
        angle=np.degrees(x[1]),
        filled_share=share,
        stage=stage,
        **dict(zip(OUTPUTS, outputs)),
    )


def _filled_share(segment, part: dict) -> np.ndarray:
    """Q along a segment: its state where it fills, 0 before any inflation, 1 in a hold."""
    if segment.fills:
        return part["x"][2]
    return np.full(len(part["T"]), 0.0 if segment.kind == "drag_only" else 1.0)


#: Samples per interval of a reefed opening's histories.
REEFED_PER_INTERVAL = 12


def history_samples(tr) -> tuple[int, ...]:
    """Samples per interval, by segment, of the histories' grid."""
    if tr.chained:
        return (REEFED_PER_INTERVAL,) * len(tr.layouts)
    intervals = (layout.intervals for layout in tr.layouts)
    return tuple(max(4, math.ceil(total / n)) for total, n in zip(HISTORY_SAMPLES, intervals))
