"""The implicit function theorem on the square collocation equations: dw/dp at a solution."""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse
import scipy.sparse.linalg

from casadi_shock.numerics.transcription import Transcription


def implicit_derivatives(tr: Transcription, w: np.ndarray, p: np.ndarray) -> np.ndarray:
    """dw/dp = -(dg/dw)^-1 dg/dp at a solution w of the collocation equations of case p.

    dg/dw is sparse (block bidiagonal with a t_f column); SuperLU factors it on one thread, where a
    dense solve would wake BLAS threads that keep spinning into the batch's own threads.
    """
    jac_w, jac_p = tr.jacobians(w, p)
    columns, rows = jac_w.sparsity().get_ccs()
    matrix = scipy.sparse.csc_matrix((np.asarray(jac_w.nonzeros()), rows, columns), shape=jac_w.shape)
    return -scipy.sparse.linalg.splu(matrix).solve(dense(jac_p))


def dense(m: ca.DM) -> np.ndarray:
    """A CasADi matrix as a dense array, from its nonzeros (``DM.full`` is slow for large ones)."""
    rows, columns = m.sparsity().get_triplet()
    out = np.zeros(m.shape)
    out[rows, columns] = m.nonzeros()
    return out
