"""The sections of a problem, as in the problem file: frozen dataclasses that check their values
on construction, each check naming the file's dotted key."""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from casadi_shock.errors import ProblemError
from casadi_shock.physics.published import COMBINATIONS


def _number(key: str, value: Any, bounds: tuple = (None, None, None, None)) -> float:
    """``value`` as a float, or a ProblemError naming ``key``; ``bounds``: (above, minimum,
    below, maximum), None where there is none (:data:`BOUNDS`)."""
    above, minimum, below, maximum = bounds
    if type(value) is not float:  # a float, as a calibration's or a batch's every value is
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
            raise ProblemError(f"{key} must be a number, got {value!r}")
        try:
            value = float(value)
        except OverflowError:
            raise ProblemError(f"{key} must be finite, got a whole number too large for a float") from None
    if not math.isfinite(value):
        raise ProblemError(f"{key} must be finite, got {value}")
    if above is not None and not value > above:
        raise ProblemError(f"{key} must be greater than {above:g}, got {value:g}")
    if minimum is not None and value < minimum:
        raise ProblemError(f"{key} must be at least {minimum:g}, got {value:g}")
    if below is not None and not value < below:
        raise ProblemError(f"{key} must be less than {below:g}, got {value:g}")
    if maximum is not None and value > maximum:
        raise ProblemError(f"{key} must be at most {maximum:g}, got {value:g}")
    return value


def within(key: str, values: np.ndarray) -> np.ndarray:
    """Which of many values of a number ``key`` :func:`_number` takes by :data:`LIMITS` (a
    batch's column of them, checked at once): the same comparisons, on an array."""
    limits = LIMITS[key]
    ok = np.isfinite(values)
    if "above" in limits:
        ok &= values > limits["above"]
    if "minimum" in limits:
        ok &= values >= limits["minimum"]
    if "below" in limits:
        ok &= values < limits["below"]
    if "maximum" in limits:
        ok &= values <= limits["maximum"]
    return ok


#: The limits of each number of the sections below, by dotted key: the one table by which a
#: section checks its value (:func:`_number`) and a batch a column of values (:func:`within`).
LIMITS: dict[str, dict[str, float]] = {
    "parachute.diameter": {"above": 0},
    "parachute.line_length": {"above": 0},
    "parachute.weight": {"minimum": 0},
    "parachute.suspension_weight": {"minimum": 0},
    "parachute.mass": {"minimum": 0},
    "parachute.suspension_mass": {"minimum": 0},
    "load.weight": {"above": 0},
    "load.mass": {"above": 0},
    "load.drag_area": {"minimum": 0},
    "deployment.velocity": {"above": 0},
    "deployment.angle": {"minimum": 0, "maximum": 180},
    "deployment.altitude": {},
    "deployment.density": {"above": 0},
    "deployment.until": {"above": 0},
    "model.drag_coefficient": {"above": 0},
    "model.steady_area_ratio": {"above": 0, "maximum": 1},
    # (C_D S)_i of Eq 29 as a share of the steady C_Dp S_pmax: more would open before inflating
    "model.initial_drag_fraction": {"minimum": 0, "maximum": 1},
    "model.drag_only_until": {"minimum": 0, "below": 1},
    "measured.max_force": {"above": 0},
    "measured.filling_time": {"above": 0},
    # each reefing line's, reefing.N.<name> in a file
    "reefing.line_length": {"above": 0},
    "reefing.area_ratio": {"above": 0, "below": 1},
    "reefing.cutter_time": {"above": 0},
}
#: :data:`LIMITS` as :func:`_number` takes them, by section and name.
BOUNDS: dict[tuple[str, str], tuple[str, tuple]] = {
    tuple(key.split(".")): (key, tuple(limits.get(b) for b in ("above", "minimum", "below", "maximum")))
    for key, limits in LIMITS.items()
}


def _coefficients(key: str, value: Any) -> tuple[float, ...] | None:
    if value is None:
        return None
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise ProblemError(f"{key} must be a list of coefficients, got {value!r}")
    out = tuple(_number(f"{key}[{i}]", c) for i, c in enumerate(value))
    if not out:
        raise ProblemError(f"{key} must have at least one coefficient")
    return out


class _Section:
    """Sets checked values on a frozen dataclass."""

    _key: str  # the section's name in the problem file

    def _set(self, name: str, value: Any) -> None:
        object.__setattr__(self, name, value)

    def _check(self, *names: str, optional: bool = False) -> None:
        """Each named field as a float within its :data:`LIMITS` (None left None where optional)."""
        for name in names:
            value = getattr(self, name)
            if not (optional and value is None):
                key, bounds = BOUNDS[self._key, name]
                self._set(name, _number(key, value, bounds))


