"""Measured records made by the independent reference solver (tests/reference_solver.py), as a
recorder writes them: a load cell in the riser (its zero offset and noise) or an accelerometer on
the load (its specific force in g: the load's drag in free fall before snatch, Eq 28's force over
the load's weight after it), sampled at a rate, on a clock of the recorder's own, running on past
full inflation while the load decelerates under the open canopy."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import casadi_shock as cs
from casadi_shock.physics import equations
from casadi_shock.physics.published import COMBINATIONS
from tests.conftest import reefed_reference

ROOT = Path(__file__).resolve().parent.parent
#: Where the snatch lies on the recorder's clock (s): unknown to the fit, found from the record.
CLOCK = 7.3
#: A load cell's zero offset (the force's unit).
OFFSET = 25.0


@dataclass(frozen=True)
class Record:
    """A synthetic record: its file, how to read it, the truth behind it and where it starts from."""

    path: Path
    read: dict
    filling_time: float
    max_force: float
    start: cs.Problem
    noise: float

    def trace(self) -> cs.Trace:
        return cs.read_trace(self.path, **self.read)


def truth(name: str, combination: int, load_drag_area: float = 0.0) -> cs.Problem:
    """A problem of problems/ with a combination's polynomials, a(1) = k being that area's own."""
    problem = cs.load_problem(ROOT / "problems" / name).with_combination(combination)
    k = equations.area_ratio(problem.parameters(), 1.0)
    load = dataclasses.replace(problem.load, drag_area=load_drag_area)
    return dataclasses.replace(problem, model=cs.ModelConstants(steady_area_ratio=k), load=load)


def write_record(
    directory: Path,
    problem: cs.Problem,
    rate: float,
    noise: float,
    *,
    accelerometer: bool = False,
    before: float = 1.0,
    after: float = 1.0,
    start_combination: int = 11,
    seed: int = 0,
) -> Record:
    """The problem's opening recorded at ``rate`` (Hz) from ``before`` s ahead of snatch to ``after``
    s past full inflation, with normal noise of ``noise`` times its peak, as a CSV file; the fit
    starts from the problem with ``start_combination``'s area."""
    opened = reefed_reference(problem)
    full = opened["stages"][-1]["end"]
    run = reefed_reference(problem.with_until(full + after))
    clock = np.arange(0.0, before + full + after, 1.0 / rate) + (CLOCK - before)
    t = clock - CLOCK
    force = np.array([run["force"](max(x, 0.0)) for x in t])
    params = problem.parameters()
    weight = params.load_mass * params.gravity
    peak = float(force.max())
    rng = np.random.default_rng(seed)
    if accelerometer:  # specific force in g: in free fall, the load's drag alone
        free_fall = 0.5 * params.density * params.velocity**2 * params.load_drag_area
        reading = np.where(t >= 0, force, free_fall) / weight + rng.normal(0.0, noise * peak / weight, t.size)
        header, read = "clock_s,accel_g", {"time": "clock_s", "acceleration": "accel_g", "weight": weight}
    else:
        reading = np.where(t >= 0, force, 0.0) + OFFSET + rng.normal(0.0, noise * peak, t.size)
        header, read = "clock_s,load", {"time": "clock_s", "force": "load"}
    name = f"{'accel' if accelerometer else 'cell'}-{rate:g}hz-{noise:g}-{seed}.csv"
    path = directory / name
    path.write_text(header + "\n" + "".join(f"{c:.6f},{r:.9g}\n" for c, r in zip(clock, reading)))
    start = dataclasses.replace(
        problem,
        inflation=cs.Inflation(
            area=COMBINATIONS[start_combination].area, inflow=problem.inflation.polynomials()[1]
        ),
    )
    return Record(path, {**read, "origin": "snatch"}, full, float(run["max_force"]), start, noise * peak)
