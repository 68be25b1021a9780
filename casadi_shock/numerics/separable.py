"""The Hessian of a sum of small terms, each a few of the unknowns' function, assembled from every
term's dense Hessian: each term's SX Hessian is built once, mapped over its copies, and its entries
are summed into the whole's upper triangle by one constant sparse matrix.

An NLP whose Lagrangian is such a sum (a collocation mesh's intervals, a misfit's samples per
interval) gets an exact Hessian that builds in milliseconds and evaluates without an MX graph of
the mapped Functions' derivatives, which CasADi builds with a direction per input of every map.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy import sparse


@dataclass(frozen=True)
class Term:
    """A scalar ``function(*variables, *constants)`` summed over ``count`` copies (a map).

    ``variables``: MX selections of the unknowns x, each with its columns for every copy side by
    side, or one block that every copy shares; ``constants``: MX expressions free of x (the
    parameters, multipliers, data) shaped the same way."""

    function: ca.Function
    variables: tuple
    constants: tuple
    count: int = 1

    def value(self) -> ca.MX:
        """The function's output, a column per copy."""
        mapped = self.function if self.count == 1 else self.function.map(self.count)
        return mapped(*self.variables, *self.constants)


def _block(matrix: np.ndarray, function_columns: int, count: int, k: int) -> np.ndarray:
    """Copy k's block of a mapped input (a shared block when it has the function's columns)."""
    if matrix.shape[1] == function_columns * count and count > 1:
        matrix = matrix[:, k * function_columns : (k + 1) * function_columns]
    return matrix.ravel(order="F")


def _positions(x: ca.MX, term: Term) -> np.ndarray:
    """(local variables, copies): where each copy's local variables lie in x."""
    n = x.shape[0]
    selections = [ca.vec(v) for v in term.variables]
    selection = ca.Function("selection", [x], [ca.jacobian(ca.vertcat(*selections), x)])
    jacobian = sparse.csr_matrix(selection(np.zeros(n)).sparse())
    if not (np.all(np.diff(jacobian.indptr) == 1) and np.all(jacobian.data == 1)):
        raise ValueError(f"{term.function.name()}: a variable input is not a selection of x")
    index = jacobian.indices
    out, start = [], 0
    for i, v in enumerate(term.variables):
        rows, cols = v.shape
        matrix = index[start : start + rows * cols].reshape(rows, cols, order="F")
        start += rows * cols
        columns = term.function.size2_in(i)
        out.append([_block(matrix, columns, term.count, k) for k in range(term.count)])
    return np.vstack([np.column_stack(blocks) for blocks in out])


def _local_hessian(term: Term) -> tuple[ca.Function, np.ndarray, np.ndarray]:
    """The Hessian of a copy's multipliers . its output in its variables, as (variables,
    constants, multipliers) -> its nonzeros, and their rows and columns among the variables."""
    f, n_var = term.function, len(term.variables)
    inputs = [ca.SX.sym(f"i{i}", f.sparsity_in(i)) for i in range(f.n_in())]
    inputs.append(ca.SX.sym("multipliers", f.size1_out(0)))
    local = ca.vertcat(*[ca.vec(v) for v in inputs[:n_var]])
    hessian = ca.hessian(ca.dot(inputs[-1], f(*inputs[:-1])), local)[0]
    rows, cols = hessian.sparsity().get_triplet()
    nonzeros = ca.Function(f"hess_{f.name()}", inputs, [ca.vertcat(*hessian.nonzeros())])
    return nonzeros, np.asarray(rows), np.asarray(cols)


def separable_hessian(x: ca.MX, terms: list[tuple[Term, ca.MX]]) -> ca.MX:
    """The upper triangle of the Hessian in x of the sum over ``terms`` of multipliers . output
    (each term's multipliers a column per copy, or one column that every copy shares), as a
    sparse MX expression of x, the terms' constants and the multipliers."""
    n = x.shape[0]
    rows, cols, columns, values = [], [], [], []
    offset = 0
    for term, multipliers in terms:
        function, local_rows, local_cols = _local_hessian(term)
        if not local_rows.size:
            continue
        positions = _positions(x, term)
        nnz = local_rows.size
        i, j = positions[local_rows, :], positions[local_cols, :]
        keep = i <= j
        entry = offset + np.arange(nnz)[:, None] + nnz * np.arange(term.count)[None, :]
        rows.append(i[keep])
        cols.append(j[keep])
        columns.append(entry[keep])
        arguments = [*term.variables, *term.constants, multipliers]
        mapped = function if term.count == 1 else function.map(term.count)
        values.append(ca.vec(mapped(*arguments)))
        offset += nnz * term.count
    i, j, entries = np.concatenate(rows), np.concatenate(cols), np.concatenate(columns)
    pattern = sparse.csc_matrix((np.ones(i.size), (i, j)), shape=(n, n))
    pattern.sum_duplicates()
    sparsity = ca.Sparsity(n, n, pattern.indptr.tolist(), pattern.indices.tolist())
    # each (i, j) entry's place among the upper triangle's nonzeros, column by column
    numbered = sparse.csc_matrix(
        (np.arange(pattern.nnz) + 1.0, pattern.indices, pattern.indptr), shape=(n, n)
    )
    place = np.asarray(numbered[i, j]).ravel().astype(int) - 1
    assembly = sparse.csc_matrix((np.ones(i.size), (place, entries)), shape=(pattern.nnz, offset))
    assembly.sum_duplicates()
    A = ca.DM(
        ca.Sparsity(pattern.nnz, offset, assembly.indptr.tolist(), assembly.indices.tolist()), assembly.data
    )
    return ca.MX(sparsity, ca.mtimes(A, ca.vertcat(*values)))
