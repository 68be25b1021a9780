"""Figures of solutions, fits, sensitivities and studies, and the report's figures recomputed.

The report's text keeps only its figures' captions: each is drawn from the problem files and the
published combinations, with the measured F_max (and t_f) the report gives in place of its traces.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from casadi_shock.analysis.extraction import InflowExtraction
from casadi_shock.analysis.report import TableICell, load_cases, table1, with_drop
from casadi_shock.errors import CasadiShockError, ProblemError
from casadi_shock.physics.published import COMBINATIONS
from casadi_shock.problem.problem import Problem
from casadi_shock.solver.single import solve
from casadi_shock.solver.solution import Solution

#: Individual G-11A drops of Figs 23-27: (load weight lb, snatch velocity ft/s).
G11A_DROPS = ((5410.0, 136.0), (5410.0, 177.0), (4550.0, 168.0), (4550.0, 187.0), (4550.0, 197.0))


def _figure(rows: int = 1, columns: int = 1, figsize: tuple[float, float] = (7, 6), **options):
    """A figure and its axes, without pyplot: the user's backend and global state are left alone."""
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.subplots(rows, columns, **options)


def _grid(*axes) -> None:
    for axis in axes:
        axis.grid(alpha=0.3)


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    return path


def plot_solution(path: str | Path, solution: Solution, trace=None) -> Path:
    """Force-time history (with the measured F_max and t_f, where known, a reefed opening's
    stages and a measured ``trace``'s samples) over v(t)."""
    fig, (top, bottom) = _figure(2, 1, sharex=True, figsize=(7, 6))
    solution.plot(ax=top, trace=trace)
    top.set_xlabel("")
    solution.history.plot("velocity", ax=bottom, color="C1")
    for stage in solution.stages[1:]:
        bottom.axvline(stage.start, color="0.5", linestyle="--", linewidth=0.8)
    total = "opening time" if solution.reefed else "t_f"
    bottom.set_xlabel(f"time after snatch [s]   ({total} = {solution.filling_time:.3f} s)")
    return _save(fig, Path(path))


def combinations_figure(path: Path, drag_only_until: float = 0.15) -> Path:
    """Area and inflow functions of the published combinations (Figs 18, 19, 29-32)."""
    T = np.linspace(0, 1, 401)
    inflating = T >= drag_only_until
    fig, (top, bottom) = _figure(2, 1, sharex=True, figsize=(7, 7))
    for number, combination in sorted(COMBINATIONS.items()):
        label = f"{number} ({combination.table})"
        top.plot(T, np.polynomial.polynomial.polyval(T, combination.area), label=label)
        b = np.polynomial.polynomial.polyval(T[inflating], combination.inflow)
        bottom.plot(T[inflating], b, label=label)
    top.set_ylabel("S_p / S_o")
    top.set_title("Area functions (Figs 18, 29-32)")
    top.legend(title="combination", fontsize="small")
    bottom.set_ylabel("v_in* / v")
    bottom.set_xlabel("T = t / t_f")
    bottom.set_title(f"Inflow functions, used for T >= T_0 = {drag_only_until} (Figs 19, 29-32)")
    _grid(top, bottom)
    return _save(fig, path)


def histories_figure(path: Path, problems: list[Problem], title: str) -> Path:
    """Calculated force-time histories in dimensionless and in real time."""
    fig, (left, right) = _figure(1, 2, figsize=(12, 4.5))
    for index, problem in enumerate(problems):
        colour = f"C{index}"
        solution = solve(problem)
        h = solution.history
        label = f"{problem.name}: F_max {solution.max_force:.4g} lbf, t_f {solution.filling_time:.3g} s"
        left.plot(h.T, h.force, color=colour, label=label)
        right.plot(h.time, h.force, color=colour)
        if problem.measured.max_force is not None:
            for axis in (left, right):
                axis.axhline(problem.measured.max_force, color=colour, linestyle="--", linewidth=1)
        if problem.measured.filling_time is not None:
            right.axvline(problem.measured.filling_time, color=colour, linestyle=":", linewidth=1)
    left.set_xlabel("T = t / t_f")
    right.set_xlabel("time after snatch [s]")
    for axis in (left, right):
        axis.set_ylabel("force [lbf]")
        axis.grid(alpha=0.3)
    left.legend(fontsize="x-small", loc="upper right")
    fig.suptitle(f"{title}\n(dashed: measured F_max; dotted: measured t_f)", fontsize="medium")
    return _save(fig, path)


