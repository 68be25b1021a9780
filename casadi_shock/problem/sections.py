"""A problem: the numbers of one parachute, load and deployment, checked on construction.

The sections mirror the problem file (``[parachute]``, ``[load]``, ``[deployment]``,
``[inflation]``, ``[model]``, ``[measured]``) and every check names the file's dotted key.
:meth:`Problem.parameters` converts to the model's consistent units: imperial problems are in
ft, lbf, slug and s and give weights; SI problems are in m, kg, N and s and give masses.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import Any

import ambiance
import casadi as ca
import numpy as np

from casadi_shock import model
from casadi_shock.errors import ProblemError
from casadi_shock.parameters import Parameters
from casadi_shock.tables import COMBINATIONS

#: Standard gravity by unit system, ft/s^2 and m/s^2.
GRAVITY = {"imperial": 32.174, "SI": 9.80665}
#: 1 ft in m, and 1 slug/ft^3 in kg/m^3 (14.59390294 kg / 0.3048^3 m^3).
FOOT = 0.3048
SLUG_PER_CUBIC_FOOT = 14.59390294 / FOOT**3


def _number(
    key: str,
    value: Any,
    *,
    minimum: float | None = None,
    above: float | None = None,
    maximum: float | None = None,
    below: float | None = None,
) -> float:
    """``value`` as a float, or a ProblemError naming ``key``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProblemError(f"{key} must be a number, got {value!r}")
    value = float(value)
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


def _optional(key: str, value: Any, **limits: float) -> float | None:
    return None if value is None else _number(key, value, **limits)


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

    def _set(self, name: str, value: Any) -> None:
        object.__setattr__(self, name, value)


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

    def __post_init__(self) -> None:
        self._set("diameter", _number("parachute.diameter", self.diameter, above=0))
        self._set("line_length", _optional("parachute.line_length", self.line_length, above=0))
        for name in ("weight", "suspension_weight", "mass", "suspension_mass"):
            self._set(name, _optional(f"parachute.{name}", getattr(self, name), minimum=0))


@dataclass(frozen=True)
class Load(_Section):
    """``[load]``: the suspended load's weight (imperial) or mass (SI), and (C_D S)_s."""

    weight: float | None = None
    mass: float | None = None
    drag_area: float = 0.0

    def __post_init__(self) -> None:
        self._set("weight", _optional("load.weight", self.weight, above=0))
        self._set("mass", _optional("load.mass", self.mass, above=0))
        self._set("drag_area", _number("load.drag_area", self.drag_area, minimum=0))


@dataclass(frozen=True)
class Deployment(_Section):
    """``[deployment]``: v_s, theta_s in degrees from the downward vertical, and exactly one of
    ``altitude`` (ISA density there; ft or m) and ``density`` (slug/ft^3 or kg/m^3)."""

    velocity: float
    angle: float = 90.0
    altitude: float | None = None
    density: float | None = None

    def __post_init__(self) -> None:
        self._set("velocity", _number("deployment.velocity", self.velocity, above=0))
        self._set("angle", _number("deployment.angle", self.angle, minimum=0, maximum=180))
        self._set("altitude", _optional("deployment.altitude", self.altitude))
        self._set("density", _optional("deployment.density", self.density, above=0))
        if (self.altitude is None) == (self.density is None):
            raise ProblemError("deployment needs exactly one of altitude and density")


