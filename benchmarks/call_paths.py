"""What the way a CasADi Function is called costs a warm solve, in one process.

A warm solve calls about ten CasADi Functions besides IPOPT (the guess, the verification's marches,
the node forces, the peak refinement, ...). Each goes through a buffer of numpy arrays
(``numerics/buffers.py``), which each thread keeps per Function, with its sizes. The baseline is
the path before: a new buffer at every call, its sizes asked of the Function each time, and the
verification's marches called with DMs. Rounds alternate between the two on every unreefed problem
file; each prints the median time per solve, the ratio, and whether t_f, F_max and its time came
out the same to the last bit.

    python benchmarks/call_paths.py [--rounds N] [--solves N]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from casadi_shock import load_problem, solve  # noqa: E402
from casadi_shock.numerics import buffers  # noqa: E402
from casadi_shock.solver import verification  # noqa: E402

KEPT = buffers._buffer, verification.evaluate


def _new_buffer(function):
    """The path before: a buffer made, and its sizes asked, at every call."""
    sizes_in = tuple(function.nnz_in(i) for i in range(function.n_in()))
    sizes_out = tuple(function.nnz_out(i) for i in range(function.n_out()))
    return (*function.buffer(), sizes_in, sizes_out)


def _through_dms(function, *inputs):
    """The path before of the verification's marches: a call with DMs."""
    return [np.asarray(function(*inputs)).ravel()]


PATHS = {"kept buffers": KEPT, "the path before": (_new_buffer, _through_dms)}


def timed(problem, path, solves: int) -> tuple[float, tuple]:
    buffers._buffer, verification.evaluate = PATHS[path]
    began = time.perf_counter()
    for _ in range(solves):
        solution = solve(problem)
    elapsed = (time.perf_counter() - began) / solves
    buffers._buffer, verification.evaluate = KEPT
    return elapsed, (solution.filling_time, solution.max_force, solution.time_of_max_force)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=15, help="alternating rounds per problem")
    parser.add_argument("--solves", type=int, default=10, help="warm solves timed per round")
    args = parser.parse_args()
    print(f"{'problem':32s} {'kept buffers':>13s} {'path before':>12s} {'ratio':>6s}  same numbers")
    ratios = []
    for path in sorted((ROOT / "problems").glob("*.toml")):
        problem = load_problem(path)
        if problem.reefing:
            continue
        for name in PATHS:  # warm: every Function built, every buffer made
            timed(problem, name, 3)
        times = {name: [] for name in PATHS}
        results = {}
        for _ in range(args.rounds):
            for name in PATHS:
                elapsed, results[name] = timed(problem, name, args.solves)
                times[name].append(elapsed)
        kept, before = (statistics.median(times[name]) * 1e3 for name in PATHS)
        ratio = statistics.median(a / b for a, b in zip(*times.values()))
        ratios.append(ratio)
        same = results["kept buffers"] == results["the path before"]
        print(f"{path.stem:32s} {kept:10.3f} ms {before:9.3f} ms {ratio:6.3f}  {same}")
    print(f"median ratio over the problems (each the median of its rounds): {statistics.median(ratios):.3f}")


if __name__ == "__main__":
    main()
