"""Measured data files: a force trace (time, force or acceleration) read by :func:`read_table`, and
area points (T, S_p/S_o) by :func:`read_columns`."""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from casadi_shock.errors import ProblemError
from casadi_shock.problem.snatch import snatch_instant

#: The fewest samples a trace has (and a window or an origin keeps).
FEWEST_SAMPLES = 10
#: The range of a trace's peak force: its square, and that of its inverse, are floats.
SMALLEST_PEAK, LARGEST_PEAK = 1e-100, 1e100
#: Standard gravity, m/s^2: an accelerometer's m/s^2 in g.
STANDARD_GRAVITY = 9.80665
#: An accelerometer's units, as a units row may write them, and their size in g.
ACCELERATION_UNITS = {
    "g": 1.0,
    "m/s^2": 1 / STANDARD_GRAVITY,
    "m/s2": 1 / STANDARD_GRAVITY,
    "m s^-2": 1 / STANDARD_GRAVITY,
}
#: A time column's units, and their size in s.
TIME_UNITS = {"s": 1.0, "ms": 1e-3}
#: SAE J211 / ISO 6487: a channel-frequency-class filter is a 2-pole Butterworth low pass, its
#: design frequency CFC_DESIGN times the class (Hz), run forward and backward (no phase shift).
CFC_DESIGN = 2.0775
#: The delimiters a file is sniffed for, where none is named.
DELIMITERS = ",;\t|"


@dataclass(frozen=True)
class Trace:
    """A measured force trace: time in seconds from snatch, force in the problem's unit; a filtered
    one keeps the record before its filter (``unfiltered``) and names the filter. ``before``: the
    record's samples ahead of its 0 that an origin cut off, as rows (t < 0, force[, unfiltered]),
    where a fitted origin may move the snatch back among them."""

    time: np.ndarray
    force: np.ndarray
    unfiltered: np.ndarray | None = None
    filter: str = ""
    before: np.ndarray | None = None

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
        if self.unfiltered is not None:
            object.__setattr__(self, "unfiltered", np.asarray(self.unfiltered, dtype=float))
        if self.before is not None:
            before = np.asarray(self.before, dtype=float).reshape(-1, 2 + int(self.unfiltered is not None))
            if not (
                np.all(np.isfinite(before)) and np.all(before[:, 0] < 0) and np.all(np.diff(before[:, 0]) > 0)
            ):
                raise ProblemError(
                    "trace: the samples before its 0 must be finite, at t < 0 and in time order"
                )
            object.__setattr__(self, "before", before)

    def rows(self) -> np.ndarray:
        """Every sample, those before the 0 first, as rows (t, force[, unfiltered])."""
        columns = [self.time, self.force, *([] if self.unfiltered is None else [self.unfiltered])]
        rows = np.column_stack(columns)
        return rows if self.before is None else np.vstack([self.before, rows])

    def shifted(self, origin: float) -> Trace:
        """The samples from ``origin`` on (those before the 0 too), on a clock whose 0 is there."""
        rows = self.rows()
        rows[:, 0] -= origin
        after = rows[:, 0] >= 0
        kept, ahead = rows[after], rows[~after]
        raw = None if self.unfiltered is None else kept[:, 2]
        return Trace(kept[:, 0], kept[:, 1], raw, self.filter, ahead if len(ahead) else None)

    def samples_from(self, start: float) -> tuple[np.ndarray, np.ndarray]:
        """The times and forces of the samples from ``start`` on (s; before the 0 where negative)."""
        rows = self.rows()
        rows = rows[rows[:, 0] >= start]
        return rows[:, 0], rows[:, 1]


