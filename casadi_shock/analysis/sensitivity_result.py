"""What :func:`~casadi_shock.analysis.sensitivity.sensitivities` returns: the derivatives of a
solve's results by its inputs, each with its unit, as text, rows, JSON, pandas and a tornado
chart."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from casadi_shock import plotting
from casadi_shock.problem import units as unit_systems
from casadi_shock.problem.catalogue import input_unit


def is_coefficient(key: str) -> bool:
    """Whether an input is a polynomial's coefficient (``inflation.area.3``,
    ``reefing.1.inflow.0``) rather than a physical input or a constant of the model."""
    parts = key.split(".")
    return len(parts) >= 3 and parts[-2] in ("area", "inflow") and parts[-1].isdigit()


@dataclass(frozen=True)
class Sensitivities:
    """Derivatives of a solve's results with respect to named inputs.

    Attributes
    ----------
    values
        The results (``RESULTS``; a reefed opening's stages' too, as ``disreef.max_force``).
    inputs
        The inputs' values, by dotted key.
    derivatives
        ``derivatives[result][key]``: d result / d input in the problem's units (:meth:`derivative_unit`).
    peak_at_jump
        True where F_max is held at the end of a phase (just after T_0, at snatch or at full
        inflation), so its time does not move with the inputs as an interior peak's does.
    units
        The problem's unit system.
    force_history
        ``force_history[key]``: dF/d input on the solution's history grid (``Solution.history``),
        computed on first access (empty for a reefed opening); by ``model.drag_only_until`` it
        is the derivative along the grid, whose points move with T_0.
    T
        The grid of the force history.
    """

    values: dict[str, float]
    inputs: dict[str, float]
    derivatives: dict[str, dict[str, float]]
    peak_at_jump: bool
    units: str = "imperial"
    _history: Any = field(default=None, repr=False, compare=False)

    @functools.cached_property
    def _force_history(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        return ({}, np.zeros(0)) if self._history is None else self._history.computed()

    @property
    def force_history(self) -> dict[str, np.ndarray]:
        """dF/d input on the history grid, by key (computed on first access)."""
        return self._force_history[0]

    @property
    def T(self) -> np.ndarray:
        """The history grid (computed on first access, with ``force_history``)."""
        return self._force_history[1]

    def result_unit(self, result: str) -> str:
        """The unit of a result."""
        return unit_systems.result_unit(result, self.units)

    def input_unit(self, key: str) -> str:
        """The unit of an input."""
        return input_unit(key, self.units)

    def derivative_unit(self, result: str, key: str) -> str:
        """The unit of d result / d input."""
        return unit_systems.per(self.result_unit(result), self.input_unit(key))

    def normalised(self, result: str) -> dict[str, float]:
        """d ln y / d ln x for one result y over every input x (0 where x is 0; NaN where y is
        0, which has no relative change: the time of a maximum at snatch)."""
        y = self.values[result]
        if y == 0:
            return dict.fromkeys(self.derivatives[result], float("nan"))
        return {key: d * self.inputs[key] / y for key, d in self.derivatives[result].items()}

    def rows(self) -> list[dict]:
        """One row per result and input: the result's value, the input's, the derivative and
        d ln y / d ln x (None where it has no value: an input of value 0, a result of 0), each
        number with its unit."""
        out = []
        for result, derivatives in self.derivatives.items():
            normal = self.normalised(result)
            for key, derivative in derivatives.items():
                out.append(
                    {
                        "result": result,
                        "result_value": self.values[result],
                        "result_unit": self.result_unit(result),
                        "input": key,
                        "input_value": self.inputs[key],
                        "input_unit": self.input_unit(key),
                        "derivative": derivative,
                        "derivative_unit": self.derivative_unit(result, key),
                        "normalised": normal[key]
                        if self.inputs[key] and math.isfinite(normal[key])
                        else None,
                    }
                )
        return out

    def to_dict(self) -> dict:
        """The derivatives as JSON-ready values: per result its value and unit and, per input,
        the input's value and unit, the derivative and its unit and d ln y / d ln x."""
        results = {}
        for row in self.rows():
            entry = results.setdefault(
                row["result"], {"value": _finite(row["result_value"]), "unit": row["result_unit"]}
            )
            entry.setdefault("derivatives", []).append(
                {
                    "input": row["input"],
                    "value": row["input_value"],
                    "unit": row["input_unit"],
                    "derivative": _finite(row["derivative"]),
                    "derivative_unit": row["derivative_unit"],
                    "normalised": row["normalised"],
                }
            )
        return {
            "unit_system": self.units,
            "results": results,
            "peak_at_jump": self.peak_at_jump,
            "units": {"normalised": "1"},
        }

    def to_pandas(self):
        """:meth:`rows` as a pandas DataFrame (pandas must be installed)."""
        rows = self.rows()
        columns = {name: [row[name] for row in rows] for name in (rows[0] if rows else {})}
        return unit_systems.to_frame(columns, {})

    def describe(self) -> str:
        """Every derivative of every result, with the input's value and the normalised form,
        each number with its unit."""
        lines = []
        for result in self.derivatives:
            normal = self.normalised(result)
            lines.append(f"{result} = {self.values[result]:.6g} {self.result_unit(result)}")
            lines.append(
                f"  {'input':26s} {'value':>12s} {'unit':9s} {'derivative':>13s} {'unit':16s}"
                f" {'d ln y/d ln x':>13s}"
            )
            for key, derivative in self.derivatives[result].items():
                relative = f"{normal[key]:13.4f}" if self.inputs[key] != 0 else f"{'(x = 0)':>13s}"
                lines.append(
                    f"  {key:26s} {self.inputs[key]:12.6g} {self.input_unit(key):9s} {derivative:13.6g}"
                    f" {self.derivative_unit(result, key):16s} {relative}"
                )
        at = self.values["time_of_max_force"]
        if self.peak_at_jump and at == 0:
            lines.append("F_max is the force at snatch (t = 0): its time does not move")
        elif self.peak_at_jump and at == self.values["filling_time"]:
            lines.append("F_max is the force at full inflation (T = 1): its time moves with t_f")
        elif self.peak_at_jump:
            lines.append(
                "F_max is the force just after the jump at T_0: its time moves only with t_f and T_0"
            )
        return "\n".join(lines)

    def __repr__(self) -> str:
        return (
            f"<Sensitivities of {len(self.derivatives)} results by {len(self.inputs)} inputs"
            f" ({self.units}): F_max = {self.values['max_force']:.6g} {self.result_unit('max_force')}>"
        )

    def _repr_html_(self) -> str:
        normal = self.normalised("max_force")
        ranked = sorted(self.inputs, key=lambda key: -abs(normal[key]) if self.inputs[key] else 0.0)
        rows = [(f"d ln F_max / d ln {key}", f"{normal[key]:+.4f}") for key in ranked[:8] if self.inputs[key]]
        return plotting.html_table(repr(self).strip("<>"), rows)

    def plot(self, result: str = "max_force", ax=None, count: int = 15):
        """A tornado chart of the ``count`` inputs that move ``result`` most, by d ln y / d ln x,
        and of every input of value 0 by d ln y / dx, hatched, on an axis of its own at the top;
        on ``ax`` (a new figure's where None). Returns the Axes."""
        if result not in self.derivatives:
            raise ValueError(f"no result {result!r}: plot one of {', '.join(self.derivatives)}")
        y = self.values[result]
        bars = []
        for key, derivative in self.derivatives[result].items():
            if self.inputs[key] != 0:
                bars.append((key, derivative * self.inputs[key] / y if y else math.nan, False))
            else:
                bars.append((f"{key} (per {self.input_unit(key)})", derivative / y if y else math.nan, True))
        finite = [bar for bar in bars if math.isfinite(bar[1])]  # each kind ranked on its own scale
        relative = sorted((bar for bar in finite if not bar[2]), key=lambda bar: abs(bar[1]), reverse=True)
        by_unit = sorted((bar for bar in finite if bar[2]), key=lambda bar: abs(bar[1]), reverse=True)
        ranked = (relative[:count] + by_unit)[::-1]
        ax = plotting.axes(ax)
        per_unit = ax.twiny() if any(bar[2] for bar in ranked) else None
        for position, (name, value, by_unit) in enumerate(ranked):
            (per_unit if by_unit else ax).barh(
                position, value, color="C3" if value < 0 else "C0", hatch="//" if by_unit else None
            )
        ax.set_yticks(range(len(ranked)), [name for name, _, _ in ranked])
        ax.axvline(0, color="black", linewidth=0.8)
        ax.set_xlabel(f"d ln {result} / d ln input")
        if per_unit is not None:  # its own scale: a derivative per unit of the input
            per_unit.set_xlabel(f"hatched: d ln {result} / d input, per the input's unit")
            low, high = per_unit.get_xlim()
            edge = max(abs(low), abs(high))
            per_unit.set_xlim(-edge, edge)
            low, high = ax.get_xlim()
            edge = max(abs(low), abs(high))
            ax.set_xlim(-edge, edge)
        ax.set_title(
            f"Sensitivities of {result} = {y:.5g} {self.result_unit(result)}", pad=24 if per_unit else 6
        )
        ax.grid(axis="x", alpha=0.3)
        return ax


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None
