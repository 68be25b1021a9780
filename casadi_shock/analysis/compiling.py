"""Compiling the Functions that the solves, batches and sensitivities of some problems evaluate:
see :mod:`casadi_shock.numerics.compiled`."""

from __future__ import annotations

import hashlib
import os
import pickle
from collections.abc import Callable

from casadi_shock.analysis.sensitivity import sensitivities
from casadi_shock.numerics import cache_contents, compiled, libraries
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.problem.problem import Problem
from casadi_shock.solver import batch
from casadi_shock.solver.options import SINGLE_SOLVES_BELOW
from casadi_shock.solver.single import as_problem, solve


def compile_solvers(
    problems: list[Problem | str | os.PathLike] | Problem | str | os.PathLike,
    collocation: Collocation | None = None,
    jobs: int | None = None,
    *,
    background: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> list[tuple[str, float]]:
    """Compile, into the cache, the Functions that a single solve, a batch and the sensitivities
    of each problem evaluate most (IPOPT's equations, the guess, the verification's marches, the
    peak search, a batch's Newton steps, the implicit function theorem's Jacobians).

    Each problem is solved once, twice as a batch and once for its sensitivities to find them,
    compiled before the next problem's; later processes load them (:mod:`casadi_shock.numerics.compiled`).

    Parameters
    ----------
    problems
        Problems, or paths of problem files, or one of either.
    collocation
        The discretisation the solves use (default: :class:`Collocation`'s).
    jobs
        Compilers at once (default: ``CASADI_SHOCK_COMPILE_JOBS``, else the CPUs; in the
        background, else 1).
    background
        Compile in a detached, niced process that outlives this one, and return at once; the
        same problems and discretisation only once per package version. ``casadi-shock cache``
        (:func:`~casadi_shock.numerics.cache_contents.cache_report`) shows its state; the docs'
        compiled-cache how-to explains it.
    progress
        Called as ``progress(done, total)`` while compiling, with
        :func:`~casadi_shock.numerics.compiled.compile_wanted`'s counts summed over the
        problems; not with ``background``.

    Returns
    -------
    list of (str, float)
        The Functions compiled with the seconds each took (none where all were cached, or with
        ``background``).

    Raises
    ------
    RuntimeError
        Before any solve: no cache folder or C compiler, ``CASADI_SHOCK_COMPILE_JOBS`` not a
        positive whole number (ignored with ``background``), or with ``background``
        ``CASADI_SHOCK_AUTOCOMPILE=off``. Later: a compile that fails.
    ProblemError
        ``jobs`` not a positive whole number or an invalid problem file; and what a solve raises.
    """
    if isinstance(problems, (Problem, str, os.PathLike)):  # one problem, not its path's letters
        problems = [problems]
    compiled.check_compilable()
    if background:
        jobs = None if jobs is None else libraries.compile_jobs(jobs)
        compile_detached([as_problem(given) for given in problems], collocation, jobs)
        return []
    jobs = libraries.compile_jobs(jobs)
    done: list[tuple[str, float]] = []
    for given in problems:
        problem = as_problem(given)
        solve(problem, collocation)
        if not problem.reefing:  # the unreefed batch fast path's Functions
            batch.solve_many([problem, problem], collocation, batch=SINGLE_SOLVES_BELOW)
            sensitivities(problem, collocation=collocation).force_history  # and the history's
        before = len(done)
        counted = None if progress is None else lambda d, t, before=before: progress(before + d, before + t)
        done += compiled.compile_wanted(jobs, counted)
    return done


def compile_detached(problems: list[Problem], collocation: Collocation | None, jobs: int | None) -> bool:
    """Start :func:`compile_solvers` of ``problems`` in the detached process of
    :mod:`casadi_shock.cli.background`, via a file beside its marker: True where it started, False
    where the same were asked for before; RuntimeError where background compiles are off or the
    cache folder cannot be written."""
    if cache_contents.turned_off():
        raise RuntimeError(f"background compiles are off ({cache_contents.VARIABLE}=off)")
    folder, _ = compiled.check_compilable()
    request = pickle.dumps((problems, collocation, jobs))
    # what is compiled (a dataclass's repr holds its fields only), not how many compilers at once
    asked = hashlib.sha256(repr((problems, collocation)).encode()).hexdigest()[:16]
    marker = folder / f"{cache_contents.MARKER}{compiled.source_digest()}-{asked}"
    try:
        if not cache_contents.claim(marker):
            return False
        job = cache_contents.job_file(marker)
        job.write_bytes(request)
    except OSError as error:
        raise RuntimeError(f"cannot write to {folder}: {error.strerror or error}") from None
    cache_contents.spawn(marker, [str(job)])
    return True
