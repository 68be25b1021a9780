"""The implicit function theorem on the square collocation equations: dw/dp at a solution."""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse
import scipy.sparse.linalg

from casadi_shock.memo import built
from casadi_shock.numerics.buffers import evaluate
from casadi_shock.numerics.mapped import padded
from casadi_shock.numerics.transcription import Transcription


def implicit_derivatives(tr: Transcription, w: np.ndarray, p: np.ndarray) -> np.ndarray:
    """dw/dp = -(dg/dw)^-1 dg/dp at a solution w of the collocation equations of case p.

    dg/dw is sparse (block bidiagonal, a t_f column); SuperLU factors it on one thread, where a
    dense solve would wake BLAS threads that spin on into the batch's own."""
    jac_w, jac_p = evaluate(tr.jacobians, w, p)
    return implicit_derivatives_of(tr.jacobians, jac_w, jac_p)


def implicit_derivatives_of(jacobians: ca.Function, jac_w: np.ndarray, jac_p: np.ndarray) -> np.ndarray:
    """-(dg/dw)^-1 dg/dp from the nonzeros of a (dg/dw, dg/dp) Function's outputs (SuperLU)."""
    columns, rows, _, _ = _structure(jacobians)
    matrix = scipy.sparse.csc_matrix((jac_w, rows, columns), shape=jacobians.size_out(0))
    return -scipy.sparse.linalg.splu(matrix).solve(_dense_p(jacobians, jac_p))


def adjoint_rows(tr: Transcription, w: np.ndarray, p: np.ndarray, C: np.ndarray) -> np.ndarray:
    """C^T dw/dp = -((dg/dw)^-T C)^T dg/dp for a few cotangents C of w: one transposed solve per
    column (CasADi's sparse QR), where dw/dp itself takes one per parameter."""
    jac_w, jac_p = evaluate(tr.jacobians, w, p)
    count = C.shape[1]
    (rows,) = evaluate(_adjoint(tr.jacobians, count), jac_w, jac_p, C)
    rows = rows.reshape(count, -1, order="F")
    # an entry no term reaches (a stage's fill time by a later cutter's time) is zero, not the
    # QR's rounding
    used = np.flatnonzero(np.any(C != 0, axis=1))  # a few rows of w: a small product, on one thread
    rows[np.abs(C[used]).T @ _reach(tr.jacobians)[used] == 0] = 0.0
    return rows


@built(64)
def _reach(jacobians: ca.Function) -> np.ndarray:
    """Where dw/dp can be nonzero at all (1.0, else 0.0): SuperLU's -(dg/dw)^-1 dg/dp of random
    numbers on their sparsities, exactly zero only where no term reaches."""
    random = np.random.default_rng(0)
    jac_w = random.uniform(1.0, 2.0, jacobians.nnz_out(0))
    jac_p = random.uniform(1.0, 2.0, jacobians.nnz_out(1))
    return (implicit_derivatives_of(jacobians, jac_w, jac_p) != 0).astype(float)


@built(64)
def _adjoint(jacobians: ca.Function, count: int) -> ca.Function:
    """(nonzeros of dg/dw and dg/dp, C) -> -((dg/dw)^-T C)^T dg/dp for C of ``count`` columns."""
    sparsity = jacobians.sparsity_out(0)
    A, B = ca.MX.sym("A", sparsity), ca.MX.sym("B", jacobians.sparsity_out(1))
    C = ca.MX.sym("C", sparsity.size1(), count)
    # A's own factorisation solved transposed: ca.solve(A.T, ...) would analyse A^T at every call
    solved = ca.Linsol("adjoint", "qr", sparsity).solve(A, C, True)
    return ca.Function("adjoint_rows", [A, B, C], [-ca.mtimes(solved.T, ca.densify(B))])


class Linearised:
    """The collocation equations linearised at a solution (w, p), solved against many right-hand
    sides at once: a batch's prediction and chord steps. By CasADi's sparse QR: SuperLU's solve with
    many right-hand sides wakes BLAS threads that spin on into the batch's own."""

    def __init__(self, tr: Transcription, w: np.ndarray, p: np.ndarray) -> None:
        self._jacobians = tr.jacobians
        self.w, self.p = np.asarray(w, dtype=float), np.asarray(p, dtype=float)
        self._jac_w, jac_p = evaluate(self._jacobians, w, p)
        self._jac_p = _dense_p(self._jacobians, jac_p)

    def predict(self, P: np.ndarray) -> np.ndarray:
        """The first-order prediction w + dw/dp (p_i - p) of each case (columns of ``P``), by the
        derivatives of only the entries of p the cases vary."""
        step = P - self.p[:, None]
        varied = np.flatnonzero(np.any(step != 0, axis=1))
        # not P @ S: numpy's BLAS would wake threads that spin on into the batch's own
        return self.w[:, None] + np.einsum("ij,jk->ik", self.derivatives(varied), step[varied])

    def derivatives(self, columns: np.ndarray | None = None) -> np.ndarray:
        """dw/dp = -(dg/dw)^-1 dg/dp, by the ``columns`` of p only (default: all)."""
        return -self.solve(self._jac_p if columns is None else self._jac_p[:, columns])

    def solve(self, B: np.ndarray) -> np.ndarray:
        """(dg/dw)^-1 B, for a matrix B of right-hand sides (a column each)."""
        rows, count = B.shape
        size = padded(count)
        right = np.zeros((size, rows))  # a row a right-hand side: CasADi reads columns whole
        right[:count] = B.T
        (x,) = evaluate(_solver(self._jacobians, size), self._jac_w, right.ravel())
        return x.reshape(size, rows)[:count].T


@built(64)
def _solver(jacobians: ca.Function, count: int) -> ca.Function:
    """(nonzeros of A, B) -> A^-1 B for A of dg/dw's sparsity and B of ``count`` columns."""
    sparsity = jacobians.sparsity_out(0)
    A, B = ca.MX.sym("A", sparsity), ca.MX.sym("B", sparsity.size1(), count)
    return ca.Function("linear_solve", [A, B], [ca.solve(A, B, "qr")])


def central_case(P: np.ndarray) -> int:
    """The column of ``P`` nearest the columns' mean, each row by its largest magnitude."""
    scale = np.abs(P).max(axis=1, keepdims=True) + 1e-300
    centre = P.mean(axis=1, keepdims=True)
    return int(np.argmin(np.sum(((P - centre) / scale) ** 2, axis=0)))


def _dense_p(jacobians: ca.Function, jac_p: np.ndarray) -> np.ndarray:
    """dg/dp, dense, from its nonzeros."""
    _, _, p_rows, p_columns = _structure(jacobians)
    right = np.zeros(jacobians.size_out(1))
    right[p_rows, p_columns] = jac_p
    return right


@built(64)
def _structure(jacobians: ca.Function) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where a (dg/dw, dg/dp) Function's nonzeros lie: dg/dw's column pointers and rows, dg/dp's
    rows and columns (fixed by the discretisation: found once)."""
    columns, rows = (np.array(v) for v in jacobians.sparsity_out(0).get_ccs())
    p_rows, p_columns = (np.array(v) for v in jacobians.sparsity_out(1).get_triplet())
    return columns, rows, p_rows, p_columns


def dense(m: ca.DM) -> np.ndarray:
    """A CasADi matrix as a dense array, from its nonzeros (``DM.full`` is slow for large ones)."""
    rows, columns = m.sparsity().get_triplet()
    out = np.zeros(m.shape)
    out[rows, columns] = m.nonzeros()
    return out
