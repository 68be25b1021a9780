"""Wall time of a cold ``casadi-shock solve``: on CasADi's virtual machine, and with the compiled
cache, beside the floor of the libraries every solve needs.

Each run is a new Python process. The floor is a process that only imports casadi and numpy;
each command's figure is also printed as a ratio to it, since this machine's speed varies from
run to run. The three kinds of process take turns. The cache is a new folder that
``casadi-shock compile`` fills first (a minute or two; ``--cache FOLDER`` uses one already
compiled; ``--background`` times instead the first command into the empty folder, which
compiles in the background, and waits for that). A last pair of processes times the command's
stages in turn (importing the package, loading the problem, the first solve, and a second, warm
solve), with the cache off and on.
Python keeps the package's bytecode, as it does by default (PYTHONDONTWRITEBYTECODE, where set,
is unset for these processes: without bytecode each process compiles the package's sources).

    python benchmarks/cold_start.py [--repeats N] [--problem FILE] [--cache FOLDER | --background]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: What a background compile's marker says while it runs (casadi_shock.cli.background.RUNNING,
#: not imported: this process stays cold).
RUNNING = "running "


def _finished(marker: Path) -> bool:
    """Whether a background compile's marker says it is done or failed: it is empty while the
    compile starts and names its process while it runs."""
    text = marker.read_text()
    return bool(text) and not text.startswith(RUNNING)


ROOT = Path(__file__).resolve().parent.parent

FLOOR = "import casadi, numpy"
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


def wall(argv: list[str], env: dict) -> float:
    began = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True, env=env)
    return time.perf_counter() - began


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="processes of each kind")
    parser.add_argument("--problem", default=str(ROOT / "problems" / "g12d-64ft-205fps.toml"))
    parser.add_argument("--cache", help="a cache folder already compiled for the problem")
    parser.add_argument(
        "--background", action="store_true", help="fill the cache by a first command's background compile"
    )
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as scratch:
        folder = args.cache or scratch
        default = {key: value for key, value in os.environ.items() if key != "PYTHONDONTWRITEBYTECODE"}
        envs = {
            "virtual machine": {**default, "CASADI_SHOCK_CACHE": "off"},
            "compiled": {**default, "CASADI_SHOCK_CACHE": folder},
        }
        command = [sys.executable, "-m", "casadi_shock.cli", "solve", args.problem]
        if args.background and args.cache is None:
            first = wall(command, {**envs["compiled"], "CASADI_SHOCK_AUTOCOMPILE": "on"})
            began = time.perf_counter()
            markers = []
            while not any(_finished(marker) for marker in markers):
                time.sleep(1.0)
                markers = list(Path(folder).glob("autocompile-*"))
            waited = time.perf_counter() - began
            print(f"first command {first:.2f} s; its background compile done {waited:.0f} s after it")
            print(f"  it said: {markers[0].read_text().strip()}")
        elif args.cache is None:
            compile_command = [sys.executable, "-m", "casadi_shock.cli", "compile", args.problem]
            print(f"casadi-shock compile: {wall(compile_command, envs['compiled']):.1f} s")
        floors, commands = [], {label: [] for label in envs}
        for _ in range(args.repeats):  # interleaved, so that all see the same machine
            floors.append(wall([sys.executable, "-c", FLOOR], envs["virtual machine"]))
            for label, env in envs.items():
                commands[label].append(wall(command, env))
        script = STAGES.format(problem=args.problem)
        stages = {}
        for label, env in envs.items():
            found = subprocess.run(
                [sys.executable, "-c", script], check=True, capture_output=True, text=True, env=env
            )
            stages[label] = json.loads(found.stdout)

    floor = statistics.median(floors)
    print(f"cold `casadi-shock solve {Path(args.problem).name}`, median of {args.repeats} processes")
    print(f"  importing casadi and numpy only: {floor:7.3f} s")
    print(f"  {'':32s} {'virtual machine':>18s} {'compiled':>18s}")
    cells = []
    for label in envs:
        cold = statistics.median(commands[label])
        cells.append(f"{cold:7.3f} s ({cold / floor:4.2f}x)")
    print(f"  {'the whole command':32s} {cells[0]:>18s} {cells[1]:>18s}")
    print("  its stages, in one process:")
    for name in stages["virtual machine"]:
        row = [f"{stages[label][name]:7.3f} s" for label in envs]
        print(f"    {name:30s} {row[0]:>18s} {row[1]:>18s}")
    every = ", ".join(f"{a:.2f}/{b:.2f}" for a, b in zip(*commands.values()))
    print(f"  each command (virtual machine/compiled): {every} s")


if __name__ == "__main__":
    main()
