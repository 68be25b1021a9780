"""IPOPT's time on each unreefed problem file with the solver's options, beside each option undone.

The single solve runs IPOPT without MUMPS's scaling of the KKT matrix (``mumps_scaling`` and
``mumps_permuting_scaling`` 0; the equations' states are scaled already) and with MUMPS's AMD
ordering (``mumps_pivot_order`` 0, where MUMPS would choose its own). This times the options
and each variant with one of them undone, the calls interleaved in one process from the
transcription's guess, and prints the median of each, the ratio of the options' time to the
variant's, IPOPT's iterations and the largest difference of the solutions.

    python benchmarks/ipopt_options.py [--repeats N]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from casadi_shock import load_problem  # noqa: E402
from casadi_shock.numerics.guess import initial_guess  # noqa: E402
from casadi_shock.solver.ipopt import ipopt_options  # noqa: E402
from casadi_shock.solver.options import IpoptOptions  # noqa: E402
from casadi_shock.solver.single import collocate  # noqa: E402

#: Each variant: the IPOPT options it removes from the solver's own (MUMPS's defaults then).
VARIANTS = {
    "MUMPS scaling": ("mumps_scaling", "mumps_permuting_scaling"),
    "MUMPS ordering": ("mumps_pivot_order",),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30, help="calls timed per variant")
    args = parser.parse_args()
    heads = "".join(f" {name + ': ms, ratio':>26s}" for name in VARIANTS)
    print(f"{'problem':32s} {'options ms':>10s}{heads}")
    ratios: dict[str, list[float]] = {name: [] for name in VARIANTS}
    for path in sorted((ROOT / "problems").glob("*.toml")):
        problem = load_problem(path)
        if problem.reefing:
            continue
        found = collocate(problem.parameters())
        tr, p = found.transcription, found.p
        start = np.asarray(initial_guess(tr)(p)).ravel()
        chosen = ipopt_options(IpoptOptions(), tr.n_variables, tr.n_parameters)
        solvers = {"options": ca.nlpsol("options", "ipopt", tr.nlp, chosen)}
        for name, removed in VARIANTS.items():
            options = ipopt_options(IpoptOptions(), tr.n_variables, tr.n_parameters)
            for option in removed:
                options["ipopt"].pop(option)
            solvers[name] = ca.nlpsol(name.replace(" ", "_"), "ipopt", tr.nlp, options)
        times = {name: [] for name in solvers}
        for _ in range(args.repeats):
            for name, solver in solvers.items():
                began = time.perf_counter()
                solver(x0=start, p=p, lbg=0, ubg=0)
                times[name].append(time.perf_counter() - began)
        w = {name: np.asarray(s(x0=start, p=p, lbg=0, ubg=0)["x"]).ravel() for name, s in solvers.items()}
        iterations = {name: s.stats()["iter_count"] for name, s in solvers.items()}
        median = {name: statistics.median(t) * 1e3 for name, t in times.items()}
        cells = []
        for name in VARIANTS:
            ratios[name].append(median["options"] / median[name])
            same = iterations[name] == iterations["options"]
            difference = np.max(np.abs(w["options"] - w[name]))
            cells.append(
                f" {median[name]:7.2f} {ratios[name][-1]:5.2f} {'same it' if same else 'OTHER it'}"
                f" {difference:7.0e}"
            )
        print(f"{path.stem:32s} {median['options']:10.2f}" + "".join(cells))
    for name, values in ratios.items():
        print(f"median ratio, options against {name}: {statistics.median(values):.2f}")


if __name__ == "__main__":
    main()
