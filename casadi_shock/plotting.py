"""Figures of a solution, drawn with matplotlib's Agg backend (no screen needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from casadi_shock.solution import HISTORY_UNITS, Solution  # noqa: E402


def plot_solution(solution: Solution, path: str | Path) -> None:
    """Force-time history (with the measured F_max, where known) and v(t), as a PNG."""
    history = solution.history
    column = 0 if solution.units == "imperial" else 1
    force_unit = HISTORY_UNITS["force"][column]
    speed_unit = HISTORY_UNITS["velocity"][column]
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(7, 6), constrained_layout=True)
    top.plot(history.time, history.force, color="C0", label="calculated")
    top.plot(
        solution.time_of_max_force,
        solution.max_force,
        "o",
        color="C0",
        label=f"F_max = {solution.max_force:.4g} {force_unit}",
    )
    if solution.measured_max_force is not None:
        top.axhline(
            solution.measured_max_force,
            color="C3",
            linestyle="--",
            label=f"measured F_max = {solution.measured_max_force:.4g} {force_unit}",
        )
    if solution.measured_filling_time is not None:
        for axis in (top, bottom):
            axis.axvline(solution.measured_filling_time, color="C3", linestyle=":", linewidth=1)
    top.set_ylabel(f"force [{force_unit}]")
    top.set_title(solution.name or "opening shock")
    top.legend(loc="best", fontsize="small")
    top.grid(alpha=0.3)
    bottom.plot(history.time, history.velocity, color="C1")
    bottom.set_ylabel(f"velocity [{speed_unit}]")
    bottom.set_xlabel(f"time after snatch [s]   (t_f = {solution.filling_time:.3f} s)")
    bottom.grid(alpha=0.3)
    fig.savefig(path, dpi=120)
    plt.close(fig)
