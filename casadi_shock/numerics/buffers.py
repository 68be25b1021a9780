"""CasADi Functions evaluated straight into numpy arrays."""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np


def evaluate(function: ca.Function, *inputs: np.ndarray) -> list[np.ndarray]:
    """The nonzeros of ``function``'s outputs (in their sparsity's order, as ``DM.nonzeros``)
    for dense inputs (matrices read column by column, as CasADi stores them), written by CasADi
    into numpy arrays (``Function.buffer``): converting a DM's nonzeros through a Python list took
    longer than the evaluation itself (the implicit function theorem's Jacobians: about 0.6 ms of
    1.4 ms)."""
    return _run(function, inputs)[0]


def evaluate_with_stats(function: ca.Function, *inputs: np.ndarray) -> tuple[list[np.ndarray], dict]:
    """:func:`evaluate`, and the Function's stats of that call (an nlpsol's return status and
    iterations, as ``Function.stats`` gives them after a call)."""
    outputs, buffer = _run(function, inputs)
    return outputs, buffer.stats()


def _run(function: ca.Function, inputs: tuple[np.ndarray, ...]) -> tuple[list[np.ndarray], ca.FunctionBuffer]:
    """The outputs of one call through a buffer, and the buffer (an External Function never
    called otherwise has no stats to give)."""
    buffer, run = function.buffer()
    # alive until run(); a vector reads the same in either order
    arguments = [np.asarray(x, dtype=float).ravel(order="F") for x in inputs]
    outputs = [np.empty(function.nnz_out(i)) for i in range(function.n_out())]
    for i, argument in enumerate(arguments):
        if argument.size != function.nnz_in(i):
            raise ValueError(f"{function.name()}: input {i} needs {function.nnz_in(i)} numbers")
        buffer.set_arg(i, memoryview(argument))
    for i, output in enumerate(outputs):
        buffer.set_res(i, memoryview(output))
    run()
    return outputs, buffer


def evaluate_dense(function: ca.Function, *inputs: np.ndarray) -> list[np.ndarray]:
    """``function``'s outputs as dense arrays of their shapes (:func:`evaluate`, each output's
    nonzeros put in place by its sparsity, found once per Function). A mapped Function's
    matrices go this way, not through ``DM``: converting a DM of 326 x 256 to numpy, or back,
    takes about 10 ms here, longer than evaluating the collocation equations of 256 cases."""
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