@dataclass(frozen=True)
class Inflation(_Section):
    """``[inflation]``: a published ``combination`` (1, 4, 5, 6, 11) and/or explicit ``area`` and
    ``inflow`` coefficients in ascending powers of T; an explicit one overrides the
    combination's."""

    combination: int | None = None
    area: tuple[float, ...] | None = None
    inflow: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if self.combination is not None and (
            isinstance(self.combination, bool) or self.combination not in COMBINATIONS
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
class ModelConstants(_Section):
    """``[model]``: the report's constants C_Dp (Section II.B.5), k = S_pmax/S_o (II.B.3), the
    initial drag fraction of Eq 29 and T_0 (II.B.1)."""

    drag_coefficient: float = 1.786
    steady_area_ratio: float = 0.42
    initial_drag_fraction: float = 0.01
    drag_only_until: float = 0.15

    def __post_init__(self) -> None:
        self._set("drag_coefficient", _number("model.drag_coefficient", self.drag_coefficient, above=0))
        self._set(
            "steady_area_ratio",
            _number("model.steady_area_ratio", self.steady_area_ratio, above=0, maximum=1),
        )
        self._set(
            "initial_drag_fraction",
            _number("model.initial_drag_fraction", self.initial_drag_fraction, minimum=0),
        )
        self._set(
            "drag_only_until",
            _number("model.drag_only_until", self.drag_only_until, minimum=0, below=1),
        )


@dataclass(frozen=True)
class Measured(_Section):
    """``[measured]``: the test's F_max and t_f, for comparison and plots."""

    max_force: float | None = None
    filling_time: float | None = None

    def __post_init__(self) -> None:
        self._set("max_force", _optional("measured.max_force", self.max_force, above=0))
        self._set("filling_time", _optional("measured.filling_time", self.filling_time, above=0))


@dataclass(frozen=True)
class Problem:
    """One case: parachute, load, deployment, inflation functions and the model's constants.

    Every value is checked on construction; bad input raises :class:`ProblemError` naming the
    problem-file key.
    """

    parachute: Parachute
    load: Load
    deployment: Deployment
    inflation: Inflation
    model: ModelConstants = field(default_factory=ModelConstants)
    measured: Measured = field(default_factory=Measured)
    name: str = ""
    units: str = "imperial"

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ProblemError(f"name must be a string, got {self.name!r}")
        if self.units not in GRAVITY:
            raise ProblemError(f"units must be 'imperial' or 'SI', got {self.units!r}")
        self._check_units()
        params = self._parameters()
        object.__setattr__(self, "_checked_parameters", params)  # frozen: set once, here
        lowest, highest = _area_extremes(params)
        _check_area(params, lowest)
        _check_geometry(params, highest)
        _check_inflow(params)

    def _check_units(self) -> None:
        given, other = ("weight", "mass") if self.units == "imperial" else ("mass", "weight")
        for section, names in (("parachute", ("", "suspension_")), ("load", ("",))):
            for prefix in names:
                if getattr(getattr(self, section), prefix + other) is not None:
                    raise ProblemError(
                        f"{section}.{prefix}{other} is not used with units = {self.units!r};"
                        f" give {section}.{prefix}{given}"
                    )
        if getattr(self.load, given) is None:
            raise ProblemError(f"missing key load.{given}")

    def parameters(self) -> Parameters:
        """The model's numbers in consistent units (masses, angle in radians, density)."""
        return self._checked_parameters

    def _parameters(self) -> Parameters:
        g = GRAVITY[self.units]
        area, inflow = self.inflation.polynomials()
        chute = self.parachute
        return Parameters(
            load_mass=self._mass(self.load.weight, self.load.mass, g),
            suspension_mass=self._mass(chute.suspension_weight, chute.suspension_mass, g),
            parachute_mass=self._mass(chute.weight, chute.mass, g),
            load_drag_area=self.load.drag_area,
            diameter=chute.diameter,
            line_length=chute.diameter if chute.line_length is None else chute.line_length,
            density=self.density(),
            velocity=self.deployment.velocity,
            angle=math.radians(self.deployment.angle),
            gravity=g,
            drag_coefficient=self.model.drag_coefficient,
            steady_area_ratio=self.model.steady_area_ratio,
            initial_drag_fraction=self.model.initial_drag_fraction,
            drag_only_until=self.model.drag_only_until,
            area=area,
            inflow=inflow,
        )

    def _mass(self, weight: float | None, mass: float | None, g: float) -> float:
        if self.units == "imperial":
            return 0.0 if weight is None else weight / g
        return 0.0 if mass is None else mass

    def density(self) -> float:
        """rho: as given, or the ICAO standard atmosphere's at the deployment altitude."""
        if self.deployment.density is not None:
            return self.deployment.density
        rho = isa_density(self.altitude_in_metres(self.deployment.altitude))
        return rho / SLUG_PER_CUBIC_FOOT if self.units == "imperial" else rho

    def altitude_in_metres(self, altitude: float) -> float:
        """An altitude in this problem's length unit, in metres."""
        return altitude * (FOOT if self.units == "imperial" else 1.0)

    def value(self, key: str) -> float:
        """The input named by a dotted problem-file key (``inflation.area.K`` for a coefficient).

        An unset weight or mass is 0 and an unset line length is the diameter, their defaults.
        """
        section, name = self._split(key)
        if section == "inflation":
            which, _, index = name.partition(".")
            coefficients = self.inflation.polynomials()[which == "inflow"]
            if not index.isdigit() or int(index) >= len(coefficients):
                raise ProblemError(f"{key}: no such coefficient (the polynomial has {len(coefficients)})")
            return float(coefficients[int(index)])
        value = getattr(getattr(self, section), name)
        if value is not None:
            return float(value)
        if key == "parachute.line_length":
            return self.parachute.diameter
        if name.endswith(("weight", "mass")):
            return 0.0
        raise ProblemError(f"{key} is not set in this problem")

    def with_value(self, key: str, value: float) -> Problem:
        """The same case with one input, named by its dotted key, set to ``value`` (checked)."""
        return self.with_values({key: value})

    def with_values(self, changes: dict[str, float]) -> Problem:
        """The same case with inputs named by dotted keys changed, checked once for all."""
        sections: dict[str, dict] = {}
        area, inflow = (list(c) for c in self.inflation.polynomials())
        for key, value in changes.items():
            section, name = self._split(key)
            if section == "inflation":
                self.value(key)
                which, _, index = name.partition(".")
                (area if which == "area" else inflow)[int(index)] = value
                sections["inflation"] = {}
            else:
                sections.setdefault(section, {})[name] = value
        replaced = {
            section: dataclasses.replace(getattr(self, section), **names)
            for section, names in sections.items()
            if section != "inflation"
        }
        if "inflation" in sections:
            replaced["inflation"] = Inflation(area=tuple(area), inflow=tuple(inflow))
        return dataclasses.replace(self, **replaced)

    def _split(self, key: str) -> tuple[str, str]:
        section, _, name = key.partition(".")
        if section == "inflation" and name.partition(".")[0] in ("area", "inflow"):
            return section, name
        numbers = {"parachute", "load", "deployment", "model"}
        if section not in numbers or name not in {f.name for f in dataclasses.fields(getattr(self, section))}:
            raise ProblemError(f"unknown input {key!r}")
        return section, name

    def with_combination(self, combination: int) -> Problem:
        """The same case with a published combination's area and inflow functions."""
        return dataclasses.replace(self, inflation=Inflation(combination=combination))


#: ISA densities already computed, by altitude in metres (a batch fills it in one call).
_ISA_DENSITIES: dict[float, float] = {}
_ISA_REMEMBERED = 100_000


def isa_density(metres: float) -> float:
    """ICAO standard atmosphere density at a geometric altitude, kg/m^3 (by ``ambiance``)."""
    rho = _ISA_DENSITIES.get(metres)  # one look-up: another thread may clear the dict meanwhile
    if rho is None:
        try:
            rho = float(ambiance.Atmosphere(metres).density[0])
        except ValueError as error:
            raise ProblemError(f"deployment.altitude is outside the standard atmosphere: {error}") from None
        _remember_isa({metres: rho})
    return rho


def prepare_isa_densities(metres: np.ndarray) -> None:
    """Compute the ISA densities of many altitudes in one vectorised ``ambiance`` call, so that
    the cases of a batch find them ready; altitudes outside the atmosphere are left for
    :func:`isa_density` to refuse one by one."""
    metres = np.unique(np.asarray(metres, dtype=float))
    inside = metres[(metres >= ambiance.CONST.h_min) & (metres <= ambiance.CONST.h_max)]
    if inside.size:
        _remember_isa(dict(zip(inside.tolist(), ambiance.Atmosphere(inside).density.tolist())))


def _remember_isa(densities: dict[float, float]) -> None:
    if len(_ISA_DENSITIES) + len(densities) > _ISA_REMEMBERED:
        _ISA_DENSITIES.clear()
    _ISA_DENSITIES.update(densities)


def _area_extremes(params: Parameters) -> tuple[float, float]:
    """Minimum and maximum of a(T) on [T_0, 1], at the ends or where a'(T) = 0."""
    return _polynomial_extremes(tuple(params.area), params.drag_only_until)


@functools.lru_cache(maxsize=256)
def _polynomial_extremes(area: tuple[float, ...], T0: float) -> tuple[float, float]:
    a = np.polynomial.Polynomial(area)
    candidates = [T0, 1.0]
    for root in a.deriv().roots():
        if abs(root.imag) < 1e-12 and T0 < root.real < 1.0:
            candidates.append(root.real)
    values = a(np.array(candidates))
    return float(values.min()), float(values.max())


def _check_area(params: Parameters, lowest: float) -> None:
    if not lowest > 0:
        raise ProblemError(
            f"inflation.area: a(T) = S_p/S_o must be positive on [T_0, 1] = "
            f"[{params.drag_only_until:g}, 1], its minimum there is {lowest:.4g}"
        )


def _check_geometry(params: Parameters, highest: float) -> None:
    largest = model.projected_diameter(params, max(highest, params.steady_area_ratio))
    if not model.geometry_margin(params, largest) > 0:
        raise ProblemError(
            "parachute.line_length: the canopy shape of Eqs 17-18 has no real volume: it needs"
            f" 2 L_s + D_o > 2.33 D_p, but D_p reaches {largest:.4g} with"
            f" L_s = {params.line_length:.4g}, D_o = {params.diameter:.4g}"
        )


def _check_inflow(params: Parameters) -> None:
    """Eq 27 needs inflow: its integral at the snatch speed must bring air in."""
    inflow, to_fill = _inflow_numbers(params.n_coefficients(), params.vector())
    if not inflow > 0:
        raise ProblemError(
            "inflation.inflow: the inflow integral of Eq 27 over [T_0, 1] is not positive,"
            " so the canopy never fills"
        )
    if not to_fill > 0:
        raise ProblemError(
            "inflation.area: the canopy at T_0 already holds V_max (Eq 27 has nothing to fill);"
            " a(T_0) must be below model.steady_area_ratio"
        )


def _inflow_numbers(n_coefficients: int, p: np.ndarray) -> tuple[float, float]:
    """Eq 27's inflow integral at unit speed (it scales with the speed) and V_max - V(T_0),
    remembered by the inputs they depend on (a sweep of speed or load computes them once)."""
    _, depends = _inflow_checks(n_coefficients)
    return _inflow_numbers_of(n_coefficients, tuple(p[depends]))


@functools.lru_cache(maxsize=4096)
def _inflow_numbers_of(n_coefficients: int, inputs: tuple[float, ...]) -> tuple[float, float]:
    function, depends = _inflow_checks(n_coefficients)
    p = np.zeros(function.size1_in(0))
    p[depends] = inputs
    return tuple(float(v) for v in np.asarray(function(p)).ravel())


@functools.lru_cache(maxsize=None)
def _inflow_checks(n_coefficients: int) -> tuple[ca.Function, np.ndarray]:
    """p -> (Eq 27's inflow integral at unit speed by 40-point Gauss, V_max - V(T_0)), and the
    entries of p they depend on."""
    P, p = Parameters.symbolic(n_coefficients)
    nodes, weights = np.polynomial.legendre.leggauss(40)
    T0 = P.drag_only_until
    T = [T0 + (1 - T0) * (x + 1) / 2 for x in nodes]
    integral = sum(w * model.continuity_integrand(P, T_i, 1.0) for T_i, w in zip(T, weights))
    outputs = ca.cse(ca.vertcat(integral, model.volume_to_fill(P)))
    depends = np.flatnonzero([ca.depends_on(outputs, p[i]) for i in range(p.shape[0])])
    return ca.Function("inflow_checks", [p], [outputs]), depends
