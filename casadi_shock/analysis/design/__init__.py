"""Design: inputs chosen within bounds to minimise or maximise a result, in one IPOPT problem."""

from casadi_shock.analysis.design.optimiser import optimise
from casadi_shock.analysis.design.result import Design, Multiplier

__all__ = ["Design", "Multiplier", "optimise"]
