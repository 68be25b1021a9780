"""CasADi Functions evaluated straight into numpy arrays."""

from __future__ import annotations

import collections
import functools
import threading

import casadi as ca
import numpy as np


def evaluate(function: ca.Function, *inputs: np.ndarray) -> list[np.ndarray]:
    """The nonzeros of ``function``'s outputs (``DM.nonzeros`` order) for dense inputs (read column
    by column), written by CasADi straight into numpy arrays (``Function.buffer``)."""
    return _run(function, inputs)[0]


def evaluate_with_stats(function: ca.Function, *inputs: np.ndarray) -> tuple[list[np.ndarray], dict]:
    """:func:`evaluate`, and the Function's stats of that call (an nlpsol's status and iterations)."""
    outputs, buffer = _run(function, inputs)
    return outputs, buffer.stats()


def _run(function: ca.Function, inputs: tuple[np.ndarray, ...]) -> tuple[list[np.ndarray], ca.FunctionBuffer]:
    """The outputs of one call through a buffer, and the buffer, which holds the call's stats (an
    External Function called only so has no others)."""
    buffer, run, sizes_in, sizes_out = _buffer(function)
    # alive until run(); a vector reads the same in either order
    arguments = [np.asarray(x, dtype=float).ravel(order="F") for x in inputs]
    outputs = [np.empty(size) for size in sizes_out]
    for i, (argument, size) in enumerate(zip(arguments, sizes_in)):
        if argument.size != size:
            raise ValueError(f"{function.name()}: input {i} needs {size} numbers")
        buffer.set_arg(i, memoryview(argument))
    for i, output in enumerate(outputs):
        buffer.set_res(i, memoryview(output))
    run()
    return outputs, buffer


#: Buffers each thread keeps, least recently used dropped first: making one costs more than a
#: small compiled evaluation.
BUFFERS = 64
_local = threading.local()


def _buffer(function: ca.Function) -> tuple:
    """This thread's buffer of ``function``, its caller, and its inputs' and outputs' sizes."""
    kept = _local.__dict__.setdefault("buffers", collections.OrderedDict())
    found = kept.get(function)
    if found is None:
        sizes_in = tuple(function.nnz_in(i) for i in range(function.n_in()))
        sizes_out = tuple(function.nnz_out(i) for i in range(function.n_out()))
        found = kept[function] = (*function.buffer(), sizes_in, sizes_out)
        while len(kept) > BUFFERS:
            kept.popitem(last=False)
    else:
        kept.move_to_end(function)
    return found


def evaluate_dense(function: ca.Function, *inputs: np.ndarray) -> list[np.ndarray]:
    """``function``'s outputs as dense arrays, :func:`evaluate`'s nonzeros put in place by each
    output's sparsity (cheaper than through ``DM``, whose conversion to numpy outweighs the call)."""
    out = []
    for nonzeros, (shape, where) in zip(evaluate(function, *inputs), _places(function)):
        if where is None:  # dense: the nonzeros are the matrix, column by column
            out.append(nonzeros.reshape(shape, order="F"))
            continue
        full = np.zeros(shape)
        full[where] = nonzeros
        out.append(full)
    return out


@functools.lru_cache(maxsize=256)
def _places(
    function: ca.Function,
) -> tuple[tuple[tuple[int, int], tuple[np.ndarray, np.ndarray] | None], ...]:
    """Each output's shape and its nonzeros' (rows, columns); None for a dense output."""
    places = []
    for i in range(function.n_out()):
        sparsity = function.sparsity_out(i)
        if sparsity.is_dense():
            places.append((sparsity.shape, None))
            continue
        rows, columns = (np.array(v, dtype=int) for v in sparsity.get_triplet())
        places.append((sparsity.shape, (rows, columns)))
    return tuple(places)
