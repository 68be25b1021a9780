"""This package's t_f and F_max beside the handbook methods and the measurements.

Pflanz's force X_1 q (C_D S) and Knacke's C_x X_1 q (C_D S), each with X_1 from the HNS filling
time and from the fill constant's t_f = n D_o / v_s, take the problem's own physical mass
m_s + m_ss + m_p, density, snatch speed and steady drag area C_Dp S_pmax; the docs' handbook
how-to explains them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from casadi_shock.analysis import handbook
from casadi_shock.analysis.report import load_cases
from casadi_shock.errors import ProblemError
from casadi_shock.physics import equations
from casadi_shock.problem import units as unit_systems
from casadi_shock.problem.problem import Problem
from casadi_shock.problem.units import seconds
from casadi_shock.solver.single import as_problem, solve

#: The canopy type of the report's parachutes (C-9, G-12D, G-11A and the 3 ft models).
DEFAULT_CANOPY = "flat circular"


@dataclass(frozen=True)
class Method:
    """One method's answer: its filling time, peak force and (for the handbook's) A and X_1."""

    method: str
    filling_time: float
    max_force: float
    ballistic_parameter: float | None = None
    force_reduction: float | None = None


@dataclass(frozen=True)
class Comparison:
    """Every method's t_f and F_max for one problem, and the measured values."""

    name: str
    units: str
    canopy: str
    exponent: float
    methods: tuple[Method, ...]
    measured_max_force: float | None = None
    measured_filling_time: float | None = None

    def to_dict(self) -> dict:
        """The comparison as JSON-ready values (a tethered canopy's infinite A is null), with
        ``units``, the unit of every number by its field's name."""
        out = asdict(self)
        out["methods"] = [
            {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in asdict(m).items()}
            for m in self.methods
        ]
        out["unit_system"] = out.pop("units")
        force = unit_systems.result_unit("max_force", self.units)
        out["units"] = {
            "filling_time": "s",
            "max_force": force,
            "measured_max_force": force,
            "measured_filling_time": "s",
            **dict.fromkeys(("exponent", "ballistic_parameter", "force_reduction"), "1"),
        }
        return out

    def __repr__(self) -> str:
        force = unit_systems.result_unit("max_force", self.units)
        found = ", ".join(
            f"{m.method.split(' (')[0].split(',')[0]} {m.max_force:.4g}" for m in self.methods[:3]
        )
        return f"<Comparison {self.name!r}: F_max [{force}] {found}, ...>"

    def describe(self) -> str:
        force = unit_systems.result_unit("max_force", self.units)
        lines = [
            self.name,
            f"canopy type {self.canopy!r} (Pflanz's exponent j = {self.exponent:g}); {handbook.SOURCE}",
            f"{'method':38s} {'t_f [s]':>9s} {'F_max [' + force + ']':>14s} {'A':>9s} {'X_1':>7s}"
            f" {'vs measured':>12s}",
        ]
        for m in self.methods:
            deviation = ""
            if self.measured_max_force:
                deviation = f"{100 * (m.max_force / self.measured_max_force - 1):+.0f}%"
            extra = (
                ""
                if m.ballistic_parameter is None
                else f"{m.ballistic_parameter:9.4g} {m.force_reduction:7.4f}"
            )
            lines.append(
                f"{m.method:38s} {seconds(m.filling_time, 9)} {m.max_force:14.6g}"
                f" {extra:>17s} {deviation:>12s}"
            )
        if self.measured_max_force is not None or self.measured_filling_time is not None:
            t = "" if self.measured_filling_time is None else seconds(self.measured_filling_time, 9)
            F = "" if self.measured_max_force is None else f"{self.measured_max_force:14.6g}"
            lines.append(f"{'measured':38s} {t:>9s} {F:>14s}")
        return "\n".join(lines)


def compare(
    problem: Problem | str, canopy: str = DEFAULT_CANOPY, exponent: float | None = None
) -> Comparison:
    """This package's solve beside Pflanz's and Knacke's forces (with the HNS and the
    fill-constant t_f) and the measurements; ``exponent`` is Pflanz's j (default: the canopy
    type's)."""
    problem = as_problem(problem)
    if problem.reefing:
        raise ProblemError("compare works on an unreefed opening; this problem has [[reefing]] tables")
    kind = handbook.canopy(canopy)
    j = kind.exponent if exponent is None else exponent
    solution = solve(problem)
    params = problem.parameters()
    drag_area = float(equations.steady_drag_area(params))
    pressure = 0.5 * params.density * params.velocity**2
    methods = [Method("casadi-shock (Heinrich, Noreen, Saari)", solution.filling_time, solution.max_force)]
    times = [("HNS t_f", solution.filling_time)]
    if kind.fill_constant is not None:
        times.append(
            (
                f"fill constant n = {kind.fill_constant:g}",
                handbook.fill_constant_time(kind.fill_constant, params.diameter, params.velocity),
            )
        )
    for label, filling_time in times:
        if problem.load.tethered:  # the infinite-mass condition
            A, X1 = math.inf, 1.0
        else:
            mass = float(equations.physical_mass(params))
            A = handbook.ballistic_parameter(mass, params.density, drag_area, params.velocity, filling_time)
            X1 = handbook.pflanz_force_reduction(A, j)
        methods.append(Method(f"Pflanz, {label}", filling_time, X1 * pressure * drag_area, A, X1))
        force = handbook.knacke_force(drag_area, pressure, kind.opening_force_coefficient, X1)
        methods.append(
            Method(f"Knacke (C_x = {kind.opening_force_coefficient:g}), {label}", filling_time, force, A, X1)
        )
    return Comparison(
        name=problem.name,
        units=problem.units,
        canopy=kind.name,
        exponent=j,
        methods=tuple(methods),
        measured_max_force=problem.measured.max_force,
        measured_filling_time=problem.measured.filling_time,
    )


def compare_report(
    directory=None, canopy: str = DEFAULT_CANOPY, exponent: float | None = None
) -> dict[str, Comparison]:
    """:func:`compare` on every test case of the report, by Table I column."""
    return {case: compare(problem, canopy, exponent) for case, problem in load_cases(directory).items()}


def describe_report(comparisons: dict[str, Comparison]) -> str:
    """One row per case: measured F_max and each method's deviation from it."""
    first = next(iter(comparisons.values()))
    names = [m.method for m in first.methods]
    short = [
        "HNS",
        *(name.split(",")[0].split(" (")[0] + (" HNS" if "HNS" in name else " n") for name in names[1:]),
    ]
    lines = [f"F_max, percent deviation from the measured (canopy {first.canopy!r}, j = {first.exponent:g})"]
    lines.append(f"{'case':32s} {'measured':>9s} " + " ".join(f"{s:>11s}" for s in short))
    for case, comparison in comparisons.items():
        measured = comparison.measured_max_force
        if measured is None:  # a case with no measured F_max: its row says so
            lines.append(f"{case:32s} {'none':>9s}")
            continue
        cells = [f"{100 * (m.max_force / measured - 1):+11.0f}" for m in comparison.methods]
        lines.append(f"{case:32s} {measured:9.5g} " + " ".join(cells))
    return "\n".join(lines)
