"""Sweeps and Monte Carlo dispersions over the inputs of a problem, named by their dotted keys.

The cases are solved by the batch fast path (:mod:`casadi_shock.solver.batch`) in chunks, here or
on a Dask cluster; a case with bad inputs or a failed solve keeps its row, with its reason.
"""

from __future__ import annotations

import concurrent.futures
import itertools
import math
import os
import sys
import threading
from numbers import Integral

import numpy as np

from casadi_shock.analysis.sensitivity import sensitivities_of
from casadi_shock.errors import ProblemError
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.problem import validity
from casadi_shock.problem.problem import Problem
from casadi_shock.solver.batch import solve_varied, threads
from casadi_shock.solver.case_result import CaseResult
from casadi_shock.solver.options import SolveOptions, solve_options
from casadi_shock.solver.single import as_problem
from casadi_shock.solver.solution import RESULTS
from casadi_shock.studies.distributions import Distribution
from casadi_shock.studies.table import MonteCarlo, Table

#: The most cases a batch takes (its tables alone would fill a machine's memory long before).
MOST_CASES = 10_000_000
#: Seconds to wait for a Dask scheduler named by its address.
SCHEDULER_TIMEOUT = 20.0
#: Seconds more before a scheduler that took the connection and never answered is given up.
SCHEDULER_GRACE = 5.0
#: Seconds a batch runs before its progress bar appears.
PROGRESS_DELAY = 1.0


def sweep(
    problem: Problem | str | os.PathLike,
    vary: dict[str, list[float] | np.ndarray],
    *,
    client=None,
    progress: bool | None = None,
    collocation: Collocation | None = None,
    options: SolveOptions | None = None,
) -> Table:
    """A full grid over the given values of each named input (the last varies fastest), about
    a problem or the problem file at a path; ``options``: the solves' and the batch's
    (:class:`~casadi_shock.SolveOptions`, its ``batch`` a :class:`~casadi_shock.BatchOptions`)."""
    problem = as_problem(problem)
    if not vary:
        raise ProblemError("sweep: name at least one input to vary")
    keys = list(vary)
    columns = [_numbers(key, vary[key]) for key in keys]
    count = math.prod(len(column) for column in columns)
    if count > MOST_CASES:
        raise ProblemError(f"sweep: {count:.3g} cases are more than a batch takes ({MOST_CASES:.3g})")
    grid = list(itertools.product(*columns))
    values = {key: np.array([point[i] for point in grid]) for i, key in enumerate(keys)}
    return run(problem, values, client=client, progress=progress, collocation=collocation, options=options)


def monte_carlo(
    problem: Problem | str | os.PathLike,
    distributions: dict[str, Distribution | str],
    samples: int,
    seed: int,
    *,
    client=None,
    progress: bool | None = None,
    linearised: bool = True,
    collocation: Collocation | None = None,
    options: SolveOptions | None = None,
) -> MonteCarlo:
    """A dispersion: ``samples`` cases with the named inputs drawn independently (``seed``),
    about a problem or the problem file at a path (``options`` as :func:`sweep`'s)."""
    problem = as_problem(problem)
    if isinstance(samples, bool) or not isinstance(samples, Integral) or not 2 <= samples <= MOST_CASES:
        raise ProblemError(f"samples must be a whole number from 2 to {MOST_CASES:.3g}, got {samples!r}")
    if isinstance(seed, bool) or not isinstance(seed, Integral) or seed < 0:
        raise ProblemError(
            f"the seed must be a whole number >= 0 (the study is then repeatable), got {seed!r}"
        )
    if not distributions:
        raise ProblemError("monte carlo: name at least one input to vary")
    parsed = {
        k: d if isinstance(d, Distribution) else Distribution.parse(d) for k, d in distributions.items()
    }
    for key in parsed:
        problem.value(key)  # an unknown key is refused before any solve
    rng = np.random.default_rng(int(seed))
    values = {key: d.sample(rng, int(samples)) for key, d in parsed.items()}
    table = run(problem, values, client=client, progress=progress, collocation=collocation, options=options)
    estimate = _linearised(problem, parsed) if linearised else None
    return MonteCarlo(table=table, distributions=parsed, seed=seed, linearised=estimate)


def _linearised(
    problem: Problem, distributions: dict[str, Distribution]
) -> dict[str, dict[str, float]] | None:
    """First-order moments: y at the inputs' means, sd from the sensitivities there."""
    try:
        nominal = problem.with_values({key: d.moments()[0] for key, d in distributions.items()})
        found = sensitivities_of(nominal, wrt=list(distributions))
    except Exception:  # the nominal case itself may not solve; then there is no estimate
        return None
    out = {}
    for result in ("max_force", "filling_time"):
        variance = sum(
            (found.derivatives[result][key] * d.moments()[1]) ** 2 for key, d in distributions.items()
        )
        out[result] = {"mean": found.values[result], "std": math.sqrt(variance)}
    return out


