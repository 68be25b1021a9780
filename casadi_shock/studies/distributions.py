"""Distributions of a Monte Carlo study's inputs: normal, lognormal, uniform, truncated normal."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from casadi_shock.errors import ProblemError


@dataclass(frozen=True)
class Distribution:
    """An input's distribution: ``normal(mean, sd)``, ``lognormal(mu, sigma)`` (of the input's
    logarithm), ``uniform(low, high)`` or ``truncnormal(mean, sd, low, high)``."""

    kind: str
    parameters: tuple[float, ...]

    ARITY = {"normal": 2, "lognormal": 2, "uniform": 2, "truncnormal": 4}

    def __post_init__(self) -> None:
        if self.kind not in self.ARITY:
            raise ProblemError(f"distribution must be one of {', '.join(self.ARITY)}, got {self.kind!r}")
        if len(self.parameters) != self.ARITY[self.kind]:
            raise ProblemError(
                f"{self.kind} takes {self.ARITY[self.kind]} numbers, got {len(self.parameters)}"
            )
        if not all(math.isfinite(v) for v in self.parameters):
            raise ProblemError(f"{self.kind}: its numbers must be finite")
        a, b = self.parameters[:2]
        if self.kind in ("normal", "lognormal", "truncnormal") and not b > 0:
            raise ProblemError(f"{self.kind}: the spread must be positive, got {b}")
        if self.kind == "uniform" and not b > a:
            raise ProblemError(f"uniform: high must exceed low, got {a}, {b}")
        if self.kind != "truncnormal":  # its moments are scipy's, checked below
            try:
                finite = all(math.isfinite(m) for m in self.moments())
            except OverflowError:
                finite = False
            if not finite:
                raise ProblemError(f"{self.kind}{self.parameters}: its mean or spread overflows a float")
        if self.kind == "truncnormal":
            if not self.parameters[3] > self.parameters[2]:
                raise ProblemError("truncnormal: high must exceed low")
            with np.errstate(all="ignore"):  # scipy's moments of a window far out are NaN
                spread = self._truncated().std()
            if not spread > 0:
                raise ProblemError(
                    f"truncnormal: the window [{self.parameters[2]:g}, {self.parameters[3]:g}] lies too far"
                    " in the tail of the normal distribution to sample"
                )

    def __str__(self) -> str:
        return f"{self.kind}({', '.join(f'{v:g}' for v in self.parameters)})"

    @classmethod
    def parse(cls, text: str) -> Distribution:
        """``normal(205, 10)`` and the like."""
        match = re.fullmatch(r"\s*(\w+)\s*\(([^)]*)\)\s*", text)
        if not match:
            raise ProblemError(f"not a distribution: {text!r} (for example normal(205, 10))")
        try:
            numbers = tuple(float(v) for v in match.group(2).split(","))
        except ValueError:
            raise ProblemError(f"not a distribution: {text!r}: its parameters must be numbers") from None
        return cls(match.group(1), numbers)

    def sample(self, rng: np.random.Generator, count: int) -> np.ndarray:
        try:
            return self._sample(rng, count)
        except OverflowError:
            raise ProblemError(f"{self.kind}{self.parameters}: its samples overflow") from None

    def _sample(self, rng: np.random.Generator, count: int) -> np.ndarray:
        a, b = self.parameters[:2]
        if self.kind == "normal":
            return rng.normal(a, b, count)
        if self.kind == "lognormal":
            return rng.lognormal(a, b, count)
        if self.kind == "uniform":
            return rng.uniform(a, b, count)
        return self._truncated().rvs(size=count, random_state=rng)

    def moments(self) -> tuple[float, float]:
        """Mean and standard deviation."""
        a, b = self.parameters[:2]
        if self.kind == "normal":
            return a, b
        if self.kind == "lognormal":
            mean = math.exp(a + b**2 / 2)
            return mean, mean * math.sqrt(math.expm1(b**2))
        if self.kind == "uniform":
            return (a + b) / 2, (b - a) / math.sqrt(12)
        truncated = self._truncated()
        return float(truncated.mean()), float(truncated.std())

    def _truncated(self):
        """The truncated normal as scipy's frozen distribution."""
        import scipy.stats  # here: slow to import, and only this distribution needs it

        mean, sd, low, high = self.parameters
        return scipy.stats.truncnorm((low - mean) / sd, (high - mean) / sd, loc=mean, scale=sd)
