"""The package's speed beside another commit's, in one run: a warm solve, a warm reefed solve, a
batch and a cold command.

A worktree of COMMIT is checked out in a temporary folder, and each tree gets a compiled cache of
its own (``casadi-shock compile``, a minute or two each). Then, round after round, the two trees
take turns: a process of each times a warm solve of the G-12D (the median of ``--calls``), a warm
solve of the reefed G-11A (the median of a fifth of them) and a sweep of 2,000 cases of the
G-12D by the batch fast path (after one that builds it), and a cold ``casadi-shock solve`` of
the G-12D is timed as a new process of each; each tree goes first in every other round. Each row
prints the medians over the rounds and this tree's figure as a ratio to COMMIT's.

    python benchmarks/against_commit.py COMMIT [--rounds N] [--calls N]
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

ROOT = Path(__file__).resolve().parent.parent
G12D = ROOT / "problems" / "g12d-64ft-205fps.toml"
REEFED = ROOT / "problems" / "g11a-100ft-4550lb-184fps-reefed.toml"

WARM = """
import json, statistics, sys, time, warnings
import numpy as np
warnings.simplefilter("ignore")
import casadi_shock as cs
g12d, reefed, calls = cs.load_problem(sys.argv[1]), cs.load_problem(sys.argv[2]), int(sys.argv[3])

def median_time(problem, count):
    cs.solve(problem)
    times = []
    for _ in range(count):
        began = time.perf_counter()
        cs.solve(problem)
        times.append(time.perf_counter() - began)
    return statistics.median(times)

grid = {"deployment.velocity": np.linspace(150.0, 260.0, 40), "load.weight": np.linspace(1800.0, 2800.0, 50)}
cs.sweep(g12d, {"deployment.velocity": np.linspace(150.0, 260.0, 200)}, progress=False)
began = time.perf_counter()
table = cs.sweep(g12d, grid, progress=False)
batch = len(table.status) / (time.perf_counter() - began)
warm = {"warm solve": median_time(g12d, calls), "warm reefed solve": median_time(reefed, max(1, calls // 5))}
print(json.dumps({**warm, "batch": batch, "source": cs.__file__}))
"""

#: Each figure's label, unit, scale and whether more is better.
FIGURES = {
    "warm solve": ("warm solve, G-12D", "ms", 1e3, False),
    "warm reefed solve": ("warm reefed solve, G-11A", "ms", 1e3, False),
    "batch": ("sweep of 2,000 cases, fast path", "cases/s", 1.0, True),
    "cold command": ("cold `casadi-shock solve`, compiled cache", "s", 1.0, False),
}


def run(argv: list[str], env: dict, tree: Path) -> str:
    """A process of a tree: in its folder, so that ``python -c`` and ``-m`` import its package
    (the working folder comes first on their path)."""
    return subprocess.run(argv, check=True, capture_output=True, text=True, env=env, cwd=tree).stdout


def environment(tree: Path, cache: Path) -> dict:
    env = {key: value for key, value in os.environ.items() if key != "PYTHONDONTWRITEBYTECODE"}
    return {
        **env,
        "PYTHONPATH": str(tree),
        "CASADI_SHOCK_CACHE": str(cache),
        "CASADI_SHOCK_AUTOCOMPILE": "off",
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("commit", help="the commit to measure beside this tree")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--calls", type=int, default=50, help="warm solves timed per process")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        other = Path(scratch) / "other"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(other), args.commit],
            check=True,
            capture_output=True,
        )
        try:
            trees = {"this tree": ROOT, args.commit: other}
            envs = {
                label: environment(tree, Path(scratch) / f"cache-{i}")
                for i, (label, tree) in enumerate(trees.items())
            }
            for label, env in envs.items():
                run(
                    [sys.executable, "-m", "casadi_shock.cli", "compile", str(G12D), str(REEFED)],
                    env,
                    trees[label],
                )
            found = {label: {name: [] for name in FIGURES} for label in trees}
            command = [sys.executable, "-m", "casadi_shock.cli", "solve", str(G12D)]
            for round_ in range(args.rounds):  # taking turns, each first in every other round
                for label, env in list(envs.items())[:: 1 if round_ % 2 == 0 else -1]:
                    argv = [sys.executable, "-c", WARM, str(G12D), str(REEFED), str(args.calls)]
                    warm = json.loads(run(argv, env, trees[label]))
                    source = Path(warm.pop("source")).resolve()
                    if not source.is_relative_to(trees[label].resolve()):
                        raise RuntimeError(f"{label}'s process imported {source}")
                    for name, value in warm.items():
                        found[label][name].append(value)
                    began = time.perf_counter()
                    run(command, env, trees[label])
                    found[label]["cold command"].append(time.perf_counter() - began)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(other)], check=True)
    print(f"this tree beside {args.commit}, medians of {args.rounds} rounds taking turns")
    print(f"  {'':44s} {'this tree':>16s} {args.commit:>16s} {'ratio':>8s}")
    for name, (label, unit, scale, more_is_better) in FIGURES.items():
        mine, theirs = (statistics.median(found[tree][name]) for tree in trees)
        ratio = mine / theirs if more_is_better else theirs / mine
        print(f"  {label:44s} {scale * mine:10.3g} {unit:5s} {scale * theirs:10.3g} {unit:5s} {ratio:7.2f}x")
    print("  (ratio: this tree's speed over the other's; above 1 is faster)")


if __name__ == "__main__":
    main()
