"""A batch's cases as columns of parameter vectors: one problem with some of its scalar inputs
changed, case by case, built and checked at once instead of as a Problem per case.

A case's column and verdict are those of :meth:`Problem.with_values` with its values: the
changed values are checked by the sections' :data:`~casadi_shock.problem.sections.LIMITS`
(:func:`~casadi_shock.problem.sections.within`) and converted to the model's units by
:func:`~casadi_shock.problem.conversion.converted_values`, a column at a time, and each case's
numbers then pass the model's checks (:func:`~casadi_shock.problem.checks.check_parameters`).
A refused case's reason is :meth:`Problem.with_values`' own, asked of that case alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from casadi_shock.errors import ProblemError
from casadi_shock.physics.parameters import Parameters
from casadi_shock.problem import keys
from casadi_shock.problem.checks import check_parameters
from casadi_shock.problem.conversion import converted_values
from casadi_shock.problem.sections import within

if TYPE_CHECKING:
    from casadi_shock.problem.problem import Problem


@dataclass(frozen=True)
class Columns:
    """The cases of a batch: a parameter vector per case, and the Parameters of each case its
    checks take (None for a refused one)."""

    vectors: np.ndarray  # (parameter vector size, cases)
    parameters: list[Parameters | None]

    @property
    def taken(self) -> np.ndarray:
        """Which cases pass every check of their inputs."""
        return np.array([p is not None for p in self.parameters], dtype=bool)


def columns(problem: Problem, values: dict[str, np.ndarray]) -> Columns | None:
    """The cases of ``problem`` with the inputs named by dotted keys set to each column's values
    in turn (one entry of every column a case). None where that is not a job for columns: a
    reefed problem, a key that is neither one of the problem's scalar inputs nor a coefficient
    of its polynomials (the other unit system's word, an unknown key), or two keys of one input
    (``inflation.area.2`` and ``inflation.area.02``): then each case is a
    :meth:`Problem.with_values`, which says what is wrong or takes the last of the two.
    """
    if problem.reefing or not values:
        return None
    n = problem.parameters().n_coefficients()
    try:
        rows = {key: keys.vector_index(problem, key, n) for key in values}
    except ProblemError:
        return None
    if len(set(rows.values())) < len(rows):
        return None
    fields = keys.scalar_inputs(problem)
    count = len(next(iter(values.values())))
    vectors = np.repeat(problem.parameters().vector(n)[:, None], count, axis=1)
    taken = np.ones(count, dtype=bool)
    for key, column in values.items():
        column = np.asarray(column, dtype=float)
        if key not in fields:  # a polynomial's coefficient: any finite number, as given
            vectors[rows[key]] = column
            taken &= np.isfinite(column)
            continue
        for name in (key, *(k for k in keys.following(problem, key) if k not in values)):
            model, converted = converted_values(problem, name, column)
            vectors[keys.vector_index(problem, name, n)] = model
            taken &= converted
        taken &= within(key, column)
    parameters: list[Parameters | None] = [None] * count
    for case in np.flatnonzero(taken).tolist():
        made = Parameters.of_vector(vectors[:, case], n)
        try:
            check_parameters(made)
        except ProblemError:
            continue
        parameters[case] = made
    return Columns(vectors, parameters)
