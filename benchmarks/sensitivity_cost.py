"""Cost of the full sensitivities against a solve, in one run.

For every problem file of ``problems/``, the median time of ``solve`` and of ``sensitivities`` with
respect to every input (which includes its own solve), and their ratio. Beside it, taking turns
with it in this run, the path before for an unreefed problem: the scalar results' derivatives
from the whole of dw/dp (one solve per parameter), where ``sensitivities`` solves the transposed
equations for the four scalars of w they need (and makes dw/dp only for the force history).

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
from casadi_shock.analysis.sensitivity import sensitivities_at, state_derivatives  # noqa: E402
from casadi_shock.problem.keys import input_keys  # noqa: E402
from casadi_shock.solver.single import collocate  # noqa: E402


def whole_dw_dp(problem) -> None:
    """The path before: the solve, all of dw/dp, and the results' derivatives from it."""
    found = collocate(problem.parameters())
    sensitivities_at(problem, found, input_keys(problem), state_derivatives(found))


def median_times(functions: list, repeats: int) -> list[float]:
    """Each function's median time per call, the functions called in turn (this machine's speed
    moves from minute to minute: each ratio is then of calls made side by side)."""
    times = [[] for _ in functions]
    for _ in range(repeats):
        for function, kept in zip(functions, times):
            start = time.perf_counter()
            function()
            kept.append(time.perf_counter() - start)
    return [statistics.median(kept) for kept in times]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    problems = [load_problem(path) for path in sorted((ROOT / "problems").glob("*.toml"))]
    sensitivities(problems[0], coefficients=True)  # builds the transcription and its derivative functions
    solves, full, before, ratios, ratios_before = [], [], [], [], []
    for problem in problems:
        tasks = [lambda: solve(problem), lambda: sensitivities(problem, coefficients=True)]
        if not problem.reefing:
            tasks.append(lambda: whole_dw_dp(problem))
        medians = median_times(tasks, args.repeats)
        solves.append(medians[0])
        full.append(medians[1])
        ratios.append(full[-1] / solves[-1])
        if not problem.reefing:
            before.append(medians[2])
            ratios_before.append(before[-1] / solves[-1])
    inputs = len(input_keys(problems[0]))
    print(f"{len(problems)} cases (problems/*.toml), median over cases of the median time per call")
    print(f"solve                                  {1e3 * statistics.median(solves):8.2f} ms")
    print(f"sensitivities, all {inputs} inputs (with solve) {1e3 * statistics.median(full):8.2f} ms")
    print(f"ratio, median (max) over cases         {statistics.median(ratios):8.2f} ({max(ratios):.2f})")
    print(f"the path before (whole dw/dp), unreefed {1e3 * statistics.median(before):7.2f} ms")
    print(
        f"its ratio, median (max) over them      {statistics.median(ratios_before):8.2f}"
        f" ({max(ratios_before):.2f})"
    )


if __name__ == "__main__":
    main()
