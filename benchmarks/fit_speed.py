"""Time of a fit of the area polynomial to a 2,000-sample force trace, first and later fits.

The trace is made by the solver from the Test 44 area on the G-12D, with 50 lbf of noise; the
fit starts from combination 11's area (as ``tests/test_fitting.py``). A fit's two IPOPT problems
are built once per shape (discretisation, degree, slots per interval) with the trace as
parameters: the first fit in a process builds them, which is what every fit cost before they
were kept, and each later fit of the same shape (here: other noise) reuses them. Prints the
median of each, their ratio, and where a later fit spends its time.

    python benchmarks/fit_speed.py [--repeats N] [--samples N]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import casadi_shock as cs  # noqa: E402
from casadi_shock.analysis.fitting import fit as fit_module  # noqa: E402
from casadi_shock.analysis.fitting import fit_area  # noqa: E402
from casadi_shock.analysis.fitting.options import FIT_COLLOCATION  # noqa: E402
from casadi_shock.physics import equations  # noqa: E402
from casadi_shock.physics.published import COMBINATIONS  # noqa: E402
from casadi_shock.problem.measurements import Trace  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="later fits timed")
    parser.add_argument("--samples", type=int, default=2000, help="samples of the trace")
    args = parser.parse_args()

    problem = cs.load_problem(ROOT / "problems" / "g12d-64ft-205fps.toml").with_combination(4)
    steady = equations.area_ratio(problem.parameters(), 1.0)
    problem = dataclasses.replace(problem, model=cs.ModelConstants(steady_area_ratio=steady))
    truth = cs.solve(problem, FIT_COLLOCATION)
    time_ = np.linspace(0.0, 1.2 * truth.filling_time, args.samples)
    # a record runs on past full inflation: the open canopy's force
    clean = cs.solve(problem, FIT_COLLOCATION, until=float(time_[-1])).history_at(time=time_).force
    start = dataclasses.replace(
        problem, inflation=cs.Inflation(area=COMBINATIONS[11].area, inflow=COMBINATIONS[4].inflow)
    )
    rng = np.random.default_rng(2)

    def one_fit() -> tuple[float, cs.AreaFit]:
        trace = Trace(time_, clean + rng.normal(0.0, 50.0, time_.size))
        began = time.perf_counter()
        fit = fit_area(start, trace, degree=7)
        return time.perf_counter() - began, fit

    first, fit = one_fit()
    later = []
    ipopt = []
    original = fit_module._minimise

    def counted(*arguments):
        began = time.perf_counter()
        out = original(*arguments)
        ipopt[-1] += time.perf_counter() - began
        return out

    fit_module._minimise = counted
    for _ in range(args.repeats):
        ipopt.append(0.0)
        seconds, fit = one_fit()
        later.append(seconds)
    fit_module._minimise = original
    median = statistics.median(later)
    print(f"fit of the area (degree 7) to a {args.samples}-sample trace, t_f {fit.filling_time:.6g} s")
    print(f"  first fit (builds the NLPs, as every fit did before): {first:8.3f} s")
    print(f"  later fit, median of {args.repeats}:                      {median:8.3f} s")
    print(f"    of which IPOPT (both stages, all rounds):          {statistics.median(ipopt):8.3f} s")
    print(f"  first / later: {first / median:.1f}x")


if __name__ == "__main__":
    main()
