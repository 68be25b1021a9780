"""What the verification's march costs a warm solve: the G-12D solved warm with the march's
default steps and with fewer, each in processes of its own, taking turns.

The unreefed verification marches DOP853 in fixed steps (``verification.STEPS`` for the drag-only
period and the inflation, and a half march for its error bound). Each round starts one process per
march, which sets the steps before its first solve and prints the median of its warm solves; the
figure is the median over the rounds and their ratio: the share of a solve that the default's
extra steps cost. Both run uncompiled (``CASADI_SHOCK_CACHE=off``), so that neither march is
loaded from a compiled cache the other lacks.

    python benchmarks/verification_cost.py [--rounds N] [--calls N] [--fewer 4,16]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
G12D = ROOT / "problems" / "g12d-64ft-205fps.toml"

WARM = """
import json, statistics, sys, time, warnings
warnings.simplefilter("ignore")
import casadi_shock as cs
from casadi_shock.solver import verification
if sys.argv[2] != "default":
    verification.STEPS = tuple(int(s) for s in sys.argv[2].split(","))
problem, calls = cs.load_problem(sys.argv[1]), int(sys.argv[3])
solution = cs.solve(problem)
times = []
for _ in range(calls):
    began = time.perf_counter()
    cs.solve(problem)
    times.append(time.perf_counter() - began)
found = {"median": statistics.median(times), "steps": verification.STEPS}
print(json.dumps({**found, "refinements": solution.solver.refinements}))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--calls", type=int, default=200)
    parser.add_argument("--fewer", default="4,16", help="the fewer steps: drag-only,inflation")
    args = parser.parse_args()
    env = {**os.environ, "CASADI_SHOCK_CACHE": "off", "PYTHONPATH": str(ROOT)}
    marches = ("default", args.fewer)
    found: dict[str, list[dict]] = {name: [] for name in marches}
    for round_ in range(args.rounds):
        for name in marches if round_ % 2 == 0 else marches[::-1]:
            command = [sys.executable, "-c", WARM, str(G12D), name, str(args.calls)]
            done = subprocess.run(command, check=True, capture_output=True, text=True, env=env, cwd=ROOT)
            found[name].append(json.loads(done.stdout))
    medians = {name: statistics.median(run["median"] for run in runs) for name, runs in found.items()}
    print(f"warm solve of the G-12D, medians of {args.rounds} rounds of {args.calls} calls, uncompiled")
    for name, runs in found.items():
        steps, refinements = runs[0]["steps"], runs[0]["refinements"]
        print(
            f"  march of {steps[0]} + {steps[1]} steps ({'default' if name == 'default' else 'fewer'}):"
            f" {medians[name] * 1e3:6.3f} ms, {refinements} refinements"
        )
    default, fewer = medians["default"], medians[args.fewer]
    print(
        f"  ratio default / fewer: {default / fewer:.3f}"
        f"  (the default's extra steps: {1 - fewer / default:.1%} of a solve)"
    )


if __name__ == "__main__":
    main()
