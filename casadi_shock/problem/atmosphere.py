"""The ICAO standard atmosphere (by ``ambiance``): density at an altitude and its derivative."""

from __future__ import annotations

import functools
import importlib
import sys
import types

import numpy as np

from casadi_shock.errors import ProblemError


class _DeferredOptimize(types.ModuleType):
    """Stands in for scipy.optimize, slow to import, while ``ambiance`` imports: ambiance calls it
    only to invert the atmosphere, and the real module is imported at its first use."""

    def __getattr__(self, name: str):
        if sys.modules.get(self.__name__) is self:  # used while ambiance is being imported
            del sys.modules[self.__name__]
        return getattr(importlib.import_module(self.__name__), name)


def _import_ambiance() -> types.ModuleType:
    """``ambiance``, with scipy.optimize deferred for its import where neither is imported yet."""
    if "ambiance" in sys.modules or "scipy.optimize" in sys.modules:
        return importlib.import_module("ambiance")
    stand_in = _DeferredOptimize("scipy.optimize")
    sys.modules["scipy.optimize"] = stand_in
    try:
        return importlib.import_module("ambiance")
    finally:
        if sys.modules.get("scipy.optimize") is stand_in:
            del sys.modules["scipy.optimize"]


ambiance = _import_ambiance()

#: ISA densities already computed, by altitude in metres (a batch fills it in one call).
_ISA_DENSITIES: dict[float, float] = {}
_ISA_REMEMBERED = 100_000


def isa_range() -> tuple[float, float]:
    """The geometric altitudes the standard atmosphere covers, m."""
    return float(ambiance.CONST.h_min), float(ambiance.CONST.h_max)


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


def isa_altitude(density: float) -> float:
    """The geometric altitude (m) of a density (kg/m^3) of the ICAO standard atmosphere."""
    try:
        return float(ambiance.Atmosphere.from_density(density).h[0])
    except (ValueError, RuntimeError) as error:
        raise ProblemError(
            f"no altitude of the standard atmosphere has density {density:g} kg/m^3: {error}"
        ) from None


def prepare_isa_densities(metres: np.ndarray) -> None:
    """Compute a batch's ISA densities in one ``ambiance`` call; altitudes outside the atmosphere
    are left for :func:`isa_density` to refuse."""
    metres = np.asarray(metres, dtype=float)
    inside = metres[(metres >= ambiance.CONST.h_min) & (metres <= ambiance.CONST.h_max)]
    if inside.size:
        isa_densities(inside)


def isa_densities(metres: np.ndarray) -> np.ndarray:
    """ICAO standard atmosphere densities (kg/m^3) at many altitudes inside it, in one call, remembered."""
    distinct, where = np.unique(np.asarray(metres, dtype=float), return_inverse=True)
    densities = ambiance.Atmosphere(distinct).density
    _remember_isa(dict(zip(distinct.tolist(), densities.tolist())))
    return densities[where.ravel()]


def _remember_isa(densities: dict[float, float]) -> None:
    if len(_ISA_DENSITIES) + len(densities) > _ISA_REMEMBERED:
        _ISA_DENSITIES.clear()
    _ISA_DENSITIES.update(densities)


@functools.lru_cache(maxsize=4096)
def isa_density_slope(metres: float) -> float:
    """d rho / d altitude of the ICAO standard atmosphere at a geometric altitude, kg/m^4.

    Hydrostatic equilibrium of an ideal gas in geopotential height H: d rho/dH = -rho (g_0/(R T)
    + beta/T), with beta the layer's temperature gradient; dH/dh = (r/(r + h))^2.
    """
    const = ambiance.CONST
    air = ambiance.Atmosphere(metres)
    rho, T = float(air.density[0]), float(air.temperature[0])
    beta = const.LAYER_DICTS[int(air.layer_nums[0])]["beta"]
    return -rho * (const.g_0 / (const.R * T) + beta / T) * (const.r / (const.r + metres)) ** 2


@functools.lru_cache(maxsize=1)
def _isa_table() -> tuple[np.ndarray, np.ndarray]:
    """log density and speed of sound on a grid of the standard atmosphere's altitudes."""
    low, high = isa_range()
    air = ambiance.Atmosphere(np.linspace(low, high, 4001))
    return np.log(air.density)[::-1], air.speed_of_sound[::-1]


def isa_speed_of_sound(density: np.ndarray) -> np.ndarray:
    """The speed of sound (m/s) of the ICAO standard atmosphere where its density (kg/m^3) is
    the one given, interpolated on a grid of 4001 altitudes (the edges' beyond them)."""
    log_density, speed = _isa_table()
    return np.interp(np.log(np.asarray(density, dtype=float)), log_density, speed)
