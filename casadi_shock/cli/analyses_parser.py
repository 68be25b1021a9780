"""The parsers of the analyses: inflow extraction, sensitivities, the handbook comparison,
calibration, area fitting and design."""

from __future__ import annotations

import argparse

from casadi_shock.cli import analyses as handlers
from casadi_shock.cli.options import PROBLEM, mesh, outputs, trace_options


def analyses(new) -> None:
    """Add the analyses' commands through ``new`` (:func:`~casadi_shock.cli.options.factory`)."""
    extract = new(
        "extract-inflow",
        "inflow function from an area curve and a measured t_f",
        handlers.extract,
        [
            "casadi-shock extract-inflow c9-28ft-test44-255fps --filling-time 0.93",
            "casadi-shock extract-inflow my.toml --filling-time 0.9 --area-csv area.csv --plot inflow.png",
        ],
    )
    extract.add_argument(
        "problem", metavar="PROBLEM", help=f"{PROBLEM}: the system and, unless --area-csv, a(T)"
    )
    extract.add_argument("--filling-time", type=float, required=True, metavar="S", help="the measured t_f, s")
    extract.add_argument(
        "--area-csv", metavar="FILE", help="measured points T, S_p/S_o to fit instead of the file's a(T)"
    )
    extract.add_argument(
        "--degree", type=int, default=10, metavar="N", help="degree of the inflow fit (default 10)"
    )
    extract.add_argument(
        "--area-degree", type=int, default=10, metavar="N", help="degree of the area fit (default 10)"
    )
    outputs(
        extract,
        csv="write T, v, v_in*, b(T) and its fit as CSV",
        plot="write b(T), its fit and residuals as a figure",
    )

    sensitivity = new(
        "sensitivity",
        "exact derivatives of the results by the inputs",
        handlers.sensitivity,
        [
            "casadi-shock sensitivity g12d-64ft-205fps",
            "casadi-shock sensitivity g12d-64ft-205fps --wrt deployment.velocity --wrt load.weight",
            "casadi-shock sensitivity my.toml --coefficients --plot tornado.png --result filling_time",
        ],
    )
    sensitivity.add_argument("problem", metavar="PROBLEM", help=PROBLEM)
    sensitivity.add_argument(
        "--wrt",
        action="append",
        metavar="KEY",
        help="an input by its dotted key (repeat, or KEY,KEY; default: every physical input)",
    )
    sensitivity.add_argument(
        "--coefficients", action="store_true", help="the polynomials' coefficients too (without --wrt)"
    )
    sensitivity.add_argument(
        "--result",
        default="max_force",
        metavar="NAME",
        help="the result the tornado chart shows (default max_force)",
    )
    mesh(sensitivity)
    outputs(
        sensitivity,
        csv="write one row per result and input as CSV",
        plot="write a tornado chart of --result as a figure",
    )

    compare = new(
        "compare",
        "t_f and F_max beside the handbook methods and the tests",
        handlers.compare,
        [
            "casadi-shock compare g12d-64ft-205fps",
            "casadi-shock compare --report --plot methods.png",
        ],
    )
    compare.add_argument("problem", nargs="?", metavar="PROBLEM", help=f"{PROBLEM}; or --report")
    compare.add_argument("--report", action="store_true", help="every test case of the report")
    compare.add_argument(
        "--problems", metavar="DIR", help="with --report: a folder of the report's problem files"
    )
    compare.add_argument(
        "--canopy",
        default="flat circular",
        metavar="TYPE",
        help="the handbook's canopy type (default flat circular)",
    )
    compare.add_argument(
        "--exponent",
        type=float,
        metavar="J",
        help="Pflanz's drag-area exponent j (default: the canopy type's)",
    )
    outputs(
        compare,
        csv="write one row per case and method as CSV",
        plot="with --report: F_max of each method against measured, as a figure",
    )

    calibrate = new(
        "calibrate",
        "estimate unknown inputs from the tests' measurements",
        handlers.calibrate,
        [
            "casadi-shock calibrate model-3ft-test02-50fps model-3ft-test06-70fps"
            " --unknown parachute.weight=0:0.5",
            "casadi-shock calibrate test.toml --trace 1=force.csv --unknown deployment.altitude=0:3000"
            " --fit-origin=-0.05:0.05",
        ],
    )
    calibrate.add_argument(
        "problems", nargs="+", metavar="PROBLEM", help=f"{PROBLEM}, with [measured] values"
    )
    calibrate.add_argument(
        "--unknown",
        action="append",
        required=True,
        metavar="KEY=LOW:HIGH",
        help="an input to estimate within bounds (repeat)",
    )
    calibrate.add_argument(
        "--separate",
        action="append",
        default=[],
        metavar="KEY",
        help="an unknown estimated per test, not shared (repeat)",
    )
    calibrate.add_argument(
        "--trace",
        action="append",
        default=[],
        metavar="N=CSV",
        help="test N's force trace (N from 1; repeat)",
    )
    calibrate.add_argument(
        "--trace-window",
        action="append",
        default=[],
        metavar="N=START:END",
        help="test N's trace's own --window, on its own clock (repeat)",
    )
    calibrate.add_argument(
        "--trace-origin",
        action="append",
        default=[],
        metavar="N=S|snatch",
        help="test N's trace's own --origin (repeat)",
    )
    calibrate.add_argument(
        "--uncertainty",
        type=float,
        default=0.05,
        metavar="SHARE",
        help="the measurements' standard deviation as a share (default 0.05)",
    )
    calibrate.add_argument(
        "--method",
        choices=("ipopt", "least-squares"),
        help="one IPOPT problem (the default) or least squares on the verified solves",
    )
    calibrate.add_argument(
        "--fit-origin",
        metavar="LOW:HIGH",
        help="fit each trace's snatch instant (s on the trace's clock, within LOW..HIGH)",
    )
    outputs(
        calibrate,
        csv="write the measurements, measured and computed, as CSV",
        plot="write the calibrated solves against the measurements as a figure",
    )

    fit = new(
        "fit-area",
        "fit the area polynomial to a measured force trace",
        handlers.fit,
        [
            "casadi-shock fit-area my.toml --trace force.csv --degree 6 --plot fit.png",
            "casadi-shock fit-area my.toml --trace accel.csv --acceleration-column a_g --origin snatch"
            " --write-problem fitted.toml",
        ],
    )
    fit.add_argument("problem", metavar="PROBLEM", help=f"{PROBLEM}: the system and the starting polynomials")
    fit.add_argument("--trace", required=True, metavar="CSV", help="the trace: columns time (s) and force")
    fit.add_argument(
        "--degree",
        type=int,
        metavar="N",
        help="degree of the area polynomial (default: chosen by the information criterion, BIC)",
    )
    fit.add_argument(
        "--fit-origin",
        action=argparse.BooleanOptionalAction,
        help="fit where the snatch lies on the trace's clock too (default: where --origin snatch found it)",
    )
    fit.add_argument("--free-end", action="store_true", help="do not require a(1) = model.steady_area_ratio")
    fit.add_argument("--max-area", type=float, metavar="A", help="an upper bound on S_p/S_o over [T_0, 1]")
    fit.add_argument(
        "--regularisation", type=float, default=0.0, metavar="W", help="weight of the a'' penalty (default 0)"
    )
    inflow = fit.add_mutually_exclusive_group()
    inflow.add_argument("--fit-inflow", action="store_true", help="fit the inflow polynomial too")
    inflow.add_argument("--inflow-only", action="store_true", help="fit the inflow polynomial instead")
    outputs(
        fit,
        csv="write the trace's samples with the fitted force and residual as CSV",
        plot="write the trace, the fit and residuals as a figure",
    )
    fit.add_argument("--write-problem", metavar="FILE", help="write the problem with the fitted polynomials")
    for command in (calibrate, fit):
        trace_options(command)


