"""Time of a calibration by the one IPOPT problem beside the least-squares search, same process.

Three calibrations: the 28 ft series (three tests) with the parachute's weight and the snatch
altitude unknown, from F_max and t_f made by the solver at known values with 2% noise; the report's
3 ft series with the canopy's weight and the snatch angle unknown, from its measured values (the
README's example); and the G-12D's altitude from a 400 Hz force trace with noise. Each is timed
by both methods (``ipopt``: every test's collocation inside one IPOPT problem; ``least-squares``:
scipy's search on the verified solves with exact Jacobians), median of the repeats, and the
estimates and their costs are compared. The one problem is built once per shape (the tests'
discretisations, the unknowns, the measurements, the maximum's interval, the trace's slots):
"first" is the first calibration's time, which builds it.

    python benchmarks/calibration_speed.py [--repeats N]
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

PROBLEMS = ROOT / "problems"


def series_28ft() -> tuple[list[cs.Problem], dict, dict]:
    truth = {"parachute.weight": 12.0, "deployment.altitude": 3000.0}
    rng = np.random.default_rng(7)
    problems = []
    for name in ("c9-28ft-test01-225fps", "c9-28ft-test09-306fps", "c9-28ft-test44-255fps"):
        problem = cs.load_problem(PROBLEMS / f"{name}.toml")
        found = cs.solve(problem.with_values(truth))
        force, fill = (v * (1 + 0.02 * rng.standard_normal()) for v in (found.max_force, found.filling_time))
        problems.append(
            dataclasses.replace(problem, measured=cs.Measured(max_force=force, filling_time=fill))
        )
    return problems, {"parachute.weight": (0.0, 60.0), "deployment.altitude": (0.0, 8000.0)}, {}


def series_3ft() -> tuple[list[cs.Problem], dict, dict]:
    names = ("model-3ft-test02-50fps", "model-3ft-test06-70fps", "model-3ft-test10-85fps")
    problems = [cs.load_problem(PROBLEMS / f"{name}.toml") for name in names]
    return problems, {"parachute.weight": (0.0, 2.0), "deployment.angle": (0.0, 180.0)}, {}


def trace_g12d() -> tuple[list[cs.Problem], dict, dict]:
    problem = cs.load_problem(PROBLEMS / "g12d-64ft-205fps.toml")
    truth = problem.with_value("deployment.altitude", 2500.0)
    time_ = np.arange(0.0, 1.2 * cs.solve(truth).filling_time, 1 / 400)
    # a record runs on past full inflation: the open canopy's force
    force = cs.solve(truth, until=float(time_[-1])).history_at(time=time_).force
    trace = cs.Trace(time_, force + np.random.default_rng(3).normal(0.0, 20.0, time_.size))
    unmeasured = dataclasses.replace(
        problem.with_value("deployment.altitude", 1000.0), measured=cs.Measured()
    )
    return [unmeasured], {"deployment.altitude": (0.0, 6000.0)}, {"traces": [trace], "uncertainty": 0.01}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="calibrations timed per method")
    args = parser.parse_args()
    cs.solve(PROBLEMS / "g12d-64ft-205fps.toml")  # the solver's own first build is not timed
    columns = ("first s", "ipopt s", "l-sq s", "ratio", "max rel diff", "cost ipopt/l-sq - 1", "iter/evals")
    widths = (8, 8, 8, 6, 13, 20, 11)
    print(f"{'calibration':32s} " + " ".join(f"{c:>{w}s}" for c, w in zip(columns, widths)))
    for label, make in (
        ("28 ft series, weight + altitude", series_28ft),
        ("3 ft series, weight + angle", series_3ft),
        ("G-12D altitude, 400 Hz trace", trace_g12d),
    ):
        problems, unknowns, options = make()
        timed, found, first = {}, {}, None
        for method in ("ipopt", "least-squares"):
            times = []
            for _ in range(args.repeats + (method == "ipopt")):
                began = time.perf_counter()
                found[method] = cs.calibrate(problems, unknowns, method=method, **options)
                times.append(time.perf_counter() - began)
            if method == "ipopt":  # the first builds the problem's shape; later ones reuse it
                first = times.pop(0)
            timed[method] = statistics.median(times)
        one, search = found["ipopt"], found["least-squares"]
        differences = [abs(one.values[k] / search.values[k] - 1) for k in one.values]
        print(
            f"{label:32s} {first:8.3f} {timed['ipopt']:8.3f} {timed['least-squares']:8.3f}"
            f" {timed['ipopt'] / timed['least-squares']:6.2f} {max(differences):13.1e}"
            f" {one.cost / search.cost - 1:20.1e} {one.evaluations:5d}/{search.evaluations:<5d}"
        )


if __name__ == "__main__":
    main()
