"""Wall time of a cold ``casadi-shock solve``, beside the floor of the libraries it needs.

Each run is a new Python process. The floor is a process that only imports what any solve
must (casadi, numpy, and ambiance for the standard atmosphere, which imports scipy.optimize);
the command's figure is printed as a ratio to it, since this machine's speed varies from run to
run. A second process times the command's stages in turn (importing the package, loading the
problem, the first solve with its symbolic build, and a second, warm solve).

    python benchmarks/cold_start.py [--repeats N] [--problem FILE]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

FLOOR = "import casadi, numpy, ambiance"
STAGES = """
import json, time
began = time.perf_counter()
import casadi_shock
from casadi_shock.cli import main
imported = time.perf_counter()
problem = casadi_shock.load_problem({problem!r})
loaded = time.perf_counter()
casadi_shock.solve(problem)
first = time.perf_counter()
casadi_shock.solve(problem)
second = time.perf_counter()
print(json.dumps({{"import": imported - began, "load": loaded - imported,
                  "first solve": first - loaded, "warm solve": second - first}}))
"""


def wall(argv: list[str]) -> float:
    began = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True)
    return time.perf_counter() - began


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="processes of each kind")
    parser.add_argument("--problem", default=str(ROOT / "problems" / "g12d-64ft-205fps.toml"))
    args = parser.parse_args()

    command = [sys.executable, "-m", "casadi_shock.cli", "solve", args.problem]
    floors, commands = [], []
    for _ in range(args.repeats):  # interleaved, so that both see the same machine
        floors.append(wall([sys.executable, "-c", FLOOR]))
        commands.append(wall(command))
    floor, cold = statistics.median(floors), statistics.median(commands)
    script = STAGES.format(problem=args.problem)
    found = subprocess.run([sys.executable, "-c", script], check=True, capture_output=True, text=True)
    stages = json.loads(found.stdout)
    print(f"cold `casadi-shock solve {Path(args.problem).name}`, median of {args.repeats} processes")
    print(f"  importing casadi, numpy and ambiance only: {floor:7.3f} s")
    print(f"  the whole command:                         {cold:7.3f} s  ({cold / floor:.2f}x the floor)")
    print("  its stages, in one process:")
    for name, seconds in stages.items():
        print(f"    {name:<12s} {seconds:7.3f} s")


if __name__ == "__main__":
    main()
