"""The discretisation a user chooses (:class:`Collocation`) and where each phase's states lie in
the decision vector (:class:`PhaseLayout`)."""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from casadi_shock.errors import ProblemError
from casadi_shock.physics.phases import Phase
from casadi_shock.physics.stages import KINDS

SCHEMES = ("legendre", "radau")
#: The most intervals a phase takes: twice the refinement's default limit (128), already slow to build.
MOST_INTERVALS = 256
#: Each kind of segment and the :class:`Collocation` field of its intervals: drag-only, a reefed
#: stage's free and taut inflation and its hold, the last (unreefed or disreef) inflation, and the
#: open canopy after it.
KIND_FIELDS = dict(
    zip(
        KINDS,
        (
            "drag_only_intervals",
            "free_intervals",
            "taut_intervals",
            "hold_intervals",
            "inflation_intervals",
            "open_intervals",
        ),
    )
)

#: The largest ratio of the last drag-only interval's width to the first's.
MOST_GRADING = 1e9


@dataclass(frozen=True)
class Collocation:
    """A discretisation: intervals per segment of the opening, polynomial degree and
    collocation points.

    An unreefed opening has two segments, drag-only and inflation; a reefed opening's every stage
    adds three (free, taut, hold: :data:`KIND_FIELDS`), its last inflation ``inflation_intervals``;
    the open canopy's phase after full inflation takes ``open_intervals``.
    The docs' numerics page gives the default's accuracy.
    """

    drag_only_intervals: int = 2
    inflation_intervals: int = 12
    degree: int = 7
    scheme: str = "legendre"
    #: The last drag-only interval's width over the first's, growing geometrically (1: equal
    #: intervals); the smallest come first, where a light load loses its speed.
    drag_only_grading: float = 1.0
    #: Per phase, the intervals' edges as shares of its span (0 to 1), or None for the intervals
    #: above; a mesh refined by :meth:`split` has them.
    edges: tuple[tuple[float, ...] | None, tuple[float, ...] | None] = (None, None)
    #: A reefed stage's intervals before its skirt meets the line, after it, and in its hold.
    free_intervals: int = 6
    taut_intervals: int = 10
    hold_intervals: int = 4
    #: The open canopy's phase after the last inflation, its intervals growing geometrically
    #: from the first to the last by ``open_grading`` (1: equal), smallest where it starts.
    open_intervals: int = 8
    open_grading: float = 8.0

    def __post_init__(self) -> None:
        for name in (*KIND_FIELDS.values(), "degree"):
            value = getattr(self, name)
            if not isinstance(value, numbers.Integral) or isinstance(value, (bool, np.bool_)) or value < 1:
                raise ProblemError(f"collocation {name} must be a positive integer, got {value!r}")
            object.__setattr__(self, name, int(value))  # numpy's integers too, as a plain int
        for name in ("drag_only_grading", "open_grading"):
            grading = getattr(self, name)
            if (
                isinstance(grading, bool)
                or not isinstance(grading, (int, float))
                or not math.isfinite(grading)
                or not 1 <= grading <= MOST_GRADING
            ):
                raise ProblemError(
                    f"collocation {name} must be a number from 1 to {MOST_GRADING:g}, got {grading!r}"
                )
        if self.most_intervals > MOST_INTERVALS:
            raise ProblemError(
                f"collocation intervals must be at most {MOST_INTERVALS} a segment, got {self.most_intervals}"
                " (the default's 12 meet 1e-7; a mesh of 128 takes seconds to build)"
            )
        if self.degree > 9:
            raise ProblemError(f"collocation degree must be 9 or less, got {self.degree}")
        if self.scheme not in SCHEMES:
            raise ProblemError(f"collocation scheme must be one of {SCHEMES}, got {self.scheme!r}")
        self._check_edges()

    def _check_edges(self) -> None:
        if not isinstance(self.edges, tuple) or len(self.edges) != 2:
            raise ProblemError(f"collocation edges must be a pair (drag-only, inflation), got {self.edges!r}")
        for name, edges, intervals in zip(("drag-only", "inflation"), self.edges, self.intervals):
            if edges is None:
                continue
            values = np.asarray(edges, dtype=float) if isinstance(edges, tuple) else np.array([np.nan])
            if (
                len(values) != intervals + 1
                or not np.all(np.isfinite(values))
                or values[0] != 0
                or values[-1] != 1
                or np.any(np.diff(values) <= 0)
            ):
                raise ProblemError(
                    f"collocation {name} edges must be a tuple of {intervals + 1} increasing shares"
                    f" from 0 to 1, got {edges!r}"
                )
        if self.edges[0] is not None and self.drag_only_grading != 1:
            raise ProblemError("collocation: give the drag-only edges or its grading, not both")

    @property
    def intervals(self) -> tuple[int, int]:
        """Intervals of the drag-only and of the inflation phase."""
        return self.drag_only_intervals, self.inflation_intervals

    def intervals_of(self, kind: str) -> int:
        """The intervals of a segment of a kind (:data:`KIND_FIELDS`)."""
        return getattr(self, KIND_FIELDS[kind])

    @property
    def most_intervals(self) -> int:
        """The most intervals of any kind of segment."""
        return max(self.intervals_of(kind) for kind in KINDS)

    def refined_kinds(self, kinds: tuple[str, ...] = KINDS) -> Collocation:
        """Twice the intervals in the segments of the given kinds (every kind by default)."""
        return dataclasses.replace(self, **{KIND_FIELDS[kind]: 2 * self.intervals_of(kind) for kind in kinds})

    @property
    def equal(self) -> bool:
        """Are the report's two phases' intervals equal (no edges, no grading)?"""
        return self.edges == (None, None) and self.drag_only_grading == 1

    def phase_edges(self, phase: int) -> tuple[float, ...] | None:
        """A phase's edges as shares of its span; None for equal intervals."""
        if self.edges[phase] is not None:
            return self.edges[phase]
        if phase == 0:
            return _graded(self.drag_only_intervals, self.drag_only_grading)
        return None

    def open_edges(self) -> tuple[float, ...] | None:
        """The open phase's edges as shares of its span; None for equal intervals."""
        return _graded(self.open_intervals, self.open_grading)

    def refined(self) -> Collocation:
        """Twice the intervals in both phases (with edges: every interval split in two)."""
        if self.edges != (None, None):
            return self.split(tuple(np.ones(n, bool) for n in self.intervals))
        return dataclasses.replace(
            self,
            drag_only_intervals=2 * self.drag_only_intervals,
            inflation_intervals=2 * self.inflation_intervals,
        )

    def split(self, marked: tuple[np.ndarray, np.ndarray]) -> Collocation:
        """The mesh with each marked interval (per phase, a boolean per interval) split in two."""
        edges = []
        for phase, marks in enumerate(marked):
            current = self.phase_edges(phase)
            n = self.intervals[phase]
            old = np.linspace(0.0, 1.0, n + 1) if current is None else np.asarray(current)
            middles = (old[:-1] + old[1:])[np.asarray(marks, bool)] / 2
            edges.append(
                tuple(float(e) for e in np.sort(np.concatenate([old, middles]))) if middles.size else current
            )
        return dataclasses.replace(
            self,
            drag_only_intervals=len(edges[0]) - 1 if edges[0] else self.drag_only_intervals,
            inflation_intervals=len(edges[1]) - 1 if edges[1] else self.inflation_intervals,
            drag_only_grading=1.0 if edges[0] else self.drag_only_grading,
            edges=(edges[0], edges[1]),
        )

    def describe(self, reefed: bool = False, after: bool = False) -> str:
        """The mesh in words; ``reefed``: the intervals of every kind of segment of a reefed
        opening; ``after``: and of the open canopy's phase."""
        open_count, open_word = (f" + {self.open_intervals}", ", open") if after else ("", "")
        if reefed:
            counts = " + ".join(str(self.intervals_of(kind)) for kind in KINDS[:-1])
            kinds = "drag-only, free, taut, hold, disreef"
            return (
                f"{counts}{open_count} intervals ({kinds}{open_word}) of degree {self.degree} ({self.scheme})"
            )
        grading = self.drag_only_grading
        shape = f", the drag-only graded 1:{grading:.3g}" if grading != 1 else ""
        if self.edges != (None, None):
            shape = ", refined where its error was largest"
        words = f" (drag-only, inflation{open_word})" if after else ""
        return (
            f"{self.drag_only_intervals} + {self.inflation_intervals}{open_count} intervals{words} of"
            f" degree {self.degree} ({self.scheme}{shape})"
        )