def read_trace(
    path: str | Path,
    time: str = "time",
    force: str = "force",
    *,
    acceleration: str | tuple[str, ...] | None = None,
    acceleration_unit: str | None = None,
    weight: float | None = None,
    origin: str | float | None = None,
    window: tuple[float, float] | None = None,
    delimiter: str | None = None,
    encoding: str = "utf-8-sig",
    cfc: float | None = None,
) -> Trace:
    """A trace from a CSV file whose header names its columns, as a load cell or an
    accelerometer gives it.

    Parameters
    ----------
    time, force
        The names of the time (s, or ms where a units row says so) and force (a load cell's, in
        the problem's unit) columns.
    acceleration, acceleration_unit, weight
        Instead of a force: an accelerometer on the load, whose reading is its specific force
        (the force over m_s): one column, or three axes whose magnitude is taken; in "g" or
        "m/s^2" (None: as a units row under the header says, else g); and the load's weight (lbf
        or N) that turns it into the force.
    origin
        Where t = 0 (snatch) lies on the file's clock: None (the file's 0), a time in seconds,
        or "snatch": found where the force first rises clear of its level before it, that level
        then taken off as a load cell's zero (an accelerometer's level is the load's drag in free
        fall, and is kept) (docs/how-to/fit-area.md).
    window
        (start, end) on the file's clock: the samples kept.
    delimiter, encoding
        The file's column separator (None: sniffed among comma, semicolon, tab and bar) and its
        text encoding.
    cfc
        Low-pass filter the force (or acceleration) before the window and origin, by the SAE J211 /
        ISO 6487 channel frequency class (60, 180, 600, 1000, ... Hz; None: unfiltered).
    """
    axes = (acceleration,) if isinstance(acceleration, str) else tuple(acceleration or ())
    columns = (time, *axes) if axes else (time, force)
    found, units = read_table(path, "the trace", columns, delimiter, encoding)
    try:
        t = found[0] * _unit_size(units[0], TIME_UNITS, f"the time column {time!r}")
        if axes:
            if weight is None or not weight > 0:
                raise ProblemError("an acceleration needs the load's weight to be a force")
            unit = acceleration_unit or next((u for u in units[1:] if u), "g")
            size = _unit_size(unit, ACCELERATION_UNITS, "the acceleration")
            values = np.sqrt(sum(axis**2 for axis in found[1:])) if len(axes) > 1 else found[1]
            values = values * size * weight
        else:
            values = found[1]
        _check_stamps(t)
        raw = values
        if cfc is not None:
            values = cfc_filtered(t, values, cfc)
        kept, ahead, start, level = _shaped(t, values, origin, window, offset=not axes)
        columns = [t - start, values - level, *([] if cfc is None else [raw - level])]
        rows = np.column_stack(columns)
        before = rows[ahead] if ahead.size else None
        if cfc is None:
            return Trace(rows[kept, 0], rows[kept, 1], before=before)
        return Trace(rows[kept, 0], rows[kept, 1], rows[kept, 2], f"CFC {cfc:g}", before)
    except ProblemError as error:
        raise ProblemError(f"{path}: {error}") from None


def cfc_filtered(time: np.ndarray, values: np.ndarray, cfc: float) -> np.ndarray:
    """``values`` low-pass filtered by the SAE J211 channel frequency class ``cfc`` (Hz): scipy's
    2-pole Butterworth at CFC_DESIGN times it, forward and backward. The samples must be equally
    spaced, at a rate above twice the design frequency."""
    if isinstance(cfc, bool) or not isinstance(cfc, (int, float)) or not math.isfinite(cfc) or cfc <= 0:
        raise ProblemError(f"trace: the channel frequency class must be a positive number of Hz, got {cfc!r}")
    steps = np.diff(time)
    if np.ptp(steps) > 1e-3 * np.mean(steps):
        raise ProblemError("trace: a CFC filter needs equally spaced samples")
    rate = 1.0 / float(np.mean(steps))
    design = CFC_DESIGN * cfc
    if not design < rate / 2:
        raise ProblemError(
            f"trace: CFC {cfc:g} filters at {design:.4g} Hz, above half the sampling rate of {rate:.4g} Hz:"
            " record faster or take a lower class"
        )
    from scipy import signal  # here: only a filtered trace needs it

    b, a = signal.butter(2, design, fs=rate)
    return signal.filtfilt(b, a, values)


def _unit_size(unit: str, known: dict[str, float], what: str) -> float:
    """A unit's size in the base unit of ``known`` ("" where the file names none: the base)."""
    if not unit:
        return next(iter(known.values()))
    if unit not in known:
        raise ProblemError(f"trace: {what} is in {unit!r}; give it in {' or '.join(dict.fromkeys(known))}")
    return known[unit]


def _check_stamps(time: np.ndarray) -> None:
    """Refuse a time stamp that does not follow its row's, naming both data rows."""
    steps = np.diff(time)
    bad = np.flatnonzero(~(steps > 0))
    if bad.size:
        row = int(bad[0]) + 2  # data rows from 1: the later of the two
        what = "repeats" if steps[bad[0]] == 0 else "comes before"
        raise ProblemError(
            f"trace: time must increase: data row {row} (t = {time[row - 1]:.9g} s) {what} data row"
            f" {row - 1}'s ({time[row - 2]:.9g} s)"
        )


