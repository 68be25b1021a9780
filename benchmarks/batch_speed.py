"""Cases per second of a sweep: the batch fast path, single solves in a loop, the scipy reference.

A 100 x 100 grid of snatch velocity and load weight on the G-12D problem, all in one run: the
batch path on every case (its chunks side by side on the process's threads, as sweeps run, and
one chunk at a time with its mapped calls on those threads), single solves (IPOPT) and the
reference solver on evenly spaced subsets. The batch path's worst relative difference from the
single solves on that subset is printed too, with how many cases the fast path handed to IPOPT
and how many verifications CVODES had to decide. A Monte Carlo dispersion of as many cases
(speed, weight and altitude) follows. Both are timed beside the path before the batch's cases
became columns of parameter vectors (a Problem made by ``with_values`` for every case), taking
turns, with the same results to the last bit.

    python benchmarks/batch_speed.py [--side N] [--rounds R]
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
from casadi_shock.errors import ProblemError  # noqa: E402
from casadi_shock.solver import batch  # noqa: E402
from casadi_shock.solver.case_result import CaseResult  # noqa: E402
from casadi_shock.solver.options import BatchOptions, SolveOptions  # noqa: E402
from casadi_shock.studies import monte_carlo, runner, sweep  # noqa: E402
from tests.conftest import reference_case  # noqa: E402
from tests.reference_solver import reference_solve  # noqa: E402


def problem_per_case(chunk, collocation, options=None, batch_size=None, n_threads=None):
    """A chunk solved by the path before: each case a Problem (``with_values``), then the fast
    path of a list of problems (``solve_many``)."""
    problem, values = chunk
    count = len(next(iter(values.values())))
    built = []
    for i in range(count):
        try:
            built.append(problem.with_values({key: float(column[i]) for key, column in values.items()}))
        except ProblemError as error:
            built.append(CaseResult(status="bad input", reason=str(error)))
    valid = [case for case in built if not isinstance(case, CaseResult)]
    solved = iter(batch.solve_many(valid, collocation, batch_size, n_threads, options) if valid else [])
    return [case if isinstance(case, CaseResult) else next(solved) for case in built]


def timed_in_turns(study, rounds: int) -> tuple[float, float, object]:
    """Cases a second of a study by the columns and by a Problem per case, in turns (medians),
    and the columns' table; every table's results, statuses and solvers are the same to the
    last bit."""
    columns, per_case, tables = [], [], []
    for _ in range(rounds):
        for rates, chunk in ((columns, runner._solve_chunk), (per_case, problem_per_case)):
            kept, runner._solve_chunk = runner._solve_chunk, chunk
            start = time.perf_counter()
            tables.append(study())
            rates.append(len(tables[-1]) / (time.perf_counter() - start))
            runner._solve_chunk = kept
    for table in tables[1:]:
        for name, column in tables[0].results.items():
            assert np.array_equal(column, table.results[name], equal_nan=True), name
        for name in ("status", "reason", "solved_by", "verified_by"):
            assert np.array_equal(getattr(tables[0], name), getattr(table, name)), name
    return statistics.median(columns), statistics.median(per_case), tables[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--side", type=int, default=100, help="grid points per input (cases: side^2)")
    parser.add_argument("--rounds", type=int, default=3, help="timed studies per path, taken in turns")
    args = parser.parse_args()
    problem = load_problem(ROOT / "problems" / "g12d-64ft-205fps.toml")
    vary = {
        "deployment.velocity": np.linspace(150, 260, args.side),
        "load.weight": np.linspace(1800, 2600, args.side),
    }
    # the small warm-up batch builds the fast path the timed ones take
    fast = SolveOptions(batch=BatchOptions(single_solves_below=0))
    sweep(problem, {key: values[:4] for key, values in vary.items()}, progress=False, options=fast)
    solve(problem)  # and the single solve's IPOPT solver, built on its first call

    batch_rate, before_rate, table = timed_in_turns(lambda: sweep(problem, vary, progress=False), args.rounds)
    side_by_side = runner.threads
    runner.threads = lambda options=None: 1  # one chunk at a time; its mapped calls on batch.threads()
    start = time.perf_counter()
    in_turn = sweep(problem, vary, progress=False)
    in_turn_rate = len(in_turn) / (time.perf_counter() - start)
    runner.threads = side_by_side
    assert all(np.array_equal(in_turn.results[k], table.results[k]) for k in ("filling_time", "max_force"))

    subset = np.linspace(0, len(table) - 1, 200).astype(int)
    cases = [problem.with_values({key: float(table.inputs[key][i]) for key in vary}) for i in subset]
    start = time.perf_counter()
    singles = [solve(case) for case in cases]
    single_rate = len(cases) / (time.perf_counter() - start)
    worst = max(
        abs(table.results[name][i] / getattr(s, name) - 1)
        for i, s in zip(subset, singles)
        for name in ("filling_time", "max_force")
    )

    few = cases[::10]
    start = time.perf_counter()
    for case in few:
        reference_solve(reference_case(case.parameters()), rtol=1e-8)
    reference_rate = len(few) / (time.perf_counter() - start)

    print(f"sweep of {len(table)} cases ({int(table.ok().sum())} solved), G-12D, velocity x load weight")
    print(f"{'batch fast path':34s} {batch_rate:10.1f} cases/s   ({batch.threads()} threads)")
    for label, rate in (
        ("batch, a Problem per case (before)", before_rate),
        ("batch, one chunk at a time", in_turn_rate),
        ("single solves (IPOPT) in a loop", single_rate),
        ("scipy reference (rtol 1e-8)", reference_rate),
    ):
        print(f"{label:34s} {rate:10.1f} cases/s   batch is {batch_rate / rate:5.1f} times faster")
    print(f"worst relative difference, batch against single solves (t_f, F_max): {worst:.1e}")
    print(
        f"solved by IPOPT after the fast path: {int((table.solved_by == 'IPOPT').sum())};"
        f" verified by CVODES where DOP853 was not decisive: {int((table.verified_by == 'CVODES').sum())}"
    )

    dispersion = {
        "deployment.velocity": "normal(205, 10)",
        "load.weight": "normal(2200, 100)",
        "deployment.altitude": "uniform(0, 5000)",
    }
    mc_rate, mc_before, mc_table = timed_in_turns(
        lambda: (
            monte_carlo(
                problem, dispersion, samples=len(table), seed=1, progress=False, linearised=False
            ).table
        ),
        args.rounds,
    )
    print(
        f"{'Monte Carlo, batch fast path':34s} {mc_rate:10.1f} cases/s"
        f"   ({len(mc_table)} cases, {int(mc_table.ok().sum())} solved; {', '.join(dispersion)})"
    )
    label = "Monte Carlo, a Problem per case"
    print(f"{label:34s} {mc_before:10.1f} cases/s   batch is {mc_rate / mc_before:5.1f} times faster")


if __name__ == "__main__":
    main()
