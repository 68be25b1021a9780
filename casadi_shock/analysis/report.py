"""The report's Tables I and II, recomputed from the problem files beside the published values.

Table I: the percent deviation of the calculated from the measured F_max, per combination with
published coefficients (1, 4, 5, 6, 11) and test case. Table II: for the combinations extracted
from a test (1, 4, 5, 6), that case's filling time and its inflow function extracted again. The
inputs are the problem files' alone; nothing is tuned to move a cell.
"""

from __future__ import annotations

import dataclasses
import itertools
import statistics
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from casadi_shock.analysis.extraction import extract_inflow
from casadi_shock.errors import CasadiShockError, ProblemError
from casadi_shock.physics.published import COMBINATIONS, TABLE_I, TABLE_I_CASES, TABLE_II
from casadi_shock.problem.examples import examples_folder
from casadi_shock.problem.files import load_problem
from casadi_shock.problem.problem import Problem
from casadi_shock.solver.single import solve

#: Table I calls a calculation a fit when it is within this many percent of the measured F_max.
FIT_PERCENT = 10.0
#: The units of the tables' numbers by field (imperial, as the report; a deviation in % of F_max).
UNITS = {
    "combination": "1",
    "paper_deviation": "%",
    "computed_deviation": "%",
    "difference": "%",
    "low": "%",
    "high": "%",
    "measured_max_force": "lbf",
    "computed_max_force": "lbf",
    "filling_time": "s",
    "cases": "1",
    "solved": "1",
    "diameter": "ft",
    "weight": "lbf",
    "velocity": "ft/s",
    "paper_filling_time": "s",
    "computed_filling_time": "s",
    "extracted_inflow": "1",
    "inflow_difference": "1",
    "roundtrip_filling_time": "s",
    "cells": "1",
    "within_10_points": "1",
    "median_difference": "%",
    "median_absolute_difference": "%",
    "paper_fits": "1",
    "computed_fits": "1",
}


def problems_directory(directory: str | Path | None = None) -> Path:
    """The folder of the report's problem files: ``directory``, else those installed with the
    package (:func:`~casadi_shock.problem.examples.examples_folder`)."""
    candidate = Path(directory) if directory is not None else examples_folder()
    missing = [case for case in TABLE_I_CASES if not (candidate / f"{case}.toml").is_file()]
    if missing:
        raise ProblemError(
            f"{candidate}: not a folder of the report's {len(TABLE_I_CASES)} test cases"
            f" ({missing[0]}.toml is missing); pass --problems DIR"
        )
    return candidate


def load_cases(directory: str | Path | None = None) -> dict[str, Problem]:
    """The report's test cases, by Table I column (problem-file stem)."""
    root = problems_directory(directory)
    return {case: load_problem(root / f"{case}.toml") for case in TABLE_I_CASES}


def with_drop(problem: Problem, weight: float, velocity: float, name: str | None = None) -> Problem:
    """A problem of the same series with another load weight and snatch velocity (and a name
    that says so)."""
    changed = problem.with_values({"load.weight": weight, "deployment.velocity": velocity})
    default = f"{problem.parachute.diameter:g} ft, {weight:g} lb, {velocity:g} ft/s"
    return dataclasses.replace(changed, name=default if name is None else name)


@dataclass(frozen=True)
class TableICell:
    """One cell of Table I, as published and as computed."""

    combination: int
    case: str
    paper_deviation: int
    computed_deviation: float | None
    measured_max_force: float
    computed_max_force: float | None
    filling_time: float | None
    status: str = "ok"

    @property
    def difference(self) -> float | None:
        """Computed minus published deviation, percentage points."""
        if self.computed_deviation is None:
            return None
        return self.computed_deviation - self.paper_deviation


def table1(directory: str | Path | None = None) -> list[TableICell]:
    """Every Table I cell of the combinations with published coefficients."""
    cases = load_cases(directory)
    cells = []
    for combination in sorted(COMBINATIONS):
        for index, case in enumerate(TABLE_I_CASES):
            problem = cases[case].with_combination(combination)
            measured = problem.measured.max_force
            paper = TABLE_I[combination][index]
            try:
                solution = solve(problem)
            except CasadiShockError as error:
                cells.append(TableICell(combination, case, paper, None, measured, None, None, str(error)))
                continue
            deviation = 100 * (solution.max_force / measured - 1)
            cells.append(
                TableICell(
                    combination,
                    case,
                    paper,
                    deviation,
                    measured,
                    solution.max_force,
                    solution.filling_time,
                )
            )
    return cells


