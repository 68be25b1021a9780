"""Many cases of one problem: sweeps and Monte Carlo dispersions (:mod:`.runner`), the input
distributions (:mod:`.distributions`) and the result tables (:mod:`.table`)."""

from casadi_shock.studies.distributions import Distribution
from casadi_shock.studies.runner import monte_carlo, neighbourly_order, run, sweep
from casadi_shock.studies.table import MonteCarlo, Table

__all__ = ["Distribution", "MonteCarlo", "Table", "monte_carlo", "neighbourly_order", "run", "sweep"]
