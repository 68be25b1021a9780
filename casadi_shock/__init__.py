"""casadi-shock: parachute opening shock by the method of Heinrich, Noreen and Saari (1975).

The filling time t_f is a decision variable of one collocation problem that IPOPT solves, with
the integral continuity equation (Eq 27) as an equality constraint.
"""

from casadi_shock.collocation import Collocation
from casadi_shock.errors import CasadiShockError, ProblemError, SolverError
from casadi_shock.extraction import InflowExtraction, PolynomialFit, extract_inflow, fit_polynomial
from casadi_shock.fitting import AreaFit, Trace, fit_area, read_trace
from casadi_shock.parameters import Parameters
from casadi_shock.problem import (
    Deployment,
    Inflation,
    Load,
    Measured,
    ModelConstants,
    Parachute,
    Problem,
)
from casadi_shock.problem_file import load_problem
from casadi_shock.sensitivity import Sensitivities, sensitivities
from casadi_shock.solution import Solution
from casadi_shock.solver import solve, solve_parameters
from casadi_shock.studies import Distribution, MonteCarlo, Table, monte_carlo, sweep

__all__ = [
    "AreaFit",
    "CasadiShockError",
    "Collocation",
    "Deployment",
    "Distribution",
    "InflowExtraction",
    "Inflation",
    "Load",
    "Measured",
    "ModelConstants",
    "MonteCarlo",
    "Parachute",
    "Parameters",
    "PolynomialFit",
    "Problem",
    "ProblemError",
    "Sensitivities",
    "Trace",
    "Solution",
    "Table",
    "SolverError",
    "extract_inflow",
    "fit_area",
    "fit_polynomial",
    "load_problem",
    "monte_carlo",
    "read_trace",
    "sensitivities",
    "solve",
    "solve_parameters",
    "sweep",
]
