"""casadi-shock: parachute opening shock by the method of Heinrich, Noreen and Saari (1975).

The filling time t_f is a decision variable of one collocation problem that IPOPT solves, with
the integral continuity equation (Eq 27) as an equality constraint.
"""

import importlib
from typing import TYPE_CHECKING, Any

#: Where each public name lives: imported on first use, so that a command imports only what
#: it runs (the whole package takes a second or more to import, a solve a fraction of it).
_HOMES = {
    "BatchOptions": "casadi_shock.solver.options",
    "AreaFit": "casadi_shock.analysis.fitting.result",
    "calibrate": "casadi_shock.analysis.calibration.estimation",
    "Calibration": "casadi_shock.analysis.calibration.result",
    "CalibrationOptions": "casadi_shock.analysis.calibration.options",
    "CasadiShockError": "casadi_shock.errors",
    "Collocation": "casadi_shock.numerics.mesh",
    "compare": "casadi_shock.analysis.compare",
    "Comparison": "casadi_shock.analysis.compare",
    "compile_solvers": "casadi_shock.analysis.compiling",
    "Deployment": "casadi_shock.problem.sections",
    "Design": "casadi_shock.analysis.design.result",
    "Distribution": "casadi_shock.studies",
    "equations": "casadi_shock.physics.equations",
    "example_names": "casadi_shock.problem.examples",
    "example_path": "casadi_shock.problem.examples",
    "examples_folder": "casadi_shock.problem.examples",
    "extract_inflow": "casadi_shock.analysis.extraction",
    "fit_area": "casadi_shock.analysis.fitting.fit",
    "fit_polynomial": "casadi_shock.analysis.extraction",
    "FitOptions": "casadi_shock.analysis.fitting.options",
    "handbook": "casadi_shock.analysis.handbook",
    "History": "casadi_shock.solver.history",
    "Inflation": "casadi_shock.problem.sections",
    "InflowExtraction": "casadi_shock.analysis.extraction",
    "IpoptOptions": "casadi_shock.solver.options",
    "Load": "casadi_shock.problem.sections",
    "load_example": "casadi_shock.problem.examples",
    "load_problem": "casadi_shock.problem.files",
    "Measured": "casadi_shock.problem.sections",
    "ModelConstants": "casadi_shock.problem.sections",
    "monte_carlo": "casadi_shock.studies",
    "optimise": "casadi_shock.analysis.design.optimiser",
    "MonteCarlo": "casadi_shock.studies",
    "Parachute": "casadi_shock.problem.sections",
    "Parameters": "casadi_shock.physics.parameters",
    "PolynomialFit": "casadi_shock.analysis.extraction",
    "Problem": "casadi_shock.problem.problem",
    "ProblemError": "casadi_shock.errors",
    "published": "casadi_shock.physics.published",
    "read_trace": "casadi_shock.problem.measurements",
    "Reefing": "casadi_shock.problem.sections",
    "RefinementOptions": "casadi_shock.solver.options",
    "report_figures": "casadi_shock.figures",
    "Sensitivities": "casadi_shock.analysis.sensitivity_result",
    "sensitivities": "casadi_shock.analysis.sensitivity",
    "Solution": "casadi_shock.solver.solution",
    "solve": "casadi_shock.solver.single",
    "solve_parameters": "casadi_shock.solver.single",
    "SolveOptions": "casadi_shock.solver.options",
    "SolverError": "casadi_shock.errors",
    "sweep": "casadi_shock.studies",
    "Table": "casadi_shock.studies",
    "table1": "casadi_shock.analysis.report",
    "table1_bands": "casadi_shock.analysis.report",
    "table1_summary": "casadi_shock.analysis.report",
    "table2": "casadi_shock.analysis.report",
    "Trace": "casadi_shock.problem.measurements",
    "ValidityWarning": "casadi_shock.errors",
    "FitQualityWarning": "casadi_shock.errors",
    "VerificationOptions": "casadi_shock.solver.options",
    "write_problem": "casadi_shock.problem.files",
}

#: The public names that are modules: the report's equations and published tables, and the
#: handbook methods (their functions are taken from them, as ``handbook.pflanz``).
_MODULES = {"equations", "handbook", "published"}

__all__ = [
    "AreaFit",
    "BatchOptions",
    "Calibration",
    "CalibrationOptions",
    "CasadiShockError",
    "Collocation",
    "Comparison",
    "Deployment",
    "Design",
    "Distribution",
    "FitOptions",
    "History",
    "Inflation",
    "InflowExtraction",
    "IpoptOptions",
    "Load",
    "Measured",
    "ModelConstants",
    "MonteCarlo",
    "Parachute",
    "Parameters",
    "PolynomialFit",
    "Problem",
    "ProblemError",
    "Reefing",
    "RefinementOptions",
    "Sensitivities",
    "Solution",
    "SolveOptions",
    "SolverError",
    "Table",
    "Trace",
    "ValidityWarning",
    "FitQualityWarning",
    "VerificationOptions",
    "calibrate",
    "compare",
    "compile_solvers",
    "equations",
    "example_names",
    "example_path",
    "examples_folder",
    "extract_inflow",
    "fit_area",
    "fit_polynomial",
    "handbook",
    "load_example",
    "load_problem",
    "monte_carlo",
    "optimise",
    "published",
    "read_trace",
    "report_figures",
    "sensitivities",
    "solve",
    "solve_parameters",
    "sweep",
    "table1",
    "table1_bands",
    "table1_summary",
    "table2",
    "write_problem",
]

