"""Many cases' collocation equations solved at once: Broyden's steps, then Newton for the few left.

From its first-order prediction off a solved anchor, each case takes Broyden's steps: chord steps
with the anchor's Jacobian (:class:`~casadi_shock.numerics.implicit.Linearised`, one factorisation
for the batch), each corrected by the steps before. A case not at CHORD_TOLERANCE within
CHORD_STEPS, or whose residual stops falling, goes on with CasADi's ``fast_newton`` to
NEWTON_TOLERANCE. The parts of the equations that depend on a case alone are evaluated once per
case (``per_case``, by ``extract_parametric``). The docs' numerics page (the batch fast path)
explains the scheme.
"""

from __future__ import annotations

from typing import NamedTuple

import casadi as ca
import numpy as np

from casadi_shock.numerics.compiled import compiled_together
from casadi_shock.numerics.implicit import Linearised
from casadi_shock.numerics.mapped import evaluate_columns
from casadi_shock.numerics.transcription import Transcription

#: Convergence: the collocation equations' largest residual.
NEWTON_TOLERANCE = 1e-10
#: Where Broyden's steps stop: below NEWTON_TOLERANCE, as they converge only about linearly (a
#: residual just under 1e-10 leaves t_f about 1e-9 off, where Newton's last step lands far below).
CHORD_TOLERANCE = 1e-11
#: The most Broyden steps a case takes before Newton's own steps take over.
CHORD_STEPS = 12
#: A Broyden update whose denominator is smaller than this is left out (the plain chord step).
DEGENERATE = 1e-8
#: Names of the Functions, in the order :func:`newton_functions` gives them.
NAMES = ("per_case", "residual", "forces", "finish")


class NewtonFunctions(NamedTuple):
    """One case's Functions (compiled where the cache holds them):

    - ``per_case``: p -> q, the equations' parts that depend on the case alone;
    - ``residual``: (w, q) -> g, the collocation equations;
    - ``forces``: (w, q) -> Eq 28 at the nodes;
    - ``finish``: (w_0, q) -> (w, g, Eq 28 at the nodes), Newton from w_0 to NEWTON_TOLERANCE.
    """

    per_case: ca.Function
    residual: ca.Function
    forces: ca.Function
    finish: ca.Function


def newton_functions(tr: Transcription) -> NewtonFunctions:
    """The Functions of a transcription's cases; built only where the cache lacks them."""
    identity = (*tr.identity, NEWTON_TOLERANCE)
    return NewtonFunctions(*compiled_together(NAMES, lambda: _build(tr), *identity))


def _build(tr: Transcription) -> tuple[ca.Function, ...]:
    w, p = tr.nlp["x"], tr.nlp["p"]
    (g, forces), symbols, parametric = ca.extract_parametric(
        ca.cse([tr.residuals(w, p), tr.node_force_function(w, p)]), p, {"extract_trivial": True}
    )
    q = ca.vertcat(*symbols)
    options = {"abstol": NEWTON_TOLERANCE, "abstolStep": 0.0, "max_iter": 20, "error_on_fail": False}
    newton = ca.rootfinder("newton", "fast_newton", {"x": w, "p": q, "g": g}, options)
    settled = ca.Function("settled", [w, q], [g, forces])
    w0, qm = ca.MX.sym("w0", w.shape[0]), ca.MX.sym("q", q.shape[0])
    solved = newton(w0, qm)
    return (
        ca.Function("per_case", [p], [ca.cse(ca.vertcat(*parametric))]),
        ca.Function("residual", [w, q], [g]),
        ca.Function("forces", [w, q], [forces]),
        ca.Function("finish", [w0, qm], [solved, *settled(solved, qm)]),
    )


def solve_cases(
    functions: NewtonFunctions,
    W0: np.ndarray,
    Q: np.ndarray,
    linearised: Linearised | None,
    threads: int | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every case's solution (a column of W0 its start, of Q its ``per_case`` numbers), its
    largest residual (inf where anything is not finite) and Eq 28 at its nodes.

    Broyden's steps from ``linearised``'s dg/dw (None: none), then ``finish`` where not yet at
    NEWTON_TOLERANCE; a non-finite case is left to the caller's fallback (Newton would not help).
    """
    # a row a case, so that taking some cases for CasADi (which reads a case whole) copies rows
    count = W0.shape[1]
    W, Qc = np.array(W0.T, dtype=float, order="C"), np.ascontiguousarray(Q.T, dtype=float)
    G = np.empty((count, functions.residual.size1_out(0)))
    going, last = np.arange(count), np.full(count, np.inf)
    steps: list[tuple[np.ndarray, np.ndarray]] = []  # each step taken, and its squared length
    for step in range(CHORD_STEPS + 1 if linearised is not None else 1):
        every = going.size == count
        (g,) = evaluate_columns(functions.residual, threads, *_rows(W, Qc, None if every else going))
        G[going] = g.T  # each case's residual at its W: its last evaluation comes after its last step
        largest = np.max(np.abs(g), axis=0)  # NaN where any residual is NaN
        on = (largest >= CHORD_TOLERANCE) & (largest < last)  # falling, not there yet; False for NaN
        if step == CHORD_STEPS or linearised is None or not on.any():
            break
        going, last = going[on], largest[on]
        z = -linearised.solve(g[:, on]).T
        W[going] += _broyden(z, steps, going, count)
    (forces,) = evaluate_columns(functions.forces, threads, *_rows(W, Qc, None))
    W, G = W.T, G.T  # back to a column a case
    largest = _largest(W, G, forces)
    more = np.flatnonzero(np.isfinite(largest) & (largest >= NEWTON_TOLERANCE))
    if more.size:
        found = evaluate_columns(functions.finish, threads, *_rows(W.T, Qc, more))
        W[:, more], forces[:, more] = found[0], found[2]
        largest[more] = _largest(*found)
    return W, largest, forces


def _broyden(z: np.ndarray, steps: list, going: np.ndarray, count: int) -> np.ndarray:
    """Broyden's step from the chord step ``z`` (rows of the ``going`` cases) and the ``steps``
    before (the new one appended): Kelley's Algorithm 7.3.1 (Iterative Methods for Linear and
    Nonlinear Equations, 1995), a row's update its case's own."""
    for (s, norm), (following, _) in zip(steps, steps[1:]):
        z += following[going] * (np.einsum("ij,ij->i", s[going], z) / norm[going])[:, None]
    if steps:
        s, norm = steps[-1]
        denominator = 1 - np.einsum("ij,ij->i", s[going], z) / norm[going]
        z /= np.where(np.abs(denominator) > DEGENERATE, denominator, 1.0)[:, None]
    taken = np.zeros((count, z.shape[1]))
    taken[going] = z
    steps.append((taken, np.einsum("ij,ij->i", taken, taken)))
    return z


def _rows(W: np.ndarray, Q: np.ndarray, cases: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """The flat inputs of some cases (None: all), from matrices of a row a case."""
    if cases is None:
        return W.ravel(), Q.ravel()
    return W[cases].ravel(), Q[cases].ravel()


def _largest(W: np.ndarray, g: np.ndarray, forces: np.ndarray) -> np.ndarray:
    """Each case's largest residual, inf where W, a residual or a node force is not finite."""
    finite = np.all(np.isfinite(W), axis=0) & np.all(np.isfinite(g), axis=0)
    return np.where(finite & np.all(np.isfinite(forces), axis=0), np.max(np.abs(g), axis=0), np.inf)
