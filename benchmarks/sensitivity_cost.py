"""Cost of the full sensitivities against a solve, in one run.

For every problem file of ``problems/``, the median time of ``solve`` and of ``sensitivities`` with
respect to every input (which includes its own solve), and their ratio.

    python benchmarks/sensitivity_cost.py [--repeats N]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from casadi_shock import load_problem, sensitivities, solve  # noqa: E402
from casadi_shock.problem.keys import input_keys  # noqa: E402


def median_time(function, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    problems = [load_problem(path) for path in sorted((ROOT / "problems").glob("*.toml"))]
    sensitivities(problems[0])  # builds the transcription and its derivative functions
    solves = [median_time(lambda: solve(problem), args.repeats) for problem in problems]
    full = [median_time(lambda: sensitivities(problem), args.repeats) for problem in problems]
    inputs = len(input_keys(problems[0]))
    print(f"{len(problems)} cases (problems/*.toml), median over cases of the median time per call")
    print(f"solve                                  {1e3 * statistics.median(solves):8.2f} ms")
    print(f"sensitivities, all {inputs} inputs (with solve) {1e3 * statistics.median(full):8.2f} ms")
    ratios = [f / s for f, s in zip(full, solves)]
    print(f"ratio, median (max) over cases         {statistics.median(ratios):8.2f} ({max(ratios):.2f})")


if __name__ == "__main__":
    main()
