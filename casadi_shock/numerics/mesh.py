"""The discretisation a user chooses (:class:`Collocation`) and where each phase's states lie in
the decision vector (:class:`PhaseLayout`)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from casadi_shock.errors import ProblemError
from casadi_shock.physics.phases import Phase

SCHEMES = ("legendre", "radau")
#: The largest ratio of the last drag-only interval's width to the first's.
MOST_GRADING = 1e9


@dataclass(frozen=True)
class Collocation:
    """A discretisation: intervals per phase, polynomial degree and collocation points.

    The default meets a relative 1e-7 on t_f and F_max against an independent integrator on
    every case of the report (``tests/test_accuracy.py``).
    """

    drag_only_intervals: int = 2
    inflation_intervals: int = 12
    degree: int = 7
    scheme: str = "legendre"
    #: The width of the last drag-only interval over the first's, the widths growing
    #: geometrically in between (1: equal intervals). A light load with a large drag area loses
    #: its speed in the first moments of the drag-only period, where a graded mesh puts its
    #: smallest intervals.
    drag_only_grading: float = 1.0

    def __post_init__(self) -> None:
        for name in ("drag_only_intervals", "inflation_intervals", "degree"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ProblemError(f"collocation {name} must be a positive integer, got {value!r}")
        grading = self.drag_only_grading
        if (
            isinstance(grading, bool)
            or not isinstance(grading, (int, float))
            or not math.isfinite(grading)
            or not 1 <= grading <= MOST_GRADING
        ):
            raise ProblemError(
                f"collocation drag_only_grading must be a number from 1 to {MOST_GRADING:g}, got {grading!r}"
            )
        if self.degree > 9:
            raise ProblemError(f"collocation degree must be 9 or less, got {self.degree}")
        if self.scheme not in SCHEMES:
            raise ProblemError(f"collocation scheme must be one of {SCHEMES}, got {self.scheme!r}")

    @property
    def intervals(self) -> tuple[int, int]:
        """Intervals of the drag-only and of the inflation phase."""
        return self.drag_only_intervals, self.inflation_intervals

    def refined(self) -> Collocation:
        """The same discretisation with twice the intervals in both phases."""
        return dataclasses.replace(
            self,
            drag_only_intervals=2 * self.drag_only_intervals,
            inflation_intervals=2 * self.inflation_intervals,
        )

    def describe(self) -> str:
        grading = self.drag_only_grading
        graded = f", the drag-only graded 1:{grading:.3g}" if grading != 1 else ""
        return (
            f"{self.drag_only_intervals} + {self.inflation_intervals} intervals of degree {self.degree}"
            f" ({self.scheme}{graded})"
        )


@dataclass(frozen=True)
class PhaseLayout:
    """Where one phase's scaled states lie in the decision vector.

    Each interval holds its start and its collocation points (``n_points`` columns of states);
    after the last interval comes the phase's final state.
    """

    phase: Phase
    intervals: int
    offset: int
    n_points: int
    #: The last interval's width over the first's (1: equal intervals; see Collocation).
    grading: float = 1.0

    @property
    def ratio(self) -> float:
        """The width of each interval over the one before it."""
        return self.grading ** (1 / (self.intervals - 1)) if self.intervals > 1 else 1.0

    def position(self, start: Any, end: Any, k: Any, s: Any) -> Any:
        """T at local position s of interval k of a phase spanning [start, end] (numbers,
        arrays or CasADi symbols)."""
        if self.grading == 1:
            return start + (end - start) / self.intervals * (k + s)
        r = self.ratio
        return start + (end - start) * (r**k * (1 + (r - 1) * s) - 1) / (r**self.intervals - 1)

    def step(self, start: Any, end: Any, k: Any) -> Any:
        """The width in T of interval k of a phase spanning [start, end]."""
        if self.grading == 1:
            return (end - start) / self.intervals
        r = self.ratio
        return (end - start) * r**k * (r - 1) / (r**self.intervals - 1)

    def local(self, T: Any, start: Any, end: Any, k: Any) -> Any:
        """The local position s of T on interval k (outside [0, 1] for a T outside it)."""
        if self.grading == 1:
            return (T - start) / ((end - start) / self.intervals) - k
        return (T - self.position(start, end, k, 0)) / self.step(start, end, k)

    def interval_of(self, share: np.ndarray) -> np.ndarray:
        """The interval each share of the phase's span (0 to 1) lies in."""
        if self.grading == 1:
            position = share * self.intervals
        else:
            r = self.ratio
            position = np.log1p(np.maximum(share, 0) * (r**self.intervals - 1)) / math.log(r)
        return np.clip(np.floor(position), 0, self.intervals - 1)

    @property
    def size(self) -> int:
        return (self.intervals * self.n_points + 1) * self.phase.n_states

    @property
    def final_index(self) -> int:
        """Where the phase's final state starts in w."""
        return self.offset + self.size - self.phase.n_states

    def nodes(self, w: np.ndarray) -> np.ndarray:
        """The scaled states at every interval's points, shape (intervals, points, states); for a
        matrix of decision vectors (one column per case), a last axis of cases."""
        nx = self.phase.n_states
        block = w[self.offset : self.offset + self.intervals * self.n_points * nx]
        return block.reshape(self.intervals, self.n_points, nx, *w.shape[1:])

    def final(self, w: np.ndarray) -> np.ndarray:
        """The scaled state at the end of the phase."""
        return w[self.final_index : self.final_index + self.phase.n_states]

    def block(self, k: int) -> slice:
        """Where interval ``k`` (its start and collocation points) lies in w."""
        width = self.n_points * self.phase.n_states
        return slice(self.offset + k * width, self.offset + (k + 1) * width)

    def columns(self, w: np.ndarray, k: np.ndarray, case: np.ndarray | None = None) -> np.ndarray:
        """Interval k[i]'s scaled states as columns, one block of points per sample i.

        ``w`` is one decision vector, or a matrix of them (one column per case) with ``case[i]``
        the column of sample i.
        """
        # (samples, points, states)
        nodes = self.nodes(w)[k] if case is None else self.nodes(w)[k, :, :, case]
        return nodes.transpose(2, 0, 1).reshape(self.phase.n_states, -1)
