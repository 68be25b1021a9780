"""The Lagrange basis of one collocation interval."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class Basis:
    """Lagrange basis through tau_0 = 0 and the collocation points of one interval."""

    tau: np.ndarray  # degree + 1 points in [0, 1]
    derivative: np.ndarray  # derivative[j, r] = L_j'(tau_r)
    end: np.ndarray  # end[j] = L_j(1)
    weights: np.ndarray  # weights[j] = integral of L_j over [0, 1]

    @classmethod
    def of(cls, degree: int, scheme: str) -> Basis:
        tau = np.array([0.0, *ca.collocation_points(degree, scheme)])
        n = degree + 1
        derivative = np.zeros((n, n))
        end = np.zeros(n)
        weights = np.zeros(n)
        for j in range(n):
            L = np.poly1d([1.0])
            for r in range(n):
                if r != j:
                    L *= np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
            derivative[j] = np.polyder(L)(tau)
            end[j] = L(1.0)
            weights[j] = np.polyint(L)(1.0)
        return cls(tau, derivative, end, weights)

    def lagrange(self, s: ca.SX) -> list[ca.SX]:
        """The basis polynomials at s."""
        out = []
        for j, tj in enumerate(self.tau):
            L = 1
            for r, tr in enumerate(self.tau):
                if r != j:
                    L = L * (s - tr) / (tj - tr)
            out.append(L)
        return out
