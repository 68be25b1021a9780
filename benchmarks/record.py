"""Run a benchmark and record its output for the documentation.

    python3 benchmarks/record.py NAME [ARGS...]

runs ``benchmarks/NAME.py ARGS`` with this Python, from the repository's top folder, and writes
what it prints on stdout to ``docs/measurements/NAME.txt``, after a short header: the command
line, the date, the versions of casadi-shock and CasADi, and the machine's CPU count and model.
The documentation's performance page includes these files as they are, so every figure it shows
is a benchmark's own output. The benchmark's stderr (progress, warnings) passes through to the
terminal. Where the benchmark fails, nothing is written and its exit status is returned.
"""

from __future__ import annotations

import datetime
import os
import platform
import shlex
import subprocess
import sys
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / "benchmarks"
MEASUREMENTS = ROOT / "docs" / "measurements"


def cpu_model() -> str:
    """The CPU's model name, as the operating system gives it (or the platform's word)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def version(distribution: str) -> str:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return "not installed"


def header(name: str, arguments: list[str]) -> str:
    command = shlex.join(["python3", f"benchmarks/{name}.py", *arguments])
    lines = [
        f"$ {command}",
        f"date:       {datetime.date.today().isoformat()}",
        f"versions:   casadi-shock {version('casadi-shock')}, casadi {version('casadi')},"
        f" python {platform.python_version()}",
        f"machine:    {os.cpu_count()} CPUs, {cpu_model()}",
    ]
    return "\n".join(lines) + "\n\n"


def main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__.strip())
        names = sorted(p.stem for p in BENCHMARKS.glob("*.py") if p.stem != "record")
        print("\nbenchmarks: " + ", ".join(names))
        return 0 if argv else 2
    name, arguments = argv[0].removesuffix(".py"), argv[1:]
    script = BENCHMARKS / f"{name}.py"
    if name == "record" or not script.is_file():
        print(f"record.py: no benchmark named {name!r} in {BENCHMARKS}", file=sys.stderr)
        return 2
    done = subprocess.run(
        [sys.executable, str(script), *arguments], cwd=ROOT, stdout=subprocess.PIPE, text=True
    )
    if done.returncode != 0:
        sys.stdout.write(done.stdout)
        print(f"record.py: {name} exited with status {done.returncode}; nothing recorded", file=sys.stderr)
        return done.returncode
    MEASUREMENTS.mkdir(parents=True, exist_ok=True)
    target = MEASUREMENTS / f"{name}.txt"
    target.write_text(header(name, arguments) + done.stdout.rstrip() + "\n")
    print(f"record.py: wrote {target.relative_to(ROOT)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