if TYPE_CHECKING:  # the same names, for type checkers and editors (tests/test_faces.py)
    from casadi_shock.analysis import handbook as handbook
    from casadi_shock.analysis.calibration.estimation import calibrate as calibrate
    from casadi_shock.analysis.calibration.options import CalibrationOptions as CalibrationOptions
    from casadi_shock.analysis.calibration.result import Calibration as Calibration
    from casadi_shock.analysis.compare import Comparison as Comparison
    from casadi_shock.analysis.compare import compare as compare
    from casadi_shock.analysis.compiling import compile_solvers as compile_solvers
    from casadi_shock.analysis.design.optimiser import optimise as optimise
    from casadi_shock.analysis.design.result import Design as Design
    from casadi_shock.analysis.extraction import InflowExtraction as InflowExtraction
    from casadi_shock.analysis.extraction import PolynomialFit as PolynomialFit
    from casadi_shock.analysis.extraction import extract_inflow as extract_inflow
    from casadi_shock.analysis.extraction import fit_polynomial as fit_polynomial
    from casadi_shock.analysis.fitting.fit import fit_area as fit_area
    from casadi_shock.analysis.fitting.options import FitOptions as FitOptions
    from casadi_shock.analysis.fitting.result import AreaFit as AreaFit
    from casadi_shock.analysis.report import table1 as table1
    from casadi_shock.analysis.report import table1_bands as table1_bands
    from casadi_shock.analysis.report import table1_summary as table1_summary
    from casadi_shock.analysis.report import table2 as table2
    from casadi_shock.analysis.sensitivity import sensitivities as sensitivities
    from casadi_shock.analysis.sensitivity_result import Sensitivities as Sensitivities
    from casadi_shock.errors import CasadiShockError as CasadiShockError
    from casadi_shock.errors import FitQualityWarning as FitQualityWarning
    from casadi_shock.errors import ProblemError as ProblemError
    from casadi_shock.errors import SolverError as SolverError
    from casadi_shock.errors import ValidityWarning as ValidityWarning
    from casadi_shock.figures import report_figures as report_figures
    from casadi_shock.numerics.mesh import Collocation as Collocation
    from casadi_shock.physics import equations as equations
    from casadi_shock.physics import published as published
    from casadi_shock.physics.parameters import Parameters as Parameters
    from casadi_shock.problem.examples import example_names as example_names
    from casadi_shock.problem.examples import example_path as example_path
    from casadi_shock.problem.examples import examples_folder as examples_folder
    from casadi_shock.problem.examples import load_example as load_example
    from casadi_shock.problem.files import load_problem as load_problem
    from casadi_shock.problem.files import write_problem as write_problem
    from casadi_shock.problem.measurements import Trace as Trace
    from casadi_shock.problem.measurements import read_trace as read_trace
    from casadi_shock.problem.problem import Problem as Problem
    from casadi_shock.problem.sections import Deployment as Deployment
    from casadi_shock.problem.sections import Inflation as Inflation
    from casadi_shock.problem.sections import Load as Load
    from casadi_shock.problem.sections import Measured as Measured
    from casadi_shock.problem.sections import ModelConstants as ModelConstants
    from casadi_shock.problem.sections import Parachute as Parachute
    from casadi_shock.problem.sections import Reefing as Reefing
    from casadi_shock.solver.history import History as History
    from casadi_shock.solver.options import BatchOptions as BatchOptions
    from casadi_shock.solver.options import IpoptOptions as IpoptOptions
    from casadi_shock.solver.options import RefinementOptions as RefinementOptions
    from casadi_shock.solver.options import SolveOptions as SolveOptions
    from casadi_shock.solver.options import VerificationOptions as VerificationOptions
    from casadi_shock.solver.single import solve as solve
    from casadi_shock.solver.single import solve_parameters as solve_parameters
    from casadi_shock.solver.solution import Solution as Solution
    from casadi_shock.studies import Distribution as Distribution
    from casadi_shock.studies import MonteCarlo as MonteCarlo
    from casadi_shock.studies import Table as Table
    from casadi_shock.studies import monte_carlo as monte_carlo
    from casadi_shock.studies import sweep as sweep


def __getattr__(name: str) -> Any:
    if name == "__version__":
        from importlib import metadata

        try:
            return metadata.version("casadi-shock")
        except metadata.PackageNotFoundError:  # a source tree that was never installed
            return "0+unknown"
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'casadi_shock' has no attribute {name!r}")
    module = importlib.import_module(home)
    value = module if name in _MODULES else getattr(module, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({"__version__", *__all__})