@dataclass(frozen=True)
class TableIBand:
    """A Table I cell over the plausible ranges of its case's unknown inputs (the problem
    file's ``[ranges]``): the lowest and highest computed deviation over the corners of the
    ranges' box and the file's own values, and whether the report's value lies inside."""

    combination: int
    case: str
    paper_deviation: int
    low: float | None
    high: float | None
    cases: int
    solved: int

    @property
    def inside(self) -> bool:
        """The report's value (printed to the percent) within the band."""
        return self.low is not None and self.low - 0.5 <= self.paper_deviation <= self.high + 0.5


def table1_bands(
    directory: str | Path | None = None, combinations: tuple[int, ...] | None = None
) -> list[TableIBand]:
    """Every Table I cell as a band over its case's ``[ranges]`` (batch solves of the box's
    corners and the file's own values; F_max is monotone in each of these inputs here, so the
    corners hold its extremes)."""
    from casadi_shock.solver.batch import solve_many

    cases = load_cases(directory)
    bands = []
    combinations = sorted(COMBINATIONS) if combinations is None else combinations
    cells = len(combinations) * len(TABLE_I_CASES)
    for combination in combinations:
        for index, case in enumerate(TABLE_I_CASES):
            problem = cases[case].with_combination(combination)
            keys = [key for key, _, _ in problem.ranges]
            variants = [problem]
            for corner in itertools.product(*[(low, high) for _, low, high in problem.ranges]):
                try:
                    variants.append(problem.with_values(dict(zip(keys, corner))))
                except ProblemError:
                    continue
            measured = problem.measured.max_force
            # one cell's variants, sized as the whole table's batch (the fast path pays over all)
            solved = solve_many(variants, batch=cells * len(variants))
            found = [100 * (r.max_force / measured - 1) for r in solved if r.status == "ok"]
            low, high = (min(found), max(found)) if found else (None, None)
            bands.append(
                TableIBand(
                    combination, case, TABLE_I[combination][index], low, high, len(variants), len(found)
                )
            )
    return bands


def describe_bands(bands: list[TableIBand]) -> str:
    """Table I as bands: each cell's published deviation beside the computed band."""
    lines = [f"{'comb':>4s}  {'case':26s} {'paper %':>8s} {'band of computed %':>22s} {'inside':>7s}"]
    for band in bands:
        where = "failed" if band.low is None else f"[{band.low:+8.1f}, {band.high:+8.1f}]"
        lines.append(
            f"{band.combination:4d}  {band.case:26s} {band.paper_deviation:8d} {where:>22s}"
            f" {'yes' if band.inside else 'no':>7s}"
        )
    inside = sum(band.inside for band in bands)
    lines.append(f"{inside} of {len(bands)} published cells lie inside the band of their case's ranges")
    return "\n".join(lines)


def table1_summary(cells: list[TableICell]) -> dict:
    """How many cells agree within 10 points, the median difference, and the fits of each side."""
    solved = [cell for cell in cells if cell.difference is not None]
    differences = [cell.difference for cell in solved]
    return {
        "cells": len(cells),
        "solved": len(solved),
        "within_10_points": sum(abs(d) <= FIT_PERCENT for d in differences),
        "median_difference": statistics.median(differences) if differences else None,
        "median_absolute_difference": statistics.median(map(abs, differences)) if differences else None,
        "paper_fits": sum(abs(cell.paper_deviation) <= FIT_PERCENT for cell in cells),
        "computed_fits": sum(abs(cell.computed_deviation) <= FIT_PERCENT for cell in solved),
    }


@dataclass(frozen=True)
class TableIIRow:
    """A combination's source case (Table II), solved with that combination, and re-extracted."""

    combination: int
    case: str
    diameter: float
    weight: float
    velocity: float
    paper_filling_time: float
    computed_filling_time: float
    extracted_inflow: tuple[float, ...]
    inflow_difference: float  # RMS of (extracted - published b) over RMS of published b on [T_0, 1]
    roundtrip_filling_time: float