def _graded(n: int, grading: float) -> tuple[float, ...] | None:
    """Edges of ``n`` intervals growing geometrically, the last ``grading`` times the first."""
    if n == 1 or grading == 1:
        return None
    r = grading ** (1 / (n - 1))
    return tuple([0.0, *(float((r**k - 1) / (r**n - 1)) for k in range(1, n)), 1.0])


#: The default discretisation, made once (it is frozen).
DEFAULT_COLLOCATION = Collocation()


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
    #: The intervals' edges as shares of the phase's span (None: equal intervals).
    edges: tuple[float, ...] | None = None

    def _edge(self, k: Any) -> Any:
        """The share of the span at which interval k starts (k an int, an array or a symbol)."""
        if isinstance(k, (ca.SX, ca.MX)):
            return ca.pw_lin(k, ca.DM(range(self.intervals + 1)), ca.DM(self.edges))
        if isinstance(k, (int, np.integer)):
            return float(self.edges[int(k)])
        return np.asarray(self.edges)[np.asarray(k, dtype=int)]

    def position(self, start: Any, end: Any, k: Any, s: Any) -> Any:
        """T at local position s of interval k of a phase spanning [start, end] (numbers or symbols)."""
        if self.edges is None:
            return start + (end - start) / self.intervals * (k + s)
        return start + (end - start) * (self._edge(k) + (self._edge(k + 1) - self._edge(k)) * s)

    def ruler(self, start: Any, end: Any) -> tuple[Callable[[Any, Any], Any], Callable[[Any], Any]]:
        """(k, s) -> T and k -> interval k's width over [start, end] (equal intervals: one shared width)."""
        if self.edges is None:
            h = (end - start) / self.intervals
            return (lambda k, s: start + h * (k + s)), (lambda k: h)
        return (lambda k, s: self.position(start, end, k, s)), (lambda k: self.step(start, end, k))

    def step(self, start: Any, end: Any, k: Any) -> Any:
        """The width in T of interval k of a phase spanning [start, end]."""
        if self.edges is None:
            return (end - start) / self.intervals
        return (end - start) * (self._edge(k + 1) - self._edge(k))

    def local(self, T: Any, start: Any, end: Any, k: Any) -> Any:
        """The local position s of T on interval k (outside [0, 1] for a T outside it)."""
        if self.edges is None:
            return (T - start) / ((end - start) / self.intervals) - k
        return (T - self.position(start, end, k, 0)) / self.step(start, end, k)

    def interval_of(self, share: np.ndarray) -> np.ndarray:
        """The interval each share of the phase's span (0 to 1) lies in."""
        if self.edges is None:
            position = np.floor(share * self.intervals)
        else:
            position = np.searchsorted(np.asarray(self.edges), share, side="right") - 1
        return np.clip(position, 0, self.intervals - 1).astype(float)

    @property
    def size(self) -> int:
        return (self.intervals * self.n_points + 1) * self.phase.n_states

    @property
    def final_index(self) -> int:
        """Where the phase's final state starts in w."""
        return self.offset + self.size - self.phase.n_states

    def nodes(self, w: np.ndarray) -> np.ndarray:
        """The scaled states at every interval's points, (intervals, points, states[, cases])."""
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
        """Interval k[i]'s scaled states as columns, one block of points per sample i; ``w`` one
        decision vector, or a column per case with ``case[i]`` sample i's column."""
        # (samples, points, states)
        nodes = self.nodes(w)[k] if case is None else self.nodes(w)[k, :, :, case]
        return nodes.transpose(2, 0, 1).reshape(self.phase.n_states, -1)