def design(new) -> None:
    """Add the design's command through ``new`` (:func:`~casadi_shock.cli.options.factory`)."""
    optimise = new(
        "optimise",
        "choose inputs within bounds that minimise or maximise a result",
        handlers.optimise,
        [
            "casadi-shock optimise g11a-100ft-4550lb-184fps-reefed --choose reefing.1.area_ratio=0.07:0.2"
            " --minimise max_force",
            "casadi-shock optimise g12d-64ft-205fps --choose parachute.diameter=40:90"
            " --minimise parachute.diameter --subject-to descent_speed=:25 --write-problem sized.toml",
        ],
    )
    optimise.add_argument(
        "problem", metavar="PROBLEM", help=f"{PROBLEM}: its values of the chosen inputs start the search"
    )
    optimise.add_argument(
        "--choose",
        action="append",
        required=True,
        metavar="KEY=LOW:HIGH",
        help="an input to choose within bounds (repeat)",
    )
    goal = optimise.add_mutually_exclusive_group(required=True)
    goal.add_argument("--minimise", metavar="RESULT", help="the result (or a chosen input) to minimise")
    goal.add_argument("--maximise", metavar="RESULT", help="the result (or a chosen input) to maximise")
    optimise.add_argument(
        "--subject-to",
        action="append",
        default=[],
        metavar="RESULT=LOW:HIGH",
        help="bounds on a result, either side empty (repeat)",
    )
    outputs(optimise, plot="write the start's and the design's force histories as a figure")
    optimise.add_argument("--write-problem", metavar="FILE", help="write the design as a problem file")