def run(
    problem: Problem,
    values: dict[str, np.ndarray],
    *,
    client=None,
    progress: bool | None = None,
    collocation: Collocation | None = None,
    options: SolveOptions | None = None,
) -> Table:
    """Solve the cases given by columns of input values; bad inputs and failures are kept.

    ``client``: a ``dask.distributed.Client`` or a scheduler's address (``"tcp://host:8786"``) to
    solve the chunks on a cluster; None (the default) solves them here. ``options`` as
    :func:`sweep`'s.
    """
    options = solve_options(options)
    chunk = options.batch.chunk
    if not values:
        raise ProblemError("name at least one input to vary")
    values = {key: _numbers(key, column) for key, column in values.items()}
    count = len(next(iter(values.values())))
    if any(len(column) != count for column in values.values()):
        raise ProblemError("the inputs' columns of values must be of one length")
    for key in values:
        problem.value(key)
    order = neighbourly_order(values)
    chunks = [
        (problem, {key: column[order[start : start + chunk]] for key, column in values.items()})
        for start in range(0, count, chunk)
    ]
    if client is not None:
        solved = _on_cluster(client, chunks, collocation, options, count, progress)
    else:
        solved = _here(chunks, collocation, options, count, progress)
    results: list[CaseResult] = [None] * count  # type: ignore[list-item]
    for index, result in zip(order, (result for chunk in solved for result in chunk)):
        results[index] = result
    staged = list(dict.fromkeys(name for r in results for name in r.stages))  # reefed: per stage
    columns = {name: np.array([getattr(r, name) for r in results]) for name in RESULTS}
    columns.update({name: np.array([r.stages.get(name, np.nan) for r in results]) for name in staged})
    ok = np.array([r.status == "ok" for r in results], dtype=bool)
    validity.check_columns(problem, {key: column[ok] for key, column in values.items()}, stacklevel=5)
    return Table(
        inputs={key: np.asarray(values[key], dtype=float) for key in values},
        results=columns,
        status=np.array([r.status for r in results]),
        reason=np.array([r.reason for r in results]),
        solved_by=np.array([r.solved_by for r in results]),
        verified_by=np.array([r.verified_by for r in results]),
        units=problem.units,
    )


def _on_cluster(
    client,
    chunks: list,
    collocation: Collocation | None,
    options: SolveOptions,
    count: int,
    progress: bool | None,
) -> list:
    """The chunks solved on a Dask cluster: ``client`` is a ``distributed.Client`` or the address
    of a scheduler (then a client is opened for this batch and closed after it)."""
    if isinstance(client, str):
        with _client_of(client) as owned:
            return _on_cluster(owned, chunks, collocation, options, count, progress)
    from distributed import as_completed

    n = len(chunks)
    futures = client.map(_solve_chunk, chunks, [collocation] * n, [options] * n, [count] * n, pure=False)
    sizes = {future.key: _size(chunk) for future, chunk in zip(futures, chunks)}
    bar = _bar(len(chunks), count, progress)
    if bar is not None:
        with bar:
            for future in as_completed(futures):
                bar.update(sizes[future.key])
    return client.gather(futures)


def _client_of(address: str):
    """A Dask client of the scheduler at ``address``, or a ProblemError within SCHEDULER_TIMEOUT
    and SCHEDULER_GRACE: opened on a thread of its own (left to the process's end), since Dask's
    timeout does not end the wait on a server that never answers (dask/distributed issue 8071)."""
    try:
        from distributed import Client
    except ImportError:
        raise ProblemError("a scheduler address needs Dask: pip install 'casadi-shock[dask]'") from None
    opened: list = []

    def connect() -> None:
        try:
            opened.append(Client(address, timeout=SCHEDULER_TIMEOUT))
        except Exception as error:  # said below, on the caller's thread
            opened.append(error)

    waiting = threading.Thread(target=connect, name="casadi-shock-dask-client", daemon=True)
    waiting.start()
    waiting.join(SCHEDULER_TIMEOUT + SCHEDULER_GRACE)
    if not opened:
        raise ProblemError(
            f"cannot reach the Dask scheduler at {address!r}: no answer in {SCHEDULER_TIMEOUT:g} s"
        )
    if isinstance(opened[0], (OSError, TimeoutError, ValueError)):
        raise ProblemError(f"cannot reach the Dask scheduler at {address!r}: {opened[0]}") from None
    if isinstance(opened[0], Exception):
        raise opened[0]
    return opened[0]


