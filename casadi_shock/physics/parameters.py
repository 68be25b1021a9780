"""The numbers of one case, in consistent units, as the model and the solver see them: floats, or
CasADi symbols in the order of the parameter vector (:data:`SCALARS`, then the two polynomials)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

#: Scalar fields, in the order they take in the parameter vector.
SCALARS = (
    "load_mass",
    "suspension_mass",
    "parachute_mass",
    "load_drag_area",
    "diameter",
    "line_length",
    "density",
    "velocity",
    "angle",
    "gravity",
    "drag_coefficient",
    "steady_area_ratio",
    "initial_drag_fraction",
    "drag_only_until",
    "tethered",
)

#: Polynomials are padded with zeros to at least this many coefficients (the report's degree 10),
#: so that one transcription serves every published combination.
MIN_COEFFICIENTS = 11


@dataclass(frozen=True)
class Parameters:
    """One case in consistent units (angle in radians, masses, not weights).

    Attributes
    ----------
    load_mass, suspension_mass, parachute_mass
        m_s, m_ss and m_p.
    load_drag_area
        (C_D S)_s.
    diameter, line_length
        D_o and L_s.
    density
        rho, constant during the opening.
    velocity, angle
        v_s and theta_s (radians from the downward vertical) at snatch.
    gravity
        g, in the length unit of the case.
    drag_coefficient, steady_area_ratio, initial_drag_fraction, drag_only_until
        C_Dp, k = S_pmax/S_o, the 0.01 of Eq 29 and T_0.
    tethered
        1 for a canopy held in a stream of constant speed v_s (an extension of the model), else 0.
    area, inflow
        Coefficients of a(T) = S_p/S_o and b(T) = v_in*/v in ascending powers of T.
    """

    load_mass: Any
    suspension_mass: Any
    parachute_mass: Any
    load_drag_area: Any
    diameter: Any
    line_length: Any
    density: Any
    velocity: Any
    angle: Any
    gravity: Any
    drag_coefficient: Any
    steady_area_ratio: Any
    initial_drag_fraction: Any
    drag_only_until: Any
    area: Any
    inflow: Any
    tethered: Any = 0.0

    @classmethod
    def symbolic(cls, n_coefficients: int) -> tuple[Parameters, ca.SX]:
        """Symbols for every field and the column that stacks them in vector order."""
        p = ca.SX.sym("p", vector_size(n_coefficients))
        return cls.of_column(p, n_coefficients), p

    @classmethod
    def of_column(cls, p: ca.SX, n_coefficients: int) -> Parameters:
        """The fields as entries of a column in vector order (a longer column's first entries)."""
        scalars = {name: p[i] for i, name in enumerate(SCALARS)}
        start = coefficient_index("area", 0, n_coefficients)
        area = p[start : start + n_coefficients]
        inflow = p[start + n_coefficients : start + 2 * n_coefficients]
        return cls(**scalars, area=area, inflow=inflow)

    @classmethod
    def of_vector(cls, vector: np.ndarray, n_coefficients: int) -> Parameters:
        """The numeric case of a parameter vector (polynomials of ``n_coefficients`` terms, as
        padded): the inverse of :meth:`vector`."""
        values = vector.tolist()
        start = len(SCALARS)
        made = cls(
            **dict(zip(SCALARS, values)),
            area=tuple(values[start : start + n_coefficients]),
            inflow=tuple(values[start + n_coefficients : start + 2 * n_coefficients]),
        )
        object.__setattr__(made, "_vector", (n_coefficients, np.array(vector, dtype=float)))
        return made

    def n_coefficients(self) -> int:
        """How many coefficients the polynomials need once padded to a common length."""
        return max(MIN_COEFFICIENTS, len(self.area), len(self.inflow))

    def vector(self, n_coefficients: int | None = None) -> np.ndarray:
        """The numeric parameter vector, polynomials padded with zeros to ``n_coefficients``."""
        n = self.n_coefficients() if n_coefficients is None else n_coefficients
        kept = self.__dict__.get("_vector")  # made once: a case's checks and its batch both ask
        if kept is not None and kept[0] == n:
            return kept[1].copy()
        if n < max(len(self.area), len(self.inflow)):
            raise ValueError(f"a polynomial has more than {n} coefficients")
        padding = [0.0] * n
        vector = np.array(
            [
                *(float(getattr(self, name)) for name in SCALARS),
                *self.area,
                *padding[len(self.area) :],
                *self.inflow,
                *padding[len(self.inflow) :],
            ],
            dtype=float,
        )
        object.__setattr__(self, "_vector", (n, vector))  # frozen: not a field, not compared
        return vector.copy()

    def replace(self, **changes: Any) -> Parameters:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)


def tethered_of(p: np.ndarray) -> bool:
    """Whether a parameter vector is a tethered canopy's (whose phases are other Functions)."""
    return bool(p[SCALARS.index("tethered")])


def coefficients_of(p: np.ndarray) -> int:
    """The length of the polynomials of an unreefed opening's parameter vector (its length says it)."""
    return (len(p) - len(SCALARS)) // 2


def vector_size(n_coefficients: int) -> int:
    """The length of the parameter vector with polynomials of ``n_coefficients`` terms."""
    return len(SCALARS) + 2 * n_coefficients


def coefficient_index(polynomial: str, k: int, n_coefficients: int) -> int:
    """Where coefficient k of the "area" or the "inflow" polynomial lies in the parameter vector."""
    return len(SCALARS) + (0 if polynomial == "area" else n_coefficients) + k
