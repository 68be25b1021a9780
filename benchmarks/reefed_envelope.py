"""Random reefed openings against the independent staged solver: every stage's fill time, force
maximum and its time, and the time per solve.

Each case is the G-11A reefed example with, drawn independently and uniformly: its line length
10-70 ft, reefed area ratio 0.03-0.3, cutter time 2-40 s, load 100-30,000 lbf (log-uniform),
snatch speed 60-350 ft/s and angle 0-135 deg (the ranges of the suite's property test). A case is
solved by ``cs.solve`` and by the reference (``tests/reference_solver.reference_staged``, rtol
1e-11); cutters that fire before the reefed stage fills are counted as refused by both. The
errors are relative, a time's by its stage's fill time (a hold's by the opening time). Each case
is solved again with the verification's tolerance at ``--baseline`` in the same process.

    python benchmarks/reefed_envelope.py [--cases N] [--seed S] [--baseline TOLERANCE]
"""

from __future__ import annotations

import argparse
import collections
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import casadi_shock as cs  # noqa: E402
from tests.conftest import G11A_REEFED, reefed_reference  # noqa: E402

#: The inputs drawn, in order.
KEYS = (
    "reefing.1.line_length",
    "reefing.1.area_ratio",
    "reefing.1.cutter_time",
    "load.weight",
    "deployment.velocity",
    "deployment.angle",
)


def random_case(example: cs.Problem, rng: np.random.Generator) -> cs.Problem:
    weight = math.exp(rng.uniform(math.log(100.0), math.log(30000.0)))
    values = (
        rng.uniform(10.0, 70.0),
        rng.uniform(0.03, 0.3),
        rng.uniform(2.0, 40.0),
        weight,
        rng.uniform(60.0, 350.0),
        rng.uniform(0.0, 135.0),
    )
    return example.with_values(dict(zip(KEYS, values)))


def stage_error(solution: cs.Solution, truth: dict) -> float:
    """The largest error of any stage's fill time, force maximum and its time."""
    worst = 0.0
    for found, expected in zip(solution.stages, truth["stages"]):
        clock = expected["filling_time"] or truth["stages"][-1]["end"]
        if expected["filling_time"] is not None:
            worst = max(worst, abs(found.filling_time / expected["filling_time"] - 1))
        worst = max(worst, abs(found.max_force / expected["max_force"] - 1))
        worst = max(worst, abs(found.time_of_max_force - expected["time_of_max_force"]) / clock)
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=100)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--baseline", type=float, default=1e-6)
    args = parser.parse_args()
    warnings.simplefilter("ignore", cs.ValidityWarning)
    loose = cs.SolveOptions(verification=cs.VerificationOptions(tolerance=args.baseline))
    example = cs.load_problem(G11A_REEFED)
    rng = np.random.default_rng(args.seed)
    counts: collections.Counter = collections.Counter()
    errors, baseline_errors, times, examples = [], [], [], {}
    for _ in range(args.cases):
        try:
            case = random_case(example, rng)
        except cs.ProblemError as error:  # a line never taut, say: bad input, not a solve
            counts["bad input: " + str(error).split(":")[0]] += 1
            continue
        try:
            truth = reefed_reference(case, rtol=1e-11)
        except (ValueError, ArithmeticError):
            truth = None
        start = time.perf_counter()
        try:
            solution = cs.solve(case)
        except cs.CasadiShockError as error:
            kind = str(error).split(" (")[0].split(":")[0]
            if truth:
                counts[f"refused with a reference: {kind}"] += 1
                examples.setdefault(kind, (case, str(error)[:300]))
            else:
                counts[f"refused by both: {kind}"] += 1
            continue
        times.append(time.perf_counter() - start)
        if truth is None:
            counts["solved where the reference found none"] += 1
            continue
        counts["solved"] += 1
        errors.append(stage_error(solution, truth))
        baseline_errors.append(stage_error(cs.solve(case, options=loose), truth))
    print(f"{args.cases} random reefed openings (seed {args.seed})")
    for kind, count in sorted(counts.items()):
        print(f"  {count:6d}  {kind}")
    if errors:
        errors, baseline_errors = np.array(errors), np.array(baseline_errors)
        tolerance = cs.VerificationOptions().tolerance
        print(
            f"worst stage error against the reference: {errors.max():.1e} at the default tolerance"
            f" ({tolerance:g}), {int((errors > 1e-7).sum())} above 1e-7; {baseline_errors.max():.1e} at"
            f" {args.baseline:g}, {int((baseline_errors > 1e-7).sum())} above 1e-7"
        )
        print(f"median time per solve {1e3 * np.median(times):.1f} ms, mean {1e3 * np.mean(times):.1f} ms")
    for kind, (case, message) in examples.items():
        inputs = ", ".join(f"{key} {case.value(key):.6g}" for key in KEYS)
        print(f"example refused with a reference ({kind}): {inputs}: {message}")


if __name__ == "__main__":
    main()