def envelope_figure(
    path: Path,
    series: list[tuple[Problem, np.ndarray]],
    measured: list[tuple[float, float, str]],
    title: str,
) -> Path:
    """Calculated F_max over snatch velocity, with measured points (Figs 22, 28)."""
    fig, axis = _figure(figsize=(7, 4.5))
    for index, (problem, velocities) in enumerate(series):
        forces = []
        for velocity in velocities:
            try:
                forces.append(solve(with_drop(problem, problem.load.weight, velocity)).max_force)
            except CasadiShockError:
                forces.append(np.nan)
        axis.plot(velocities, forces, color=f"C{index}", label=f"calculated, W = {problem.load.weight:g} lb")
    for velocity, force, label in measured:
        axis.plot(velocity, force, "s", label=label)
    axis.set(xlabel="snatch velocity [ft/s]", ylabel="F_max [lbf]", title=title)
    axis.grid(alpha=0.3)
    axis.legend(fontsize="small")
    return _save(fig, path)


def table1_figure(path: Path, cells: list[TableICell]) -> Path:
    """Computed against the report's percent deviations of Table I, by combination."""
    fig, axis = _figure(figsize=(6, 6))
    for index, number in enumerate(sorted({cell.combination for cell in cells})):
        mine = [cell for cell in cells if cell.combination == number and cell.computed_deviation is not None]
        paper, computed = [cell.paper_deviation for cell in mine], [cell.computed_deviation for cell in mine]
        axis.plot(paper, computed, "o", color=f"C{index}", label=f"combination {number}")
    limits = [min(-80, axis.get_xlim()[0]), max(160, axis.get_xlim()[1])]
    axis.plot(limits, limits, color="grey", linewidth=1)
    axis.fill_between(limits, np.subtract(limits, 10), np.add(limits, 10), color="grey", alpha=0.15)
    axis.set_xlim(limits)
    axis.set_ylim(limits)
    axis.set_xlabel("Table I, report [% of measured F_max]")
    axis.set_ylabel("computed [% of measured F_max]")
    axis.set_title("Table I: deviation of calculated from measured F_max\n(band: within 10 points)")
    axis.grid(alpha=0.3)
    axis.legend(fontsize="small")
    return _save(fig, path)


def extraction_figure(path: Path, extraction: InflowExtraction) -> Path:
    """An extracted inflow function: b(T) = v_in*/v and its polynomial fit, with residuals."""
    fig, (top, bottom) = _figure(2, 1, sharex=True, figsize=(7, 6), gridspec_kw={"height_ratios": [3, 1]})
    T = extraction.T
    top.plot(T, extraction.inflow_ratio, label="v_in* / v from the motion at t_f")
    top.plot(T, extraction.inflow(T), "--", label=f"degree {extraction.inflow.degree} fit")
    top.set_ylabel("v_in* / v")
    top.set_title(
        f"Inflow extraction at t_f = {extraction.filling_time:g} s;"
        f" round trip t_f = {extraction.roundtrip_filling_time:.4g} s"
    )
    top.legend()
    bottom.plot(T, extraction.inflow(T) - extraction.inflow_ratio)
    bottom.set(ylabel="residual", xlabel="T = t / t_f")
    _grid(top, bottom)
    return _save(fig, path)


