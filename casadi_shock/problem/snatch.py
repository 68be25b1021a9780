"""Where the snatch lies in a record: the instant its force rises from the level before it, and
that level (a load cell's zero, or an accelerometer's free fall)."""

from __future__ import annotations

import numpy as np

from casadi_shock.errors import ProblemError

#: The snatch instant. The force's level and noise (median; MAD about it or of the steps, whichever
#: is larger) are those of the quiet part before it: first the first SNATCH_QUIET samples, then the
#: run of samples within the gap of the level just before the instant found (a level change
#: before snatch ends it), until it stays put. The force is sure to have risen where it first
#: exceeds the level by the gap, SNATCH_NOISES noise deviations and SNATCH_SHARE of its rise; the
#: rise began where the samples' excess over the level less SNATCH_START noise deviations, summed
#: from there to that sample, is largest (a change point: it finds a rise of about one deviation).
#: A level run that the force steps up into from a lower one is the drag-only period after the
#: snatch: the snatch is at its start. A step down (a load carried, then falling) is not.
SNATCH_NOISES = 6.0
SNATCH_START = 1.0
SNATCH_SHARE = 0.02
SNATCH_QUIET = 10
#: A level's run may hold this many samples in a row outside its gap (dropouts).
SNATCH_DROPOUTS = 2


def snatch_instant(time: np.ndarray, force: np.ndarray) -> tuple[float, float]:
    """The snatch instant of a trace (see :func:`read_trace`) and the force's level before it."""
    if len(time) < 40:
        raise ProblemError("trace: finding the snatch instant needs 40 samples or more")
    start, rise_at = 0, SNATCH_QUIET
    for _ in range(20):
        quiet = force[start:rise_at]
        level, noise, steps = _level(quiet)
        rise = float(np.max(force)) - level
        gap = max(SNATCH_NOISES * noise, SNATCH_SHARE * rise)
        above = np.flatnonzero(force[start:] > level + gap) + start
        if not rise > 0 or above.size == 0 or above[0] == 0:
            raise ProblemError("trace: no snatch found (the force never rises above its starting level)")
        # where the rise began: the samples' excess over the level is largest summed from there
        excess = force[start : above[0] + 1] - level - SNATCH_START * noise
        began = start + int(np.argmax(np.cumsum(excess[::-1])[::-1]))
        if began - start < SNATCH_QUIET:
            raise ProblemError(
                f"trace: finding the snatch instant needs {SNATCH_QUIET} level samples or more before it"
                f" (the force rises from sample {began + 1}, {began - start} level samples before it)"
            )
        found = (_run_start(force, began, gap), began)
        if found == (start, rise_at):
            break
        start, rise_at = found
    while start >= SNATCH_QUIET:  # a step up into the quiet part is the snatch: it was the drag-only period
        before = _run_start(force, start, gap)
        if before == start or not float(np.median(force[before:start])) < level - gap:
            break
        start, rise_at = before, start
        quiet = force[start:rise_at]
        level, noise, steps = _level(quiet)
        gap = max(SNATCH_NOISES * noise, SNATCH_SHARE * (float(np.max(force)) - level))
    quarter = max(2, len(quiet) // 4)
    drift = abs(float(np.median(quiet[-quarter:])) - float(np.median(quiet[:quarter])))
    if drift > max(SNATCH_NOISES * steps, gap / 4):
        raise ProblemError(
            f"trace: the force drifts over the {len(quiet)} samples before the snatch found at"
            f" {time[rise_at]:g} s, so its level cannot be taken off; give a quiet part before snatch,"
            " or the origin as a time"
        )
    return float(time[rise_at]), level


def _level(quiet: np.ndarray) -> tuple[float, float, float]:
    """The level of a quiet part, its noise and its noise from sample to sample (no drift in it)."""
    level = float(np.median(quiet))
    steps = _deviation(np.diff(quiet)) / np.sqrt(2)
    return level, max(_deviation(quiet), steps), steps  # filtered noise has small steps


def _run_start(force: np.ndarray, end: int, gap: float) -> int:
    """The first sample of the last level run before ``end``: the nearest SNATCH_QUIET samples
    within ``gap`` of their median, and back from them while the samples stay within it,
    SNATCH_DROPOUTS in a row excepted (``end`` where there is none)."""
    for last in range(end, SNATCH_QUIET - 1, -1):
        window = force[last - SNATCH_QUIET : last]
        level = float(np.median(window))
        if np.all(np.abs(window - level) <= gap):
            break
    else:
        return end
    inside = np.abs(force[:last] - level) <= gap
    first, outside = last - SNATCH_QUIET, 0
    for index in range(first - 1, -1, -1):
        if inside[index]:
            first, outside = index, 0
        else:
            outside += 1
            if outside > SNATCH_DROPOUTS:
                break
    return first


def _deviation(values: np.ndarray) -> float:
    """The standard deviation of normal noise from the median absolute deviation (robust)."""
    return 1.4826 * float(np.median(np.abs(values - np.median(values))))
