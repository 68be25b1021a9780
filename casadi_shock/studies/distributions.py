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
        if self.kind == "truncnormal" and not self.parameters[3] > self.parameters[2]:
            raise ProblemError("truncnormal: high must exceed low")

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
        a, b = self.parameters[:2]
        if self.kind == "normal":
            return rng.normal(a, b, count)
        if self.kind == "lognormal":
            return rng.lognormal(a, b, count)
        if self.kind == "uniform":
            return rng.uniform(a, b, count)
        low, high = self.parameters[2:]
        out = np.empty(0)
        while out.size < count:  # rejection: exact, and quick unless the window is far out
            draw = rng.normal(a, b, 2 * (count - out.size) + 16)
            out = np.concatenate([out, draw[(draw >= low) & (draw <= high)]])
        return out[:count]

    def moments(self) -> tuple[float, float]:
        """Mean and standard deviation (of the truncated normal: of the untruncated one's moments
        restricted to the window, by the closed form)."""
        a, b = self.parameters[:2]
        if self.kind == "normal":
            return a, b
        if self.kind == "lognormal":
            mean = math.exp(a + b**2 / 2)
            return mean, mean * math.sqrt(math.expm1(b**2))
        if self.kind == "uniform":
            return (a + b) / 2, (b - a) / math.sqrt(12)
        alpha, beta = ((limit - a) / b for limit in self.parameters[2:])
        pdf = [math.exp(-z * z / 2) / math.sqrt(2 * math.pi) for z in (alpha, beta)]
        mass = 0.5 * (math.erf(beta / math.sqrt(2)) - math.erf(alpha / math.sqrt(2)))
        shift = (pdf[0] - pdf[1]) / mass
        variance = 1 + (alpha * pdf[0] - beta * pdf[1]) / mass - shift**2
        return a + b * shift, b * math.sqrt(variance)