def table2_case(cases: dict[str, Problem], combination: int) -> tuple[str, Problem]:
    """The system Table II extracted ``combination``'s inflow from, built on its series' file.

    The file of the same diameter, weight and velocity (failing that, diameter and weight, then
    diameter) gives the series' assumptions, with Table II's weight and velocity.
    """
    source = TABLE_II[combination]
    same_diameter = {k: p for k, p in cases.items() if p.parachute.diameter == source.diameter}
    if not same_diameter:
        raise ProblemError(f"no problem file of diameter {source.diameter} ft for combination {combination}")
    same_weight = sorted(k for k, p in same_diameter.items() if p.load.weight == source.weight)
    same_speed = [k for k in same_weight if cases[k].deployment.velocity == source.velocity]
    case = (same_speed or same_weight or sorted(same_diameter))[0]
    name = (
        f"Table II, combination {combination}: {source.diameter:g} ft, {source.weight:g} lb,"
        f" {source.velocity:g} ft/s"
    )
    problem = with_drop(cases[case], source.weight, source.velocity, name)
    return case, problem.with_combination(combination)


def table2(directory: str | Path | None = None) -> list[TableIIRow]:
    """Table II's combinations 1, 4, 5 and 6 on the cases they were extracted from."""
    cases = load_cases(directory)
    rows = []
    for combination in sorted(c for c in COMBINATIONS if TABLE_II[c].filling_time and c != 11):
        case, problem = table2_case(cases, combination)
        source = TABLE_II[combination]
        solution = solve(problem)
        extraction = extract_inflow(problem, source.filling_time)
        published = np.polynomial.polynomial.polyval(extraction.T, COMBINATIONS[combination].inflow)
        extracted = extraction.inflow(extraction.T)
        difference = float(np.linalg.norm(extracted - published) / np.linalg.norm(published))
        rows.append(
            TableIIRow(
                combination=combination,
                case=case,
                diameter=source.diameter,
                weight=source.weight,
                velocity=source.velocity,
                paper_filling_time=source.filling_time,
                computed_filling_time=solution.filling_time,
                extracted_inflow=extraction.inflow.coefficients,
                inflow_difference=difference,
                roundtrip_filling_time=extraction.roundtrip_filling_time,
            )
        )
    return rows


def describe_table1(cells: list[TableICell]) -> str:
    """Table I as text: each cell's published and computed deviation, and the summary."""
    summary = table1_summary(cells)
    lines = [
        f"{'comb':>4s}  {'case':26s} {'paper %':>8s} {'computed %':>10s} {'diff':>6s}"
        f" {'measured [lbf]':>14s} {'computed [lbf]':>14s} {'t_f [s]':>8s}"
    ]
    for cell in cells:
        if cell.computed_deviation is None:
            lines.append(
                f"{cell.combination:4d}  {cell.case:26s} {cell.paper_deviation:8d}  failed: {cell.status}"
            )
            continue
        lines.append(
            f"{cell.combination:4d}  {cell.case:26s} {cell.paper_deviation:8d}"
            f" {cell.computed_deviation:10.1f} {cell.difference:+6.1f}"
            f" {cell.measured_max_force:14.6g} {cell.computed_max_force:14.6g} {cell.filling_time:8.4g}"
        )
    lines.append(
        f"{summary['within_10_points']} of {summary['cells']} cells agree within 10 points;"
        f" median difference {summary['median_difference']:+.1f} points"
        f" (median absolute {summary['median_absolute_difference']:.1f});"
        f" fits within 10% of the measured F_max: report {summary['paper_fits']},"
        f" computed {summary['computed_fits']}"
    )
    return "\n".join(lines)


def describe_table2(rows: list[TableIIRow]) -> str:
    """Table II as text: each combination's filling time, published and computed."""
    lines = [
        f"{'comb':>4s}  {'case (series file)':24s} {'D_o [ft]':>8s} {'W [lbf]':>8s} {'v_s [ft/s]':>10s}"
        f" {'Table II t_f [s]':>16s} {'computed t_f [s]':>16s} {'re-extracted b vs published':>28s}"
    ]
    for row in rows:
        lines.append(
            f"{row.combination:4d}  {row.case:24s} {row.diameter:8g} {row.weight:8g} {row.velocity:10g}"
            f" {row.paper_filling_time:16.4g} {row.computed_filling_time:16.4g}"
            f" {100 * row.inflow_difference:26.1f} %"
        )
    return "\n".join(lines)