def _here(
    chunks: list, collocation: Collocation | None, options: SolveOptions, count: int, progress: bool | None
) -> list:
    """The chunks solved in this process, side by side on :func:`~casadi_shock.solver.batch.threads`
    threads (CasADi lets go of the GIL while it evaluates), each chunk's mapped calls on one."""
    workers = min(threads(options), len(chunks))
    if workers <= 1:
        return [
            _solve_chunk(chunk, collocation, options, count) for chunk in _progress(chunks, count, progress)
        ]
    with concurrent.futures.ThreadPoolExecutor(workers, thread_name_prefix="casadi-shock") as pool:
        solved = pool.map(lambda chunk: _solve_chunk(chunk, collocation, options, count, n_threads=1), chunks)
        return list(_progress(solved, count, progress, len(chunks)))


def neighbourly_order(values: dict[str, np.ndarray]) -> np.ndarray:
    """An order of the cases along a Z-order curve over the inputs' ranks, so that each chunk spans
    a compact region for its anchor's first-order prediction."""
    columns = [np.asarray(column, dtype=float) for column in values.values()]
    count = len(columns[0])
    if count == 0:
        return np.arange(0)
    bits = max(1, min(20, 60 // len(columns)))  # the code's bits stay within 60
    code = np.zeros(count, dtype=np.uint64)
    for dimension, column in enumerate(columns):
        distinct, rank = np.unique(column, return_inverse=True)
        level = np.floor(rank.ravel() / len(distinct) * 2.0**bits).astype(np.uint64)
        for bit in range(bits):
            code |= ((level >> np.uint64(bit)) & np.uint64(1)) << np.uint64(bit * len(columns) + dimension)
    return np.argsort(code, kind="stable")


def _numbers(key: str, column) -> np.ndarray:
    """A column of an input's values (a number or a list) as finite floats, or ProblemError."""
    try:
        given = np.asarray(column)
        out = given.astype(float).ravel()
    except (TypeError, ValueError):
        raise ProblemError(f"{key}: the values must be numbers") from None
    if given.ndim > 1:
        raise ProblemError(
            f"{key}: the values must be one list of numbers, got an array of shape {given.shape}"
        )
    if given.dtype.kind == "b" or (
        isinstance(column, (list, tuple)) and any(isinstance(v, (bool, np.bool_)) for v in column)
    ):
        raise ProblemError(f"{key}: the values must be numbers, not true or false")
    if not np.all(np.isfinite(out)):
        raise ProblemError(f"{key}: the values must be finite numbers, got {out[~np.isfinite(out)][0]}")
    return out


def _solve_chunk(
    chunk: tuple[Problem, dict[str, np.ndarray]],
    collocation: Collocation | None,
    options: SolveOptions | None = None,
    batch: int | None = None,
    n_threads: int | None = None,
) -> list[CaseResult]:
    """A chunk's cases (a problem and its inputs' columns of values), bad inputs recorded;
    ``batch``: the whole batch's size (for ``options.batch.single_solves_below``); ``n_threads``:
    the threads of its mapped calls (default :func:`batch.threads`)."""
    problem, values = chunk
    return solve_varied(problem, values, collocation, batch, n_threads, options)


def _progress(chunks, count: int, progress: bool | None, n_chunks: int | None = None):
    """The chunks (or their results, of as many cases each), counted by a progress bar where
    :func:`_bar` gives one."""
    bar = _bar(len(chunks) if n_chunks is None else n_chunks, count, progress)
    return chunks if bar is None else _counted(chunks, bar)


def _bar(n_chunks: int, count: int, progress: bool | None):
    """A tqdm bar over the cases where asked, by default where stderr is a terminal, shown after
    PROGRESS_DELAY seconds; None for no bar."""
    show = sys.stderr.isatty() if progress is None else progress
    if not show or n_chunks <= 1:
        return None
    from tqdm import tqdm

    return tqdm(total=count, unit="case", desc="cases", file=sys.stderr, delay=PROGRESS_DELAY)


def _counted(chunks: list, bar):
    """The chunks (or their results), each counted by its cases once it is done with."""
    with bar:
        for chunk in chunks:
            yield chunk
            bar.update(len(chunk) if isinstance(chunk, list) else _size(chunk))


def _size(chunk: tuple[Problem, dict[str, np.ndarray]]) -> int:
    """How many cases a chunk holds: the length of its columns of values."""
    return len(next(iter(chunk[1].values())))