def fit_figure(path: Path, fit) -> Path:
    """A fitted force history over the trace, the residuals, and the fitted area with its band."""
    fig, (top, middle, bottom) = _figure(3, 1, figsize=(7, 8), gridspec_kw={"height_ratios": [3, 1, 2]})
    fit.plot(ax=top)
    force = fit.solution.unit("max_force")
    top.set_title(
        f"{fit.time_name} = {fit.filling_time:.4g} +- {fit.filling_time_error:.2g} s,"
        f" F_max = {fit.solution.max_force:.5g} {force} (measured {fit.measured_max_force:.5g}),"
        f" rms residual {fit.rms_residual:.3g} {force}",
        fontsize="medium",
    )
    middle.plot(fit.trace.time[fit.used], fit.residuals, ".", markersize=2)
    middle.axhline(0, color="black", linewidth=0.8)
    middle.set(ylabel=f"residual [{force}]", xlabel="time after snatch [s]")
    T = np.linspace(0, 1, 201)
    a = np.polynomial.polynomial.polyval(T, fit.area)
    band = 2 * fit.area_error(T)
    bottom.plot(T, a, color="C1", label="fitted S_p/S_o")
    bottom.fill_between(T, a - band, a + band, color="C1", alpha=0.3, label="+- 2 standard errors")
    bottom.set(xlabel="T = t / t_f", ylabel="S_p / S_o")
    bottom.legend()
    _grid(middle, bottom)
    return _save(fig, path)


def sweep_figure(path: Path, table) -> Path:
    """F_max and t_f over the first varied input, one line per value of the others."""
    fig, (top, bottom) = _figure(2, 1, sharex=True, figsize=(7, 6))
    table.plot("max_force", ax=top)
    top.set_xlabel("")
    table.plot("filling_time", ax=bottom)
    if bottom.get_legend() is not None:
        bottom.get_legend().remove()
    return _save(fig, path)


def monte_carlo_figure(path: Path, study) -> Path:
    """Histogram and exceedance probability of F_max over a Monte Carlo study."""
    forces = np.sort(study.table.results["max_force"][study.table.ok()])
    fig, (left, right) = _figure(1, 2, figsize=(11, 4))
    study.plot(ax=left)
    left.set_title("")
    exceed = 1 - np.arange(len(forces)) / len(forces)
    right.semilogy(forces, exceed, color="C0")
    right.set(xlabel=left.get_xlabel(), ylabel="probability of exceedance")
    right.grid(alpha=0.3, which="both")
    fig.suptitle(f"Monte Carlo, {len(forces)} solved cases, seed {study.seed}")
    return _save(fig, path)


def tornado_figure(path: Path, found, result: str = "max_force", count: int = 15) -> Path:
    """The inputs that move one result most, as a tornado chart (:meth:`Sensitivities.plot`)."""
    zero = sum(value == 0 for key, value in found.inputs.items() if key in found.derivatives[result])
    bars = min(count, len(found.derivatives[result]) - zero) + zero  # (Sensitivities.plot adds these)
    fig, axis = _figure(figsize=(8, 0.35 * bars + 1.5))
    found.plot(result, ax=axis, count=count)
    return _save(fig, path)


def design_figure(path: Path, design) -> Path:
    """The force histories of a design's start and of the design (:meth:`Design.plot`), saved."""
    fig, ax = _figure(1, 1, figsize=(7, 4))
    design.plot(ax=ax)
    return _save(fig, path)


def calibration_figure(path: Path, calibration) -> Path:
    """:func:`calibration_plot`'s figure, saved."""
    return _save(calibration_plot(calibration), path)


def calibration_plot(calibration) -> Figure:
    """Each measurement against the calibrated solve's (:meth:`Calibration.plot`), and each
    trace's samples with the calibrated solve's force at them, on the trace's clock."""
    shown = sum(not label.startswith("trace") for label, *_ in calibration.residuals)
    traces: dict[str, list[tuple[float, float, float]]] = {}
    for label, measured, computed, _ in calibration.residuals:
        found = re.fullmatch(r"trace (\d+) at (\S+) s", label)
        if found:
            traces.setdefault(found[1], []).append((float(found[2]), measured, computed))
    heights = ([0.4 * shown + 1.5] if shown else []) + [3.0] * len(traces)
    fig, axes = _figure(len(heights), 1, figsize=(7, sum(heights)), squeeze=False, height_ratios=heights)
    axes = list(axes[:, 0])
    if shown:
        calibration.plot(ax=axes.pop(0))
    for axis, (test, rows) in zip(axes, traces.items()):
        t, measured, computed = np.array(sorted(rows)).T
        force = calibration.measurement_unit(f"trace {test}")
        axis.plot(t, measured, ".", markersize=2, color="0.4", label=f"trace of test {test}")
        axis.plot(t, computed, color="C0", label="calibrated solve")
        axis.set(xlabel="time on the trace's clock [s]", ylabel=f"force [{force}]")
        axis.legend(fontsize="small")
    _grid(*axes)
    return fig


