"""A batch's cases as columns of parameter vectors: one problem with some scalar inputs changed
case by case, checked and converted a column at a time instead of as a Problem per case.

A case's column and verdict are those of :meth:`Problem.with_values` with its values; a refused
case's reason is asked of :meth:`Problem.with_values` for that case alone.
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
    in turn. None for a chained problem (reefed, or run past full inflation), a key that is not a
    scalar input or coefficient of the problem, or two keys of one input (``inflation.area.2``,
    ``inflation.area.02``): each case
    is then a :meth:`Problem.with_values`.
    """
    if problem.chained or not values:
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
