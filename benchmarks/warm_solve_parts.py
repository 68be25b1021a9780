"""Where a warm single solve's time goes: IPOPT's call by its iterations, and the solve's other parts.

For a problem file (default: the G-12D at 205 ft/s), in one process, taking turns round after
round: the whole warm ``solve``; IPOPT's call (``solve_nlp``) from the solution itself (0
iterations: IPOPT's per-call cost), from the transcription's guess (the solve's own start), and
from a start ten times as far from the solution; and the solve's other parts, each on its own:
the guess, the verification's march of Eq 27 and v(1), the peak search, the step from that
march that checks F_max, and the Solution. Each row prints the median over the rounds of the median of
``--calls`` calls, and IPOPT's iterations where it is IPOPT.

    python benchmarks/warm_solve_parts.py [--problem FILE] [--rounds N] [--calls N]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from casadi_shock import load_problem, solve  # noqa: E402
from casadi_shock.numerics.buffers import evaluate  # noqa: E402
from casadi_shock.numerics.guess import initial_guess  # noqa: E402
from casadi_shock.numerics.peaks import locate_peak  # noqa: E402
from casadi_shock.solver.ipopt import solve_nlp  # noqa: E402
from casadi_shock.solver.peak_check import verify_peak  # noqa: E402
from casadi_shock.solver.single import collocate, solution_of  # noqa: E402
from casadi_shock.solver.verification import verify  # noqa: E402


def median_call(task, calls: int) -> float:
    times = []
    for _ in range(calls):
        began = time.perf_counter()
        task()
        times.append(time.perf_counter() - began)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problem", type=Path, default=ROOT / "problems" / "g12d-64ft-205fps.toml")
    parser.add_argument("--rounds", type=int, default=7, help="rounds, each part in turn")
    parser.add_argument("--calls", type=int, default=50, help="calls of each part per round")
    args = parser.parse_args()
    problem = load_problem(args.problem)
    found = collocate(problem.parameters())
    tr, p, w = found.transcription, found.p, found.w
    n = tr.n_variables
    guess = evaluate(initial_guess(tr), p)[0]
    farther = w + 10 * (guess - w)
    peak, at_end = found.peak, found.peak_stage.held
    tf, final = float(w[0]), float(tr.final_velocity(w, p))
    marched = verify(p, tf, final).march
    parts = {
        "warm solve (all of it)": lambda: solve(problem),
        "IPOPT from the solution": lambda: solve_nlp(tr, p, None, start=w),
        "IPOPT from the guess": lambda: solve_nlp(tr, p, None, start=guess),
        "IPOPT from 10 x farther": lambda: solve_nlp(tr, p, None, start=farther),
        "the guess": lambda: evaluate(initial_guess(tr), p),
        "the verification's march": lambda: verify(p, tf, final),
        "the peak search": lambda: locate_peak(tr, w, p),
        "the peak's step": lambda: verify_peak(p, tf, peak.T, peak.phase, peak.force, at_end, march=marched),
        "the Solution": lambda: solution_of(found, problem.units),
    }
    iterations = {
        "IPOPT from the solution": solve_nlp(tr, p, None, start=w)[1]["iter_count"],
        "IPOPT from the guess": solve_nlp(tr, p, None, start=guess)[1]["iter_count"],
        "IPOPT from 10 x farther": solve_nlp(tr, p, None, start=farther)[1]["iter_count"],
    }
    for task in parts.values():  # warm: every Function and buffer built
        task()
    times = {name: [] for name in parts}
    for _ in range(args.rounds):
        for name, task in parts.items():
            times[name].append(median_call(task, args.calls))
    print(f"{args.problem.name}: {n} unknowns, medians of {args.rounds} rounds of {args.calls} calls")
    print(f"{'part':28s} {'time [ms]':>10s}  IPOPT's iterations")
    for name in parts:
        count = iterations.get(name)
        print(f"{name:28s} {1e3 * statistics.median(times[name]):10.3f}  {'' if count is None else count}")
    ipopt = statistics.median(times["IPOPT from the guess"])
    others = sum(statistics.median(times[name]) for name in list(parts)[4:])
    print(f"IPOPT's call from the guess and the other parts: {1e3 * ipopt:.3f} + {1e3 * others:.3f} ms")


if __name__ == "__main__":
    main()
