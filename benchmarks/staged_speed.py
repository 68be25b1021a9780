"""The cost of a reefed (staged) solve beside an unreefed one, in one run.

Each case is a reefed opening of ``problems/`` or a variant of it (other cutter times, two
lines, tethered); its baseline is the same problem without its ``[[reefing]]`` tables. Both are
timed warm (their transcriptions built before timing), and the independent scipy solver of the
tests (``tests/reference_solver.reference_staged``, rtol 1e-10) is timed on the staged case too.
Each row prints the median times, the staged solve's worst relative error in every stage's fill
time and force maximum against the reference at rtol 1e-12, and the ratios. The first (cold)
staged solve's time, which builds the staged transcription, IPOPT and the integrators, is
printed once. Last, a sweep of snatch speeds by the batch fast path (built by a first sweep),
reefed and unreefed, and the reefed cases solved one by one in a loop; time per case of each.

    python benchmarks/staged_speed.py [--repeats N]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from benchmarks.solve_speed import timed  # noqa: E402
from casadi_shock import load_problem, solve, sweep  # noqa: E402
from casadi_shock.problem.sections import Load, Reefing  # noqa: E402
from casadi_shock.solver.options import BatchOptions, SolveOptions  # noqa: E402
from tests.conftest import REEFED_FILES  # noqa: E402
from tests.conftest import reefed_reference as reference_of  # noqa: E402


def cases() -> dict:
    example = load_problem(REEFED_FILES[0])
    two = (Reefing(40.0, 0.06, 5.0, number=1), Reefing(70.0, 0.16, 8.0, number=2))
    return {
        "example (t_c 6 s)": example,
        "cutters at 5 s": example.with_value("reefing.1.cutter_time", 5.0),
        "cutters at 8 s": example.with_value("reefing.1.cutter_time", 8.0),
        "two lines": dataclasses.replace(example, reefing=two),
        "tethered": dataclasses.replace(example, load=Load(tethered=True)),
    }


def worst_error(solution, reference) -> float:
    errors = [abs(solution.max_force / reference["max_force"] - 1)]
    for found, expected in zip(solution.stages, reference["stages"]):
        errors.append(abs(found.max_force / expected["max_force"] - 1))
        if expected["filling_time"] is not None:
            errors.append(abs(found.filling_time / expected["filling_time"] - 1))
    return max(errors)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10, help="timed solves per case")
    parser.add_argument("--sweep", type=int, default=40, help="cases of the sweep")
    args = parser.parse_args()
    chosen = cases()
    start = time.perf_counter()
    solve(chosen["example (t_c 6 s)"])
    print(f"first staged solve (builds the staged transcription): {time.perf_counter() - start:.2f} s")
    print(
        f"{'case':20s} {'unreefed [ms]':>14s} {'staged [ms]':>12s} {'ratio':>6s} {'reference [ms]':>15s}"
        f" {'ratio':>6s} {'worst rel. error':>17s}"
    )
    for name, problem in chosen.items():
        unreefed = dataclasses.replace(problem, reefing=())
        solve(unreefed), solve(problem)  # warm
        base, _ = timed(lambda: solve(unreefed), args.repeats)
        staged, solution = timed(lambda: solve(problem), args.repeats)
        reference_time, _ = timed(lambda: reference_of(problem, rtol=1e-10), max(1, args.repeats // 5))
        error = worst_error(solution, reference_of(problem))
        print(
            f"{name:20s} {1e3 * base:14.1f} {1e3 * staged:12.1f} {staged / base:6.1f}"
            f" {1e3 * reference_time:15.1f} {reference_time / staged:6.1f} {error:17.1e}"
        )
    sweeps(chosen["example (t_c 6 s)"], np.linspace(150.0, 220.0, args.sweep))


def sweeps(example, speeds: np.ndarray) -> None:
    """Time per case of sweeps of ``speeds`` by the fast path, reefed and not, and of the reefed
    cases solved in a loop."""
    fast = SolveOptions(batch=BatchOptions(single_solves_below=0))  # the fast path for every sweep
    per_case = {}
    for label, problem in (
        ("unreefed, fast path", dataclasses.replace(example, reefing=())),
        ("reefed, fast path", example),
    ):
        sweep(problem, {"deployment.velocity": speeds[::4]}, progress=False, options=fast)  # builds it
        start = time.perf_counter()
        table = sweep(problem, {"deployment.velocity": speeds}, progress=False, options=fast)
        per_case[label] = (time.perf_counter() - start) / len(table)
        print(f"sweep of {len(table)} speeds, {label}: {1e3 * per_case[label]:.1f} ms per case")
    cases = [example.with_value("deployment.velocity", float(v)) for v in speeds]
    start = time.perf_counter()
    for case in cases:
        solve(case)
    per_case["reefed, single solves"] = (time.perf_counter() - start) / len(cases)
    print(
        f"the same reefed cases solved one by one: {1e3 * per_case['reefed, single solves']:.1f} ms per case"
    )
    fast = per_case["reefed, fast path"]
    print(
        f"a reefed sweep takes {fast / per_case['unreefed, fast path']:.1f} times as long per case as an"
        f" unreefed one; its fast path is {per_case['reefed, single solves'] / fast:.1f} times as fast as"
        " single solves"
    )


if __name__ == "__main__":
    main()
