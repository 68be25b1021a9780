"""Measured data files, as CSV: a force trace (time, force) and area points (T, S_p/S_o), both
read by :func:`read_columns`."""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from casadi_shock.errors import ProblemError

#: The fewest samples a trace has (and a window or an origin keeps).
FEWEST_SAMPLES = 10
#: The range of a trace's peak force: its square, and that of its inverse, are floats.
SMALLEST_PEAK, LARGEST_PEAK = 1e-100, 1e100


@dataclass(frozen=True)
class Trace:
    """A measured force trace: time in seconds from snatch, force in the problem's unit."""

    time: np.ndarray
    force: np.ndarray

    def __repr__(self) -> str:
        return (
            f"<Trace: {len(self.time)} samples, t {self.time[0]:.4g} to {self.time[-1]:.4g} s,"
            f" peak force {float(np.max(self.force)):.6g}>"
        )

    def __post_init__(self) -> None:
        time = np.asarray(self.time, dtype=float)
        force = np.asarray(self.force, dtype=float)
        if time.ndim != 1 or time.shape != force.shape or len(time) < FEWEST_SAMPLES:
            raise ProblemError(
                f"trace: time and force must be two columns of the same length, {FEWEST_SAMPLES} rows or more"
            )
        if not (np.all(np.isfinite(time)) and np.all(np.isfinite(force))):
            raise ProblemError("trace: time and force must be finite numbers")
        if time[0] < 0 or np.any(np.diff(time) <= 0):
            raise ProblemError("trace: time must start at or after 0 and increase")
        peak = float(np.max(force))
        if not peak > 0 or peak < -float(np.min(force)):
            raise ProblemError(
                "trace: the force must rise to a positive peak (a load's tension; is the sign flipped?)"
                if np.any(force)
                else "trace: the force is 0 everywhere"
            )
        if not SMALLEST_PEAK <= peak <= LARGEST_PEAK:  # a fit's weights take its square's inverse
            raise ProblemError(
                f"trace: its peak force {peak:.3g} is beyond what double precision resolves in a fit"
                f" (from {SMALLEST_PEAK:g} to {LARGEST_PEAK:g}); is the unit of force right?"
            )
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "force", force)


def read_trace(
    path: str | Path,
    time: str = "time",
    force: str = "force",
    *,
    acceleration: str | None = None,
    weight: float | None = None,
    origin: str | float | None = None,
    window: tuple[float, float] | None = None,
) -> Trace:
    """A trace from a CSV file whose header names its columns, as a load cell or an
    accelerometer gives it.

    Parameters
    ----------
    time, force
        The names of the time (s) and force (the problem's unit) columns.
    acceleration, weight
        Instead of a force: the column of the load's deceleration in g, and the load's weight
        (lbf or N) that turns it into the force.
    origin
        Where t = 0 (snatch) lies on the file's clock: None (the file's 0), a time in seconds,
        or "snatch": found where the force first rises clear of its level before it, that level
        then taken off (docs/how-to/fit-area.md).
    window
        (start, end) on the file's clock: the samples kept.
    """
    column = force if acceleration is None else acceleration
    t, values = read_columns(path, "the trace", (time, column), named=True)
    try:
        if acceleration is not None:
            if weight is None or not weight > 0:
                raise ProblemError("an acceleration in g needs the load's weight to be a force")
            values = values * weight
        t, values = _shaped(t, values, origin, window)
        return Trace(t, values)
    except ProblemError as error:
        raise ProblemError(f"{path}: {error}") from None


#: The snatch instant: the force first exceeds the level before it by SNATCH_NOISES noise deviations
#: and SNATCH_SHARE of its rise. Level (median) and noise (MAD, about the level or of the steps,
#: whichever is larger) are those of the first SNATCH_QUIET samples, then of all samples before the
#: instant found, until it stays put; those samples must be level (no step, no drift).
SNATCH_NOISES = 6.0
SNATCH_SHARE = 0.02
SNATCH_QUIET = 10


def _shaped(time: np.ndarray, force: np.ndarray, origin, window) -> tuple[np.ndarray, np.ndarray]:
    """The samples of a window, with time from the origin."""
    if window is not None:
        start, end = window
        if not start < end:
            raise ProblemError(f"trace: the window must run from an earlier to a later time, got {window}")
        kept = (time >= start) & (time <= end)
        _enough(kept, f"the window {start:g} to {end:g} s", time)
        time, force = time[kept], force[kept]
    if origin is None:
        return time, force
    if origin == "snatch":
        start, offset = snatch_instant(time, force)
        force = force - offset
    elif isinstance(origin, (int, float)) and not isinstance(origin, bool) and np.isfinite(origin):
        start = float(origin)
    else:
        raise ProblemError(f"trace: the origin must be a time in s or 'snatch', got {origin!r}")
    kept = time >= start
    _enough(kept, f"the origin {start:g} s", time)
    return time[kept] - start, force[kept]


