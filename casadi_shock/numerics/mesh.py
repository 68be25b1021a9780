"""The discretisation a user chooses (:class:`Collocation`) and where each phase's states lie in
the decision vector (:class:`PhaseLayout`)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from casadi_shock.errors import ProblemError
from casadi_shock.physics.phases import Phase

SCHEMES = ("legendre", "radau")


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

    def __post_init__(self) -> None:
        for name in ("drag_only_intervals", "inflation_intervals", "degree"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ProblemError(f"collocation {name} must be a positive integer, got {value!r}")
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
        return (
            f"{self.drag_only_intervals} + {self.inflation_intervals} intervals of degree {self.degree}"
            f" ({self.scheme})"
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
