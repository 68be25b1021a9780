"""Time of a design by ``optimise`` beside a brute-force search for the same optimum.

Three designs: the G-11A reefed example's area ratio that minimises its largest force (the
reefed and disreef peaks equalised), the same with the line length chosen too, and the G-12D's
smallest diameter whose steady descent is at most 25 ft/s. The brute force is what a user of
today's tools does: a grid of verified solves, then a bounded scalar search between the best
grid point's neighbours (for the two-input design, that search over the area ratio at each of
the line length's grid points). Prints each one's wall time, its number of verified solves, and
the objective each reached. Each problem is solved once before (the transcription's build is
shared); the optimiser builds its own problem in each design.

    python benchmarks/design_speed.py [--grid N]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import brentq, minimize_scalar

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import casadi_shock as cs  # noqa: E402
from casadi_shock.analysis.calibration import rounds  # noqa: E402
from casadi_shock.analysis.design import checks  # noqa: E402


class Counted:
    """A solve of the package, counted: the verified solve (what every path below pays for), or
    the optimiser's own solve of a round's start."""

    def __init__(self, solve) -> None:
        self.calls = 0
        self._solve = solve

    def __call__(self, problem, *args, **kwargs):
        self.calls += 1
        return self._solve(problem, *args, **kwargs)


def brute_minimum(f, low: float, high: float, points: int) -> float:
    grid = np.linspace(low, high, points)
    values = [f(x) for x in grid]
    best = int(np.argmin(values))
    lo, hi = grid[max(best - 1, 0)], grid[min(best + 1, points - 1)]
    found = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-9 * (high - low)})
    return min(float(found.fun), values[best])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", type=int, default=9, help="grid points of the brute force per input")
    args = parser.parse_args()
    counted = Counted(checks.solve_case)
    checks.solve_case = counted
    starts = Counted(rounds.collocate_problem)
    rounds.collocate_problem = starts
    reefed = cs.load_problem(ROOT / "problems" / "g11a-100ft-4550lb-184fps-reefed.toml")
    reefed = reefed.with_values({"reefing.1.cutter_time": 9.0})
    g12d = cs.load_problem(ROOT / "problems" / "g12d-64ft-205fps.toml")
    ratio, length = "reefing.1.area_ratio", "reefing.1.line_length"

    def force(problem, values):
        try:
            return counted(problem.with_values(values)).max_force
        except cs.ProblemError:  # no valid case there (a line never taut): not a candidate
            return np.inf

    def one_reefed():
        return brute_minimum(lambda k: force(reefed, {ratio: k}), 0.07, 0.2, args.grid)

    def two_reefed():
        lengths = np.linspace(45.0, 70.0, args.grid)
        best = [
            brute_minimum(lambda k, L=L: force(reefed, {ratio: k, length: L}), 0.07, 0.2, args.grid)
            for L in lengths
        ]
        return min(best)

    def smallest():
        def excess(D):
            return counted(g12d.with_values({"parachute.diameter": D})).descent_speed - 25.0

        grid = np.linspace(40.0, 90.0, args.grid)
        meets = [D for D in grid if excess(D) <= 0]
        below = grid[grid < meets[0]][-1]
        return brentq(excess, below, meets[0], xtol=1e-9)

    designs = [
        (
            "G-11A reefed: area ratio, min F_max",
            lambda: cs.optimise(reefed, {ratio: (0.07, 0.2)}, minimise="max_force"),
            one_reefed,
        ),
        (
            "G-11A reefed: line and area ratio, min F_max",
            lambda: cs.optimise(reefed, {length: (45.0, 70.0), ratio: (0.07, 0.2)}, minimise="max_force"),
            two_reefed,
        ),
        (
            "G-12D: smallest D_o, descent <= 25 ft/s",
            lambda: cs.optimise(
                g12d,
                {"parachute.diameter": (40.0, 90.0)},
                minimise="parachute.diameter",
                subject_to={"descent_speed": (None, 25.0)},
            ),
            smallest,
        ),
    ]
    for problem in (reefed, g12d):  # what both paths build once per process, built before either
        cs.solve(problem)
    print(f"{'design':46s} {'path':12s} {'objective':>14s} {'solves':>7s} {'wall s':>8s}")
    ratios = []
    for name, design, brute in designs:
        rows = []
        for path, run in (("optimise", lambda: design().objective[2]), ("brute force", brute)):
            counted.calls = starts.calls = 0
            began = time.perf_counter()
            value = run()
            rows.append((path, value, counted.calls + starts.calls, time.perf_counter() - began))
        for path, value, calls, wall in rows:
            print(f"{name:46s} {path:12s} {value:14.7g} {calls:7d} {wall:8.2f}")
        ratios.append(rows[1][3] / rows[0][3])
    print("brute force / optimise, wall time: " + ", ".join(f"{r:.1f}x" for r in ratios))


if __name__ == "__main__":
    main()