def _shaped(
    time: np.ndarray, force: np.ndarray, origin, window, offset: bool = True
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The indices of the samples a window and an origin keep and of those in the window before
    the origin, the origin's time and the level to take off (``offset``: a snatch found takes the
    level before it off, a load cell's zero)."""
    kept = np.arange(len(time))
    if window is not None:
        start, end = window
        if not start < end:
            raise ProblemError(f"trace: the window must run from an earlier to a later time, got {window}")
        inside = (time >= start) & (time <= end)
        _enough(inside, f"the window {start:g} to {end:g} s", time)
        kept = kept[inside]
    if origin is None:
        return kept, kept[:0], 0.0, 0.0
    level = 0.0
    if origin == "snatch":
        start, found = snatch_instant(time[kept], force[kept])
        level = found if offset else 0.0
    elif isinstance(origin, (int, float)) and not isinstance(origin, bool) and np.isfinite(origin):
        start = float(origin)
    else:
        raise ProblemError(f"trace: the origin must be a time in s or 'snatch', got {origin!r}")
    after = time[kept] >= start
    _enough(after, f"the origin {start:g} s", time[kept])
    return kept[after], kept[~after], start, level


def _enough(kept: np.ndarray, what: str, time: np.ndarray) -> None:
    """ProblemError where ``what`` keeps fewer than FEWEST_SAMPLES of the samples."""
    if np.count_nonzero(kept) < FEWEST_SAMPLES:
        span = f"{time[0]:g} to {time[-1]:g} s" if time.size else "no samples"
        raise ProblemError(
            f"trace: {what} keeps {np.count_nonzero(kept)} samples (the file's clock runs {span})"
        )


def read_area_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Measured points (T, S_p/S_o) from a two-column CSV file; a header line is skipped."""
    T, area = read_columns(path, "the area file", ("T", "S_p/S_o"))
    if not (np.all(np.isfinite(T)) and np.all(np.isfinite(area))):
        raise ProblemError(f"{path}: the points must be finite numbers")
    if len(T) < 2 or np.any(T < 0) or np.any(T > 1) or np.any(np.diff(T) <= 0):
        raise ProblemError(f"{path}: T must increase through [0, 1] over at least two points")
    return T, area


def read_columns(path: str | Path, what: str, names: tuple[str, ...]) -> list[np.ndarray]:
    """The columns of a CSV file of exactly ``names``' numbers, in this order (blank rows and a
    header skipped), one array each."""
    rows = _rows(path, what, ",", "utf-8-sig")
    if rows and not _numeric(rows[0]):
        rows = rows[1:]
    count = ("no", "one", "two", "three")[len(names)] if len(names) < 4 else str(len(names))
    return _numbers(path, rows, len(names), f" must be {count} numbers, {' and '.join(names)}")


def read_table(
    path: str | Path, what: str, names: tuple[str, ...], delimiter: str | None, encoding: str
) -> tuple[list[np.ndarray], list[str]]:
    """The columns ``names`` of a delimited file whose header names them (others may stand beside
    them), one array each, and each one's unit from a row of units under the header ("" where
    there is none). ``delimiter`` None: sniffed."""
    rows = _rows(path, what, delimiter, encoding)
    listed = " and ".join(repr(name) for name in names)
    header = [cell.strip() for cell in rows[0]] if rows else []
    if not set(names) <= set(header):
        found = ", ".join(repr(cell) for cell in header) if header else "an empty file"
        hint = " (is its delimiter another? give it)" if len(header) == 1 else ""
        raise ProblemError(f"{path}: {what} needs the columns {listed} (its header: {found}){hint}")
    for name in names:
        if header.count(name) > 1:
            raise ProblemError(f"{path}: {what} has {header.count(name)} columns named {name!r}")
    picked = [header.index(name) for name in names]
    rows = [[row[i].strip() if i < len(row) else "" for i in picked] for row in rows[1:]]
    units = [""] * len(names)
    if rows and not any(_numeric([cell]) for cell in rows[0]):  # a units row: "s", "N", "[g]", "(m/s^2)"
        units = [cell.strip("[]() ") for cell in rows[0]]
        rows = rows[1:]
    return _numbers(path, rows, len(names), f": every {' and '.join(names)} must be a number"), units


def _rows(path: str | Path, what: str, delimiter: str | None, encoding: str) -> list[list[str]]:
    """A delimited file's rows of cells, blank ones skipped; ProblemError where it cannot be read."""
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"{what}: expected the path of a CSV file, got {type(path).__name__}")
    path = Path(path)
    if delimiter is not None and (not isinstance(delimiter, str) or len(delimiter) != 1):
        raise ProblemError(f"{path}: the delimiter must be one character, got {delimiter!r}")
    try:
        with open(path, newline="", encoding=encoding) as handle:  # utf-8-sig: a BOM is not a header's
            text = handle.read()
    except LookupError:
        raise ProblemError(f"{path}: no text encoding {encoding!r}") from None
    except OSError as error:
        raise ProblemError(f"{path}: cannot read {what} ({error.strerror})") from None
    except UnicodeDecodeError as error:
        raise ProblemError(
            f"{path}: {what} is not {encoding} text (byte {error.start}): name its encoding"
        ) from None
    if delimiter is None:
        try:
            delimiter = csv.Sniffer().sniff(text[:4096], delimiters=DELIMITERS).delimiter
        except csv.Error:  # one column, or no delimiter to be told apart
            delimiter = ","
    try:
        return [
            row for row in csv.reader(text.splitlines(), delimiter=delimiter) if any(c.strip() for c in row)
        ]
    except csv.Error as error:
        raise ProblemError(f"{path}: {what} is not CSV: {error}") from None


def _numbers(path, rows: list[list[str]], width: int, wrong: str) -> list[np.ndarray]:
    """The rows as columns of floats; ProblemError naming the first data row that is not ``width``
    numbers."""
    for number, row in enumerate(rows, start=1):
        if len(row) != width or not _numeric(row):
            raise ProblemError(f"{path}: data row {number}{wrong}, got {row}")
    return list(np.array(rows, dtype=float).reshape(-1, width).T)


def _numeric(row: list[str]) -> bool:
    try:
        [float(cell) for cell in row]
    except ValueError:
        return False
    return True
