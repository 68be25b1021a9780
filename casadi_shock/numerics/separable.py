"""The derivatives of an NLP made of small terms, each a function of a few of the unknowns,
assembled from every term's own: each term's SX derivative is built once, mapped over its copies,
and its entries are summed into the whole's sparse matrix by one constant sparse matrix.

An NLP of such terms (a collocation mesh's intervals, a misfit's samples per interval) gets its
exact gradient, Jacobian and Hessian of the Lagrangian in milliseconds of building, evaluated
without an MX graph of the mapped Functions' derivatives (which CasADi builds with a direction
per input of every map, differentiated parameters too).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy import sparse

#: The inputs' names of nlpsol's derivative Functions.
NAMES = ["x", "p"]


@dataclass(frozen=True)
class Term:
    """``function(*variables, *constants)``, a column, over ``count`` copies (a map).

    ``variables``: MX selections of the unknowns x, each with its columns for every copy side by
    side, or one block that every copy shares; ``constants``: MX expressions free of x (the
    parameters, the data) shaped the same way."""

    function: ca.Function
    variables: tuple
    constants: tuple
    count: int = 1

    def value(self) -> ca.MX:
        """The function's output, a column per copy."""
        return self._mapped(self.function)(*self.variables, *self.constants)

    def _mapped(self, function: ca.Function) -> ca.Function:
        return function if self.count == 1 else function.map(self.count)

    def positions(self, x: ca.MX) -> np.ndarray:
        """(local variables, copies): where each copy's variables (vectorised, in order) lie in x."""
        n = x.shape[0]
        selections = ca.vertcat(*[ca.vec(v) for v in self.variables])
        jacobian = ca.Function("selection", [x], [ca.jacobian(selections, x)])(np.zeros(n))
        jacobian = sparse.csr_matrix(jacobian.sparse())
        if not (np.all(np.diff(jacobian.indptr) == 1) and np.all(jacobian.data == 1)):
            raise ValueError(f"{self.function.name()}: a variable input is not a selection of x")
        out, start = [], 0
        for i, v in enumerate(self.variables):
            rows, cols = v.shape
            index = jacobian.indices[start : start + rows * cols].reshape(rows, cols, order="F")
            start += rows * cols
            width = self.function.size2_in(i)
            shared = cols != width * self.count or self.count == 1
            blocks = [index if shared else index[:, k * width : (k + 1) * width] for k in range(self.count)]
            out.append(np.column_stack([block.ravel(order="F") for block in blocks]))
        return np.vstack(out)

    def derivative(self, kind: str, multipliers=None) -> tuple[ca.MX, np.ndarray, np.ndarray]:
        """A derivative of every copy in its variables: the Jacobian of the output ("jacobian"),
        the gradient ("gradient") or the Hessian ("hessian") of multipliers . output (a column
        per copy, or one that every copy shares). Returns the copies' nonzeros (MX, copy by copy)
        and each nonzero's row and column in one copy's (local) matrix."""
        f, n_var = self.function, len(self.variables)
        inputs = [ca.SX.sym(f"i{i}", f.sparsity_in(i)) for i in range(f.n_in())]
        local = ca.vertcat(*[ca.vec(v) for v in inputs[:n_var]])
        output = f(*inputs)
        arguments = [*self.variables, *self.constants]
        if kind != "jacobian":
            weights = ca.SX.sym("multipliers", f.size1_out(0))
            inputs.append(weights)
            arguments.append(multipliers)
            output = ca.dot(weights, output)
        if kind == "hessian":
            derivative = ca.hessian(output, local)[0]
        else:
            derivative = (ca.jacobian if kind == "jacobian" else ca.gradient)(output, local)
        rows, cols = derivative.sparsity().get_triplet()
        nonzeros = ca.Function(f"{kind}_{f.name()}", inputs, [ca.vertcat(*derivative.nonzeros())])
        return ca.vec(self._mapped(nonzeros)(*arguments)), np.asarray(rows, int), np.asarray(cols, int)


@dataclass(frozen=True)
class Derived:
    """An input of a :func:`term` computed inside it: ``function(*variables, *constants)``, its
    variables MX selections of x and its constants MX expressions free of x."""

    function: ca.Function
    variables: tuple
    constants: tuple


def term(function: ca.Function, arguments: list, x: ca.MX, count: int = 1) -> Term:
    """``function`` (SX) of ``arguments`` as a :class:`Term`: each argument a variable where it
    depends on x (a selection of it), a constant where not, or :class:`Derived`, computed inside
    the term's Function from its own variables and constants (a case's vector from unknowns)."""
    variables, constants, call = [], [], []
    for i, argument in enumerate(arguments):
        if isinstance(argument, Derived):
            inner = argument.function
            symbols = [ca.SX.sym(f"d{i}_{j}", inner.sparsity_in(j)) for j in range(inner.n_in())]
            n_var = len(argument.variables)
            variables += zip(symbols[:n_var], argument.variables)
            constants += zip(symbols[n_var:], argument.constants)
            call.append(inner(*symbols))
            continue
        symbol = ca.SX.sym(f"i{i}", function.sparsity_in(i))
        (variables if ca.depends_on(ca.MX(argument), x) else constants).append((symbol, argument))
        call.append(symbol)
    inputs = [symbol for symbol, _ in variables + constants]
    return Term(
        ca.Function(function.name(), inputs, [function(*call)]),
        tuple(argument for _, argument in variables),
        tuple(argument for _, argument in constants),
        count,
    )