def _enough(kept: np.ndarray, what: str, time: np.ndarray) -> None:
    """ProblemError where ``what`` keeps fewer than FEWEST_SAMPLES of the samples."""
    if np.count_nonzero(kept) < FEWEST_SAMPLES:
        span = f"{time[0]:g} to {time[-1]:g} s" if time.size else "no samples"
        raise ProblemError(
            f"trace: {what} keeps {np.count_nonzero(kept)} samples (the file's clock runs {span})"
        )


def snatch_instant(time: np.ndarray, force: np.ndarray) -> tuple[float, float]:
    """The snatch instant of a trace (see :func:`read_trace`) and the force's level before it."""
    if len(time) < 40:
        raise ProblemError("trace: finding the snatch instant needs 40 samples or more")
    before = SNATCH_QUIET
    for _ in range(20):
        quiet = force[:before]
        level = float(np.median(quiet))
        steps = _deviation(np.diff(quiet)) / np.sqrt(2)  # from sample to sample: no drift in it
        noise = max(_deviation(quiet), steps)  # filtered noise has small steps
        rise = float(np.max(force)) - level
        gap = max(SNATCH_NOISES * noise, SNATCH_SHARE * rise)
        above = np.flatnonzero(force > level + gap)
        if not rise > 0 or above.size == 0 or above[0] == 0:
            raise ProblemError("trace: no snatch found (the force never rises above its starting level)")
        if above[0] < SNATCH_QUIET:
            raise ProblemError(
                f"trace: finding the snatch instant needs {SNATCH_QUIET} samples or more before it"
                f" (the force rises from sample {above[0] + 1})"
            )
        if above[0] == before:
            break
        before = int(above[0])
    quarter = max(2, before // 4)
    drift = abs(float(np.median(quiet[-quarter:])) - float(np.median(quiet[:quarter])))
    low = np.count_nonzero(quiet < level - gap)  # a dropout or two is not a step
    if low > max(2, 0.05 * len(quiet)) or drift > max(SNATCH_NOISES * steps, gap / 4):
        raise ProblemError(
            f"trace: the force is not level over the {before} samples before the snatch found at"
            f" {time[before]:g} s (a step or a drift), so its level cannot be taken off; give a quiet"
            " part before snatch, or the origin as a time"
        )
    return float(time[before]), level


def _deviation(values: np.ndarray) -> float:
    """The standard deviation of normal noise from the median absolute deviation (robust)."""
    return 1.4826 * float(np.median(np.abs(values - np.median(values))))


def read_area_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Measured points (T, S_p/S_o) from a two-column CSV file; a header line is skipped."""
    T, area = read_columns(path, "the area file", ("T", "S_p/S_o"), named=False)
    if not (np.all(np.isfinite(T)) and np.all(np.isfinite(area))):
        raise ProblemError(f"{path}: the points must be finite numbers")
    if len(T) < 2 or np.any(T < 0) or np.any(T > 1) or np.any(np.diff(T) <= 0):
        raise ProblemError(f"{path}: T must increase through [0, 1] over at least two points")
    return T, area


def read_columns(path: str | Path, what: str, names: tuple[str, ...], named: bool) -> list[np.ndarray]:
    """The columns ``names`` of a CSV file of numbers (blank rows skipped), one array each.

    ``named``: the header must name the columns (others may stand beside them); otherwise the
    header is optional and the file has exactly these columns, in this order.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"{what}: expected the path of a CSV file, got {type(path).__name__}")
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as handle:  # a BOM is not a header's
            rows = [row for row in csv.reader(handle) if row and any(cell.strip() for cell in row)]
    except OSError as error:
        raise ProblemError(f"{path}: cannot read {what} ({error.strerror})") from None
    except UnicodeDecodeError as error:
        raise ProblemError(f"{path}: {what} is not UTF-8 text (byte {error.start})") from None
    except csv.Error as error:
        raise ProblemError(f"{path}: {what} is not CSV: {error}") from None
    listed = " and ".join(repr(name) for name in names)
    if named:
        header = [cell.strip() for cell in rows[0]] if rows else []
        if not set(names) <= set(header):
            found = ", ".join(repr(cell) for cell in header) if header else "an empty file"
            raise ProblemError(f"{path}: {what} needs the columns {listed} (its header: {found})")
        for name in names:
            if header.count(name) > 1:
                raise ProblemError(f"{path}: {what} has {header.count(name)} columns named {name!r}")
        picked = [header.index(name) for name in names]
        rows = [[row[i] if i < len(row) else "" for i in picked] for row in rows[1:]]
        wrong = f"every {' and '.join(names)} must be a number"
    else:
        if rows and not _numeric(rows[0]):
            rows = rows[1:]
        count = ("no", "one", "two", "three")[len(names)] if len(names) < 4 else str(len(names))
        wrong = f"must be {count} numbers, {' and '.join(names)}"
    for number, row in enumerate(rows, start=1):
        if len(row) != len(names) or not _numeric(row):
            detail = (
                f"data row {number}: {wrong}, got {row}" if named else f"data row {number} {wrong}, got {row}"
            )
            raise ProblemError(f"{path}: {detail}")
    return list(np.array(rows, dtype=float).reshape(-1, len(names)).T)


def _numeric(row: list[str]) -> bool:
    try:
        [float(cell) for cell in row]
    except ValueError:
        return False
    return True
