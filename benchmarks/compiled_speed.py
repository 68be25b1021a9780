"""Solves, sensitivities and a batch with the compiled cache, beside CasADi's virtual machine.

``casadi-shock compile`` first compiles, into a new temporary cache, the Functions of the report's
(unreefed) problem files; its wall time is printed. Then new processes take turns, the cache
off and on (``--rounds`` of each): each times warm single solves of every problem (the median
over the problems of the median of ``--repeats`` solves), the sensitivities of all inputs with
their solve (as a ratio to the solve; the median over the problems) and a sweep of ``--side`` x
``--side`` speeds and load weights of the G-12D by the batch fast path, and prints t_f and
F_max, whose largest relative difference between the two is printed too.

    python benchmarks/compiled_speed.py [--rounds N] [--repeats N] [--side N]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CHILD = """
import json, statistics, sys, time
import numpy as np
sys.path.insert(0, {root!r})
from casadi_shock import load_problem, sensitivities, solve
from casadi_shock.numerics import compiled
from casadi_shock.solver.options import BatchOptions, SolveOptions
from casadi_shock.studies import sweep
from tests.conftest import PROBLEM_FILES
problems = [load_problem(path) for path in PROBLEM_FILES]
def median_time(task):
    task()  # builds
    times = []
    for _ in range({repeats}):
        began = time.perf_counter()
        task()
        times.append(time.perf_counter() - began)
    return statistics.median(times)
medians, ratios, results = [], [], []
for problem in problems:
    medians.append(median_time(lambda: solve(problem)))
    ratios.append(median_time(lambda: sensitivities(problem, coefficients=True)) / medians[-1])
    solution = solve(problem)
    results += [solution.filling_time, solution.max_force]
g12d = load_problem({root!r} + "/problems/g12d-64ft-205fps.toml")
vary = {{
    "deployment.velocity": np.linspace(150, 260, {side}),
    "load.weight": np.linspace(1800, 2600, {side}),
}}
fast = SolveOptions(batch=BatchOptions(single_solves_below=0))
sweep(g12d, {{key: values[:4] for key, values in vary.items()}}, progress=False, options=fast)  # builds it
began = time.perf_counter()
table = sweep(g12d, vary, progress=False)
rate = len(table) / (time.perf_counter() - began)
results += list(table.results["filling_time"]) + list(table.results["max_force"])
loaded = sum(found is not None for found in compiled._loaded.values())
print(json.dumps({{
    "solve": statistics.median(medians),
    "sensitivities": statistics.median(ratios),
    "rate": rate,
    "results": results,
    "loaded": loaded,
}}))
"""


def child(cache: str, args: argparse.Namespace) -> dict:
    script = CHILD.format(root=str(ROOT), repeats=args.repeats, side=args.side)
    env = {**os.environ, "CASADI_SHOCK_CACHE": cache}
    done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3, help="processes of each kind, taking turns")
    parser.add_argument("--repeats", type=int, default=20, help="timed warm solves per problem")
    parser.add_argument("--side", type=int, default=40, help="sweep points per input (cases: side^2)")
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    from tests.conftest import PROBLEM_FILES

    with tempfile.TemporaryDirectory() as folder:
        env = {**os.environ, "CASADI_SHOCK_CACHE": folder}
        began = time.perf_counter()
        command = [sys.executable, "-m", "casadi_shock.cli", "compile", *map(str, PROBLEM_FILES)]
        subprocess.run(command, env=env, check=True, capture_output=True)
        compile_time = time.perf_counter() - began
        size = sum(path.stat().st_size for path in Path(folder).glob("*.so"))
        count = len(list(Path(folder).glob("*.so")))
        runs: dict[str, list[dict]] = {"off": [], folder: []}
        for _ in range(args.rounds):
            for cache in runs:
                runs[cache].append(child(cache, args))
    plain, fast = runs["off"], runs[folder]
    print(f"casadi-shock compile of {len(PROBLEM_FILES)} problem files: {compile_time:.1f} s wall,")
    print(f"  {count} libraries, {size / 1e6:.1f} MB; each process below loaded {fast[0]['loaded']} of them")
    print(f"{'':34s} {'virtual machine':>16s} {'compiled':>10s} {'ratio':>7s}")
    for label, key, unit, scale in (
        ("warm single solve (median)", "solve", "ms", 1e3),
        ("all sensitivities with the solve", "sensitivities", "solves", 1.0),
        (f"batch sweep of {args.side**2} cases", "rate", "cases/s", 1.0),
    ):
        a = statistics.median(run[key] for run in plain) * scale
        b = statistics.median(run[key] for run in fast) * scale
        ratio = {"rate": f"{b / a:6.2f}x", "solve": f"{a / b:6.2f}x"}.get(key, "")  # a ratio already
        print(f"{label + ' [' + unit + ']':34s} {a:16.2f} {b:10.2f} {ratio}")
        spread = ", ".join(f"{one[key] * scale:.2f}/{two[key] * scale:.2f}" for one, two in zip(plain, fast))
        print(f"  each round (virtual machine/compiled): {spread}")
    worst = max(abs(x / y - 1) for x, y in zip(fast[0]["results"], plain[0]["results"]) if y)
    print(f"largest relative difference of t_f and F_max, compiled against the virtual machine: {worst:.1e}")


if __name__ == "__main__":
    main()