def assembled(shape: tuple[int, int], parts: list[tuple[np.ndarray, np.ndarray, np.ndarray, ca.MX]]) -> ca.MX:
    """The sparse MX matrix of ``shape`` that sums, over ``parts`` (rows, columns, kept, values),
    each kept value (MX, a column of nonzeros, one per row and column) at its row and column."""
    rows = np.concatenate([r[keep] for r, _, keep, _ in parts])
    cols = np.concatenate([c[keep] for _, c, keep, _ in parts])
    sources, offset = [], 0
    for _, _, keep, _ in parts:
        sources.append(offset + np.flatnonzero(keep))
        offset += keep.size
    sources = np.concatenate(sources)
    pattern = sparse.csc_matrix((np.ones(rows.size), (rows, cols)), shape=shape)
    pattern.sum_duplicates()
    sparsity = ca.Sparsity(*shape, pattern.indptr.tolist(), pattern.indices.tolist())
    numbered = pattern.copy()
    numbered.data = np.arange(pattern.nnz) + 1.0  # each entry's place among the nonzeros
    place = np.asarray(numbered[rows, cols]).ravel().astype(int) - 1
    summing = sparse.csc_matrix((np.ones(rows.size), (place, sources)), shape=(pattern.nnz, offset))
    summing.sum_duplicates()
    layout = ca.Sparsity(*summing.shape, summing.indptr.tolist(), summing.indices.tolist())
    values = ca.vertcat(*[value for *_, value in parts])
    return ca.MX(sparsity, ca.mtimes(ca.DM(layout, summing.data), values))


def _copies(term: Term, x: ca.MX, kind: str, multipliers=None):
    """A term's derivative: its nonzeros' rows and columns (local, copy) and their MX values."""
    values, local_rows, local_cols = term.derivative(kind, multipliers)
    return term.positions(x), local_rows, local_cols, values


def hessian(x: ca.MX, terms: list[tuple[Term, ca.MX]]) -> ca.MX:
    """The upper triangle of the Hessian in x of the sum over ``terms`` of multipliers . output."""
    parts = []
    for term, multipliers in terms:
        positions, local_rows, local_cols, values = _copies(term, x, "hessian", multipliers)
        i, j = positions[local_rows, :], positions[local_cols, :]
        parts.append((i.ravel(order="F"), j.ravel(order="F"), (i <= j).ravel(order="F"), values))
    return assembled((x.shape[0], x.shape[0]), parts)


def gradient(x: ca.MX, terms: list[tuple[Term, ca.MX]]) -> ca.MX:
    """The gradient in x (a dense column) of the sum over ``terms`` of multipliers . output."""
    parts = []
    for term, multipliers in terms:
        positions, local_rows, _, values = _copies(term, x, "gradient", multipliers)
        i = positions[local_rows, :].ravel(order="F")
        parts.append((i, np.zeros_like(i), np.ones(i.size, bool), values))
    return ca.densify(assembled((x.shape[0], 1), parts))


def jacobian(x: ca.MX, terms: list[Term]) -> ca.MX:
    """The Jacobian in x of every term's outputs stacked (each term's columns one after another)."""
    parts, offset = [], 0
    for term in terms:
        positions, local_rows, local_cols, values = _copies(term, x, "jacobian")
        height = term.function.size1_out(0)
        copies = np.arange(term.count)[None, :]
        i = offset + local_rows[:, None] + height * copies
        j = positions[local_cols, :]
        parts.append((i.ravel(order="F"), j.ravel(order="F"), np.ones(i.size, bool), values))
        offset += height * term.count
    return assembled((offset, x.shape[0]), parts)


def nlp(x: ca.MX, p: ca.MX, constraints: list[Term], objective: list[tuple[Term, ca.MX]]):
    """An NLP of terms as nlpsol takes it: (x, p, f, g), g every constraint term's outputs in
    turn and f the sum of each objective term's outputs times its weight (MX free of x), and its
    derivatives' Functions as nlpsol's options take them (grad_f, jac_g, hess_lag)."""
    g = ca.vertcat(*[ca.vec(term.value()) for term in constraints])
    f = sum(weight * ca.sum2(term.value()) for term, weight in objective)
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.shape[0])
    weighted, offset = [], 0
    for term in constraints:
        rows = term.function.size1_out(0)
        size = rows * term.count
        weighted.append((term, ca.reshape(lam_g[offset : offset + size], rows, term.count)))
        offset += size
    weighted += [(term, lam_f * weight) for term, weight in objective]
    derivatives = {
        "grad_f": ca.Function("nlp_grad_f", [x, p], [f, gradient(x, objective)], NAMES, ["f", "grad_f_x"]),
        "jac_g": ca.Function("nlp_jac_g", [x, p], [g, jacobian(x, constraints)], NAMES, ["g", "jac_g_x"]),
        "hess_lag": ca.Function(
            "nlp_hess_l",
            [x, p, lam_f, lam_g],
            [hessian(x, weighted)],
            [*NAMES, "lam_f", "lam_g"],
            ["triu_hess_gamma_x_x"],
        ),
    }
    return {"x": x, "p": p, "f": f, "g": g}, derivatives
