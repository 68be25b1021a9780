"""Random cases over a wide envelope: how many are solved, how many refused and why, against the
independent reference solver of the test suite, and the time per case.

Each case draws, independently and uniformly (log-uniformly where marked):
D_o 1-200 ft (log), surface loading W/S_o 0.01-5 lb/ft^2 (log), v_s 15-700 ft/s (log), angle
0-180 deg, density 0.0003-0.0025 slug/ft^3, line length 0.5-2 D_o, parachute weight 0-100% and
suspension weight 0-50% of the load's, load drag area 0-2 S_o, and one of the published
combinations. A case is "refused with a solution" where casadi-shock raises a SolverError but the
reference (DOP853 with brentq on a bracket of t_f) finds a filling time.

Each solved case is solved again with the verification's tolerance at ``--baseline`` (1e-6 by
default) in the same process: the worst errors and times of both, and how many cases the default
tolerance refined further, say what the default costs.

    python benchmarks/envelope.py [--cases N] [--seed S] [--baseline TOLERANCE]
"""

from __future__ import annotations

import argparse
import collections
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import casadi_shock as cs  # noqa: E402
from casadi_shock.physics.published import COMBINATIONS  # noqa: E402
from tests.conftest import envelope_problem, reference_case  # noqa: E402
from tests.reference_solver import reference_solve  # noqa: E402


def random_problem(rng: np.random.Generator) -> cs.Problem:
    """One case of the envelope (may be bad input: a line too short for the canopy's shape)."""

    def log_uniform(low: float, high: float) -> float:
        return float(math.exp(rng.uniform(math.log(low), math.log(high))))

    return envelope_problem(
        diameter=log_uniform(1.0, 200.0),
        loading=log_uniform(0.01, 5.0),
        lines=float(rng.uniform(0.5, 2.0)),
        chute=float(rng.uniform(0, 1.0)),
        suspension=float(rng.uniform(0, 0.5)),
        drag=float(rng.uniform(0, 2.0)),
        velocity=log_uniform(15.0, 700.0),
        angle=float(rng.uniform(0.0, 180.0)),
        density=float(rng.uniform(0.0003, 0.0025)),
        combination=int(rng.choice(sorted(COMBINATIONS))),
    )


def reason(error: Exception) -> str:
    text = str(error)
    if "stalls" in text:
        return "no filling time: the load stalls"
    if "no filling time" in text:
        return "no filling time: the inflow falls short"
    return "no verified solution: " + text.split("(")[0].strip()


def error_of(solution: cs.Solution, truth: dict) -> float:
    """The largest relative error of t_f and F_max, and of the time of F_max by t_f."""
    return max(
        abs(solution.filling_time / truth["filling_time"] - 1),
        abs(solution.max_force / truth["max_force"] - 1),
        abs(solution.time_of_max_force - truth["time_of_max_force"]) / truth["filling_time"],
    )


def against_baseline(
    problem: cs.Problem, solution: cs.Solution, truth: dict, loose: cs.SolveOptions
) -> tuple[float, float, float, float, bool] | None:
    """A solved case again, warm, at the default tolerance and at the baseline's: (error by the
    default, by the baseline, time of each, refined further by the default)."""
    start = time.perf_counter()
    try:
        baseline = cs.solve(problem, options=loose)
    except cs.SolverError:
        return None
    middle = time.perf_counter()
    cs.solve(problem)
    end = time.perf_counter()
    further = solution.solver.refinements > baseline.solver.refinements
    return error_of(solution, truth), error_of(baseline, truth), end - middle, middle - start, further


def print_baseline(compared: np.ndarray, baseline: float) -> None:
    default_errors, baseline_errors, default_times, baseline_times, further = compared.T
    tolerance = cs.VerificationOptions().tolerance
    print(
        f"verified to {tolerance:g} (the default) against {baseline:g}, each warm, {len(compared)} cases:"
        f" worst error {default_errors.max():.1e} against {baseline_errors.max():.1e},"
        f" {int((default_errors > 1e-7).sum())} against {int((baseline_errors > 1e-7).sum())} above 1e-7;"
        f" {int(further.sum())} cases refined further; mean time {1e3 * default_times.mean():.1f} ms"
        f" against {1e3 * baseline_times.mean():.1f} ms ({default_times.mean() / baseline_times.mean():.2f}"
        f" times), median {1e3 * np.median(default_times):.1f} ms"
        f" against {1e3 * np.median(baseline_times):.1f} ms"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--baseline", type=float, default=1e-6)
    args = parser.parse_args()
    loose = cs.SolveOptions(verification=cs.VerificationOptions(tolerance=args.baseline))
    rng = np.random.default_rng(args.seed)
    counts: collections.Counter = collections.Counter()
    errors, times, examples = [], [], {}
    compared: list[tuple[float, float, float, float, bool]] = []
    for _ in range(args.cases):
        try:
            problem = random_problem(rng)
        except cs.ProblemError as error:
            counts["bad input: " + str(error).split(":")[0]] += 1
            continue
        try:
            truth = reference_solve(reference_case(problem.parameters()), rtol=1e-11)
        except (ValueError, ArithmeticError):
            truth = None
        start = time.perf_counter()
        try:
            solution = cs.solve(problem)
        except cs.SolverError as error:
            times.append(time.perf_counter() - start)
            kind = reason(error)
            counts[("refused with a solution: " if truth else "refused: ") + kind] += 1
            if truth:
                examples.setdefault(kind, problem)
            continue
        times.append(time.perf_counter() - start)
        if truth is None:
            counts["solved where the reference found no filling time"] += 1
            continue
        counts["solved"] += 1
        errors.append(error_of(solution, truth))
        found = against_baseline(problem, solution, truth, loose)
        if found is not None:
            compared.append(found)
    print(f"{args.cases} random cases over the envelope (seed {args.seed})")
    for kind, count in sorted(counts.items()):
        print(f"  {count:6d}  {kind}")
    if errors:
        print(
            f"worst error of the solved against the reference (t_f, F_max, its time / t_f): {max(errors):.1e}"
        )
        print(f"median time per solve {1e3 * np.median(times):.1f} ms, mean {1e3 * np.mean(times):.1f} ms")
    if compared:
        print_baseline(np.array(compared), args.baseline)
    for kind, problem in examples.items():
        print(f"example refused with a solution ({kind}): {problem}")


if __name__ == "__main__":
    main()
