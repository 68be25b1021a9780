"""casadi-shock: parachute opening shock by the method of Heinrich, Noreen and Saari (1975).

The filling time t_f is a decision variable of one collocation problem that IPOPT solves, with
the integral continuity equation (Eq 27) as an equality constraint.
"""

import importlib
from typing import Any

#: Where each public name lives: imported on first use, so that a command imports only what
#: it runs (the whole package takes a second or more to import, a solve a fraction of it).
_HOMES = {
    "AreaFit": "casadi_shock.analysis.fit_result",
    "calibrate": "casadi_shock.analysis.calibration",
    "Calibration": "casadi_shock.analysis.calibration_result",
    "CasadiShockError": "casadi_shock.errors",
    "Collocation": "casadi_shock.numerics.mesh",
    "compare": "casadi_shock.analysis.compare",
    "compile_solvers": "casadi_shock.analysis.compiling",
    "Comparison": "casadi_shock.analysis.compare",
    "Deployment": "casadi_shock.problem.sections",
    "Distribution": "casadi_shock.studies",
    "example_names": "casadi_shock.problem.examples",
    "example_path": "casadi_shock.problem.examples",
    "examples_folder": "casadi_shock.problem.examples",
    "extract_inflow": "casadi_shock.analysis.extraction",
    "fit_area": "casadi_shock.analysis.fitting",
    "fit_polynomial": "casadi_shock.analysis.extraction",
    "handbook": "casadi_shock.analysis.handbook",
    "Inflation": "casadi_shock.problem.sections",
    "InflowExtraction": "casadi_shock.analysis.extraction",
    "Load": "casadi_shock.problem.sections",
    "load_example": "casadi_shock.problem.examples",
    "load_problem": "casadi_shock.problem.files",
    "Measured": "casadi_shock.problem.sections",
    "ModelConstants": "casadi_shock.problem.sections",
    "monte_carlo": "casadi_shock.studies",
    "MonteCarlo": "casadi_shock.studies",
    "Parachute": "casadi_shock.problem.sections",
    "Parameters": "casadi_shock.physics.parameters",
    "PolynomialFit": "casadi_shock.analysis.extraction",
    "Problem": "casadi_shock.problem.problem",
    "ProblemError": "casadi_shock.errors",
    "read_trace": "casadi_shock.problem.measurements",
    "Sensitivities": "casadi_shock.analysis.sensitivity",
    "sensitivities": "casadi_shock.analysis.sensitivity",
    "Solution": "casadi_shock.solver.solution",
    "solve": "casadi_shock.solver.single",
    "solve_parameters": "casadi_shock.solver.single",
    "SolverError": "casadi_shock.errors",
    "sweep": "casadi_shock.studies",
    "Table": "casadi_shock.studies",
    "Trace": "casadi_shock.problem.measurements",
    "write_problem": "casadi_shock.problem.files",
}

#: The public names that are modules (their functions are taken from them, as handbook.pflanz).
_MODULES = {"handbook"}

__all__ = [
    "AreaFit",
    "Calibration",
    "CasadiShockError",
    "Comparison",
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
    "calibrate",
    "compare",
    "compile_solvers",
    "example_names",
    "example_path",
    "examples_folder",
    "extract_inflow",
    "handbook",
    "fit_area",
    "fit_polynomial",
    "load_example",
    "load_problem",
    "monte_carlo",
    "read_trace",
    "sensitivities",
    "solve",
    "solve_parameters",
    "sweep",
    "write_problem",
]


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'casadi_shock' has no attribute {name!r}")
    module = importlib.import_module(home)
    value = module if name in _MODULES else getattr(module, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_HOMES})
