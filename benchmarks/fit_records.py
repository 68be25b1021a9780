"""Fits of records as recorders give them, by the fit's full search beside its single start.

The records are made by the independent reference solver (tests/synthetic_records.py): the
G-12D, C-9 and G-11A with the Test 44 area, at 20 and 200 Hz, with 2-10% of the peak as noise,
from a load cell (with its zero offset) or an accelerometer on the load (free fall before
snatch), run on 1 s past full inflation, on clocks of their own: each is read with the snatch
found from the record, and fitted from combination 11's area. Two paths, in the same process:

- the single start: the problem's polynomials at degree 7, the origin as found (what a fit did
  before it tried several starts);
- the search: several starts, the degree chosen by BIC, the origin fitted.

For each record and path: whether a verified fit came back, how far its t_f lies from the
truth's in standard errors, its rms against the noise put in, and its wall time, cold (the first
fit of its shapes in the process) and warm (the same fit again).

    python benchmarks/fit_records.py [--records N]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import casadi_shock as cs  # noqa: E402
from casadi_shock.analysis.fitting import fit_area  # noqa: E402
from tests.synthetic_records import truth, write_record  # noqa: E402

RECORDS = [
    # (problem, load's drag area (ft^2), rate (Hz), noise (share of the peak), accelerometer)
    ("g12d-64ft-205fps.toml", 15.0, 20.0, 0.05, True),
    ("g12d-64ft-205fps.toml", 15.0, 200.0, 0.02, True),
    ("c9-28ft-test44-255fps.toml", 0.0, 200.0, 0.02, False),
    ("c9-28ft-test44-255fps.toml", 0.0, 200.0, 0.10, False),
    ("g11a-100ft-4550lb-184fps.toml", 0.0, 20.0, 0.05, False),
    ("g12d-64ft-205fps.toml", 0.0, 20.0, 0.10, False),
]
PATHS = {
    "single start": {"degree": 7, "fit_origin": False},
    "search": {"degree": None, "fit_origin": True},
}


def one(record, trace, settings: dict) -> tuple[dict, float]:
    began = time.perf_counter()
    try:
        fit = fit_area(record.start, trace, **settings)
    except (cs.ProblemError, cs.SolverError) as error:
        return {"ok": False, "why": str(error)[:90]}, time.perf_counter() - began
    seconds = time.perf_counter() - began
    z = (fit.filling_time - record.filling_time) / fit.filling_time_error
    return {"ok": True, "z": z, "rms": fit.rms_residual / record.noise, "degree": fit.degree}, seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", type=int, default=len(RECORDS), help="the first N records")
    args = parser.parse_args()
    warnings.simplefilter("ignore", cs.FitQualityWarning)
    folder = Path(tempfile.mkdtemp())
    rows, totals = [], {name: [0, 0.0, 0.0] for name in PATHS}
    for name, drag_area, rate, noise, accelerometer in RECORDS[: args.records]:
        record = write_record(folder, truth(name, 4, drag_area), rate, noise, accelerometer=accelerometer)
        trace = record.trace()
        sensor = "accelerometer" if accelerometer else "load cell"
        what = f"{name.split('-')[0]} {rate:g} Hz {noise:.0%} {sensor}"
        for path, settings in PATHS.items():
            found, cold = one(record, trace, settings)
            _, warm = one(record, trace, settings)
            totals[path][0] += found["ok"]
            totals[path][1] += cold
            totals[path][2] += warm
            rows.append((what, path, found, cold, warm))
    print("fits of synthetic records on their own clocks (t_f's error in standard errors,")
    print("rms residual over the noise put in; cold: first fit of its shapes, warm: again)")
    print(f"{'record':<32} {'path':<13} {'result':<34} {'cold s':>7} {'warm s':>7}")
    for what, path, found, cold, warm in rows:
        if found["ok"]:
            result = f"deg {found['degree']}, z {found['z']:+.2f}, rms {found['rms']:.2f} x noise"
        else:
            result = "no fit: " + found["why"][:26]
        print(f"{what:<32} {path:<13} {result:<34} {cold:7.1f} {warm:7.1f}")
    count = len(rows) // len(PATHS)
    for path, (ok, cold, warm) in totals.items():
        print(f"{path}: {ok} of {count} records fitted; cold {cold:.0f} s, warm {warm:.0f} s in all")


if __name__ == "__main__":
    main()