@dataclass(frozen=True)
class Parachute(_Section):
    """``[parachute]``: D_o, L_s (default D_o), and the parachute's and suspension's weights
    (imperial, lbf) or masses (SI, kg), default 0."""

    diameter: float
    line_length: float | None = None
    weight: float | None = None
    suspension_weight: float | None = None
    mass: float | None = None
    suspension_mass: float | None = None

    _key = "parachute"

    def __post_init__(self) -> None:
        self._check("diameter")
        self._check("line_length", "weight", "suspension_weight", "mass", "suspension_mass", optional=True)


@dataclass(frozen=True)
class Load(_Section):
    """``[load]``: the suspended load's weight (imperial) or mass (SI), and (C_D S)_s; or
    ``tethered = true`` for a canopy held in a stream of constant speed v_s (a wind tunnel),
    whose load's weight may be left out."""

    weight: float | None = None
    mass: float | None = None
    drag_area: float = 0.0
    tethered: bool = False

    _key = "load"

    def __post_init__(self) -> None:
        self._check("weight", "mass", optional=True)
        self._check("drag_area")
        if not isinstance(self.tethered, (bool, np.bool_)):
            raise ProblemError(f"load.tethered must be true or false, got {self.tethered!r}")
        self._set("tethered", bool(self.tethered))


@dataclass(frozen=True)
class Deployment(_Section):
    """``[deployment]``: v_s, theta_s in degrees from the downward vertical, exactly one of
    ``altitude`` (ISA density there; ft or m) and ``density`` (slug/ft^3 or kg/m^3), and
    optionally ``until``, the time after snatch (s) to which the solve runs on past full inflation
    under the open canopy."""

    velocity: float
    angle: float = 90.0
    altitude: float | None = None
    density: float | None = None
    until: float | None = None

    _key = "deployment"

    def __post_init__(self) -> None:
        self._check("velocity", "angle")
        self._check("altitude", "density", "until", optional=True)
        if (self.altitude is None) == (self.density is None):
            raise ProblemError("deployment needs exactly one of altitude and density")


@dataclass(frozen=True)
class Inflation(_Section):
    """``[inflation]``: a published ``combination`` and/or explicit ``area`` and ``inflow``
    coefficients in ascending powers of T, which override the combination's."""

    combination: int | None = None
    area: tuple[float, ...] | None = None
    inflow: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if self.combination is not None and (
            isinstance(self.combination, bool)
            or not isinstance(self.combination, numbers.Integral)
            or self.combination not in COMBINATIONS
        ):
            raise ProblemError(
                f"inflation.combination must be one of {sorted(COMBINATIONS)}"
                f" (the combinations with published coefficients), got {self.combination!r}"
            )
        self._set("area", _coefficients("inflation.area", self.area))
        self._set("inflow", _coefficients("inflation.inflow", self.inflow))
        if self.combination is None and (self.area is None or self.inflow is None):
            raise ProblemError("inflation needs a combination, or both area and inflow")

    def polynomials(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(area, inflow) coefficients, explicit ones before the combination's."""
        published = COMBINATIONS.get(self.combination)
        area = self.area if self.area is not None else published.area
        inflow = self.inflow if self.inflow is not None else published.inflow
        return area, inflow


@dataclass(frozen=True)
class Reefing(_Section):
    """``[[reefing]]``: one table per reefing line, in cutting order: ``line_length`` L_r (ft or
    m), ``area_ratio`` k_r, ``cutter_time`` t_c (s from snatch), and optionally the ``area`` and
    ``inflow`` coefficients of the stage that ends at this line (default: from the combination)."""

    line_length: float
    area_ratio: float
    cutter_time: float
    area: tuple[float, ...] | None = None
    inflow: tuple[float, ...] | None = None
    #: The line's place in the file, from 1, for the keys its messages name.
    number: int = dataclasses.field(default=1, compare=False)

    def __post_init__(self) -> None:
        key = f"reefing.{self.number}"
        for name in ("line_length", "area_ratio", "cutter_time"):
            self._set(name, _number(f"{key}.{name}", getattr(self, name), BOUNDS["reefing", name][1]))
        self._set("area", _coefficients(f"{key}.area", self.area))
        self._set("inflow", _coefficients(f"{key}.inflow", self.inflow))


@dataclass(frozen=True)
class ModelConstants(_Section):
    """``[model]``: the report's constants C_Dp (Section II.B.5), k = S_pmax/S_o (II.B.3), the
    initial drag fraction of Eq 29 and T_0 (II.B.1)."""

    drag_coefficient: float = 1.786
    steady_area_ratio: float = 0.42
    initial_drag_fraction: float = 0.01
    drag_only_until: float = 0.15

    _key = "model"

    def __post_init__(self) -> None:
        self._check("drag_coefficient", "steady_area_ratio", "initial_drag_fraction", "drag_only_until")


@dataclass(frozen=True)
class Measured(_Section):
    """``[measured]``: the test's F_max and t_f, for comparison and plots."""

    max_force: float | None = None
    filling_time: float | None = None

    _key = "measured"

    def __post_init__(self) -> None:
        self._check("max_force", "filling_time", optional=True)