def report_figures(out: str | Path, directory: str | Path | None = None) -> list[Path]:
    """Every figure above, as PNG files in ``out``; returns their paths."""
    out = Path(out)
    cases = load_cases(directory)  # first: a bad problem folder leaves no empty --out behind
    out.mkdir(parents=True, exist_ok=True)
    g12d = cases["g12d-64ft-205fps"]
    g11a = {5410.0: cases["g11a-100ft-5410lb-156fps"], 4550.0: cases["g11a-100ft-4550lb-184fps"]}
    paths = [combinations_figure(out / "fig18-19-29-32-area-inflow.png")]
    title = "64 ft G-12D, 2200 lb, combination 11 (Figs 20, 21)"
    paths.append(
        histories_figure(out / "fig20-21-g12d-combination11.png", [g12d, cases["g12d-64ft-240fps"]], title)
    )
    paths.append(
        histories_figure(
            out / "fig23-27-g11a-combination11.png",
            [with_drop(g11a[weight], weight, velocity) for weight, velocity in G11A_DROPS],
            "100 ft G-11A drops, combination 11 (Figs 23-27)",
        )
    )
    paths.append(
        histories_figure(
            out / "fig33-35-combination4.png",
            [
                cases[name].with_combination(4)
                for name in ("model-3ft-test02-50fps", "c9-28ft-test01-225fps", "g12d-64ft-205fps")
            ],
            "Combination 4 on the 3 ft, 28 ft and 64 ft cases (Figs 33-35)",
        )
    )
    paths.append(
        envelope_figure(
            out / "fig22-g12d-fmax-over-velocity.png",
            [(g12d, np.linspace(150, 260, 23))],
            [(205.0, 6356.0, "measured, 130 kn average"), (240.0, 7086.0, "measured, 150 kn average")],
            "64 ft G-12D, 2200 lb, combination 11 (Fig 22)",
        )
    )
    paths.append(
        envelope_figure(
            out / "fig28-g11a-fmax-over-velocity.png",
            [(g11a[4550.0], np.linspace(120, 220, 21)), (g11a[5410.0], np.linspace(120, 220, 21))],
            [(184.0, 9283.0, "measured, 4550 lb average"), (156.0, 8285.0, "measured, 5410 lb average")],
            "100 ft G-11A, combination 11 (Fig 28)",
        )
    )
    paths.append(table1_figure(out / "table1.png", table1(directory)))
    return paths


def comparison_figure(path: str | Path, comparisons: dict) -> Path:
    """F_max of each method against the measured, one point per test case of the report."""
    fig, axis = _figure(figsize=(7, 6))
    first = next(iter(comparisons.values()))
    cases = [c for c in comparisons.values() if c.measured_max_force is not None]  # those measured
    if not cases:
        raise ProblemError("the comparison's figure needs cases with a measured F_max; none has one")
    measured = np.array([c.measured_max_force for c in cases])
    for index, method in enumerate(first.methods):
        found = np.array([c.methods[index].max_force for c in cases])
        axis.loglog(measured, found, "o^sv<>"[index % 6], label=method.method, alpha=0.8)
    low, high = measured.min() / 2, measured.max() * 3
    axis.plot([low, high], [low, high], color="0.4", linewidth=0.8)
    title = f"the report's cases, canopy {first.canopy!r}"
    axis.set(xlabel="measured F_max", ylabel="calculated F_max", title=title)
    axis.legend(fontsize="x-small")
    axis.grid(alpha=0.3, which="both")
    return _save(fig, Path(path))
