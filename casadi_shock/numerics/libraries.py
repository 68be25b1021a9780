"""Compiling the cache's libraries (:mod:`casadi_shock.numerics.compiled`): CasADi's C for the
Functions a process asked for, each checked against its Function and moved into place. Only a
compile imports this module."""

from __future__ import annotations

import concurrent.futures
import hashlib
import numbers
import os
import re
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import numpy as np

from casadi_shock.errors import ProblemError
from casadi_shock.numerics import compiled

#: Compilers at once, where a compile is not told how many (a positive whole number).
JOBS_VARIABLE = "CASADI_SHOCK_COMPILE_JOBS"
#: Relative agreement a new library must show with the Function it was compiled from.
AGREEMENT = 1e-12


def compile_jobs(jobs: int | None = None, default: int | None = None) -> int:
    """How many compilers a compile runs at once.

    Parameters
    ----------
    jobs
        The number asked for; None: :data:`JOBS_VARIABLE`'s, where set, else ``default``.
    default
        Where neither says: None for the CPUs this process may run on.

    Raises
    ------
    ProblemError
        Where ``jobs`` is not a positive whole number.
    RuntimeError
        Where :data:`JOBS_VARIABLE` is set to anything but a positive whole number.
    """
    if jobs is not None:
        if isinstance(jobs, bool) or not isinstance(jobs, numbers.Integral) or jobs < 1:
            raise ProblemError(f"jobs must be a positive whole number, got {jobs!r}")
        return int(jobs)
    given = os.environ.get(JOBS_VARIABLE, "").strip()
    if given:
        if not re.fullmatch(r"[0-9]+", given) or int(given) < 1:
            raise RuntimeError(f"{JOBS_VARIABLE} must be a positive whole number, got {given!r}")
        return int(given)
    return default or _cpus()


def _cpus() -> int:
    """The CPUs this process may run on: its affinity where the platform says (a login node's limits
    show there, not in os.cpu_count)."""
    if hasattr(os, "process_cpu_count"):  # Python 3.13
        return os.process_cpu_count() or 1
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0)) or 1
    return os.cpu_count() or 1


def compile_libraries(
    jobs: int | None = None, progress: Callable[[int, int], None] | None = None
) -> list[tuple[str, float]]:
    """:func:`casadi_shock.numerics.compiled.compile_wanted`'s work."""
    folder, cc = compiled.check_compilable()
    jobs = compile_jobs(jobs)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        _tidy(folder)
        missing = compiled.wanted()
        with compiled._LOCK:
            held = {key: compiled._wanted[key] for key in missing if key in compiled._wanted}
        sources = {key: _source(functions) for key, functions in held.items()}
        seconds: dict[str, float] = {}
        with concurrent.futures.ThreadPoolExecutor(jobs) as pool:
            work = {pool.submit(_compile, cc, folder, key, sources[key], held[key]): key for key in sources}
            if progress is not None and work:
                progress(0, len(work))
            try:
                for future in concurrent.futures.as_completed(work):
                    seconds[work[future]] = future.result()
                    if progress is not None:
                        progress(len(seconds), len(work))
            except BaseException:
                # the compiles not begun are dropped: the failure is said without waiting for them
                pool.shutdown(wait=True, cancel_futures=True)
                raise
    except OSError as error:
        raise RuntimeError(f"cannot write to {folder}: {error.strerror or error}") from None
    with compiled._LOCK:  # the next compiled() call loads them
        for key in sources:
            compiled._loaded.pop((str(folder), key), None)
    return [(key, seconds[key]) for key in sources]


def _tidy(folder: Path) -> None:
    """Remove the folder's libraries of other source digests and old scratch folders."""
    for old in folder.glob("*.so"):
        if compiled.LIBRARY.match(old.name) and not old.name.startswith(compiled.source_digest() + "-"):
            compiled._remove(old)
    for scratch in folder.glob(compiled.SCRATCH + "*"):
        try:
            if scratch.is_dir() and time.time() - scratch.stat().st_mtime > compiled.SCRATCH_AGE:
                shutil.rmtree(scratch, ignore_errors=True)
        except OSError:
            pass


def _source(functions: dict[str, ca.Function]) -> str:
    """CasADi's C for ``functions``, each under its key's name."""
    generator = ca.CodeGenerator("library.c", {"with_header": False})
    for symbol, function in functions.items():
        inputs = function.sx_in() if function.is_a("SXFunction") else function.mx_in()
        outputs = function.call(inputs)
        generator.add(ca.Function(symbol, inputs, outputs, function.name_in(), function.name_out()))
    return generator.dump()


def _compile(cc: list[str], folder: Path, key: str, source: str, functions: dict[str, ca.Function]) -> float:
    """Compile one source into ``key``'s library, checked against ``functions`` before it is moved
    into place; the seconds it took."""
    began = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=compiled.SCRATCH, dir=folder) as scratch:
        c_file, library = Path(scratch) / "function.c", Path(scratch) / "function.so"
        c_file.write_text(source)
        # relative names, so that the library's bytes do not depend on the scratch folder's
        command = [*cc, *compiled.FLAGS, "-o", library.name, c_file.name, "-lm"]
        run = subprocess.run(command, capture_output=True, text=True, cwd=scratch)
        name = key.split("-")[1]
        if run.returncode != 0:
            last = run.stderr.strip().splitlines()[-1:] or [f"exit status {run.returncode}"]
            raise RuntimeError(f"{cc[0]} failed on {name}: {last[0]}")
        if not library.is_file():
            raise RuntimeError(f"{cc[0]} wrote no library for {name}")
        try:
            agreeing = all(agrees(ca.external(symbol, str(library)), f) for symbol, f in functions.items())
        except RuntimeError:
            agreeing = False
        if not agreeing:
            raise RuntimeError(f"the library {cc[0]} compiled for {name} does not load or agree")
        digest = hashlib.sha256(library.read_bytes()).hexdigest()[:16]
        os.replace(library, folder / f"{key}-{digest}.so")
    return time.perf_counter() - began


def agrees(external: ca.Function, function: ca.Function) -> bool:
    """Do two Functions of one signature agree at a probe input (entries in [0.5, 1.5]), NaN for NaN?"""
    if external.n_in() != function.n_in() or external.n_out() != function.n_out():
        return False
    if any(external.sparsity_in(i) != function.sparsity_in(i) for i in range(function.n_in())):
        return False
    if any(external.sparsity_out(i) != function.sparsity_out(i) for i in range(function.n_out())):
        return False
    rng = np.random.default_rng(0)
    probe = [
        ca.DM(function.sparsity_in(i), rng.uniform(0.5, 1.5, function.nnz_in(i)))
        for i in range(function.n_in())
    ]
    for ours, theirs in zip(function.call(probe), external.call(probe)):
        a, b = np.asarray(ca.densify(ours)), np.asarray(ca.densify(theirs))
        if not np.array_equal(np.isnan(a), np.isnan(b)):
            return False
        finite = ~np.isnan(a)
        if not np.allclose(a[finite], b[finite], rtol=AGREEMENT, atol=0.0):
            return False
    return True
