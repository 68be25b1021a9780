"""What :func:`~casadi_shock.optimise` returns: the chosen inputs, the design's verified solve
beside the start's, the objective, and each active bound's price."""

from __future__ import annotations

from dataclasses import dataclass, field

from casadi_shock import plotting
from casadi_shock.problem import units as unit_systems
from casadi_shock.problem.catalogue import input_unit
from casadi_shock.problem.problem import Problem
from casadi_shock.solver.solution import Solution, stage_results


@dataclass(frozen=True)
class Multiplier:
    """An active bound's or constraint's price: d objective / d bound, in ``unit``."""

    value: float
    unit: str


@dataclass(frozen=True)
class Design:
    """A design found by :func:`~casadi_shock.optimise`.

    Attributes
    ----------
    values
        The chosen inputs by key, in the problem's units.
    solution
        The design solved and verified by :func:`~casadi_shock.solve` (its numbers, never the
        optimiser's own).
    objective
        The objective's name, whether it was minimised, its value at the design (from
        ``solution``) and its unit.
    multipliers
        Per active bound (``"parachute.diameter.high"``, ``"descent_speed.high"``), d objective /
        d bound at the optimum, with its unit; a bound that is not active has none.
    start
        The starting design's verified solution.
    start_objective
        The objective at the start, in its unit.
    status
        IPOPT's status at the last round, and the rounds that the design took.
    optima
        Each start tried: its inputs and the objective it reached (None where it failed), so
        that starts that reach different local optima show.
    units
        The problem's unit system.
    problem
        The problem with the chosen inputs: what :func:`~casadi_shock.write_problem` writes and
        :func:`~casadi_shock.solve` solves to ``solution``.
    """

    values: dict[str, float]
    solution: Solution
    objective: tuple[str, bool, float, str]
    multipliers: dict[str, Multiplier]
    start: Solution
    status: str
    rounds: int
    optima: list[tuple[dict[str, float], float | None]] = field(default_factory=list)
    units: str = "imperial"
    start_objective: float = float("nan")
    problem: Problem | None = None

    def input_unit(self, key: str) -> str:
        return input_unit(key, self.units)

    def describe(self) -> str:
        """A plain-text summary: the inputs chosen, the objective against the start's, the
        active bounds' prices, and the local nature of the optimum."""
        name, minimised, value, unit = self.objective
        start = self.start_objective
        verb = "minimised" if minimised else "maximised"
        shown = _shown(unit)
        lines = [f"{verb} {name}: {value:.6g} {shown} (start {start:.6g} {shown})".replace(" )", ")")]
        lines.append("chosen inputs:")
        lines += [
            f"  {key} = {v:.6g} {_shown(self.input_unit(key))}".rstrip() for key, v in self.values.items()
        ]
        if self.multipliers:
            lines.append(f"active bounds, d {name} / d bound:")
            lines += [f"  {key}: {m.value:.6g} {m.unit}" for key, m in self.multipliers.items()]
        else:
            lines.append("no bound is active")
        reached = [objective for _, objective in self.optima if objective is not None]
        if len(reached) > 1 and max(reached) - min(reached) > 1e-6 * max(abs(v) for v in reached):
            spread = ", ".join(f"{v:.6g}" for v in reached)
            lines.append(f"the starts reached different optima ({spread} {unit}): this one is the best")
        lines.append(
            f"a local optimum (IPOPT: {self.status}, {self.rounds} round{'s' * (self.rounds != 1)}),"
            " verified by an ordinary solve"
        )
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The design as plain types, every number with its unit."""
        name, minimised, value, unit = self.objective
        return {
            "objective": {
                "name": name,
                "minimised": minimised,
                "value": value,
                "start": self.start_objective,
                "unit": unit,
            },
            "values": {key: {"value": v, "unit": self.input_unit(key)} for key, v in self.values.items()},
            "multipliers": {key: {"value": m.value, "unit": m.unit} for key, m in self.multipliers.items()},
            "solution": self.solution.to_dict(),
            "start": self.start.to_dict(),
            "status": self.status,
            "rounds": self.rounds,
            "optima": [
                {"values": values, "objective": objective, "unit": unit} for values, objective in self.optima
            ],
            "units": self.units,
        }

    def plot(self, ax=None):
        """The force histories of the start and of the design on ``ax`` (a new figure's where
        None); returns the Axes."""
        ax = plotting.axes(ax)
        for solution, label, style in ((self.start, "start", "--"), (self.solution, "design", "-")):
            history = solution.history
            ax.plot(history.time, history.force, style, label=f"{label}: F_max {solution.max_force:.4g}")
        force = unit_systems.result_unit("max_force", self.units)
        ax.set_xlabel("time after snatch (s)")
        ax.set_ylabel(f"force ({force})")
        ax.set_title(f"{'minimised' if self.objective[1] else 'maximised'} {self.objective[0]}")
        ax.legend()
        ax.grid(alpha=0.3)
        return ax


def _shown(unit: str) -> str:
    """A unit as the summary shows it (a pure number's, none)."""
    return "" if unit == "1" else unit


def result_value(solution: Solution, name: str) -> float:
    """A result of a verified solution by name: the opening's, a stage's (``disreef.max_force``),
    or the steady descent speed under the open canopy."""
    if name == "descent_speed":
        return solution.descent_speed
    if "." in name:
        return float(stage_results(solution.stages)[name])
    return float(getattr(solution, name))
