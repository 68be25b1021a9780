"""A CasADi Function mapped over many evaluations, built once per function, count and threads."""

from __future__ import annotations

import casadi as ca
import numpy as np

from casadi_shock.memo import built
from casadi_shock.numerics.buffers import evaluate_dense

#: Counts up to this are padded to a power of two, larger ones to a multiple of it: a mapped
#: Function costs far more to build than a case to evaluate, so varying counts build only a few.
GRANULE = 32


@built(64)
def mapped(function: ca.Function, count: int, threads: int | None = None) -> ca.Function:
    """``function`` evaluated ``count`` times in one call: in turn, or on ``threads`` threads (one
    case: the function itself, cheaper to call than its map)."""
    if count == 1:
        return function
    if threads is None:
        return function.map(count)
    return function.map(count, "thread", threads)


def evaluate_columns(function: ca.Function, threads: int | None, *inputs: np.ndarray) -> list[np.ndarray]:
    """``function``'s outputs for every case side by side (dense), each input holding the cases'
    side by side (a case's k columns; a 1-D array: one number a case): one mapped call of
    :func:`padded` count, padded with copies of the last case."""
    flat = [np.asarray(x, dtype=float).ravel(order="F") for x in inputs]
    count = flat[0].size // max(1, function.nnz_in(0))
    if count == 0:
        return [np.zeros((function.size1_out(i), 0)) for i in range(function.n_out())]
    size = padded(count)
    if size > count:
        flat = [
            np.concatenate([x, np.tile(x[x.size - function.nnz_in(i) :], size - count)])
            for i, x in enumerate(flat)
        ]
    outputs = evaluate_dense(mapped(function, size, threads), *flat)
    return [out[:, : out.shape[1] // size * count] for out in outputs]


def padded(count: int) -> int:
    """The count a mapped call over ``count`` cases is made for: see :data:`GRANULE`."""
    if count <= GRANULE:
        return 1 << max(0, count - 1).bit_length()
    return -(-count // GRANULE) * GRANULE
