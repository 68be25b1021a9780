"""The ``casadi-shock`` command's parser: every command, its options, their help and examples.

Repeated options (``--wrt``, ``--vary``, ``--unknown``, ``--trace``, ``--separate``) take one value
each time and may stand anywhere around the file; the shared options are in :mod:`.options`.
"""

from __future__ import annotations

import argparse

from casadi_shock.cli import cache
from casadi_shock.cli import commands as handlers
from casadi_shock.cli.analyses_parser import analyses, design
from casadi_shock.cli.options import (
    BAD_INPUT,
    INTERNAL_ERROR,
    PROBLEM,
    SOLVER_FAILED,
    Parser,
    Version,
    examples,
    factory,
    mesh,
    outputs,
    trace_options,
)

__all__ = ["BAD_INPUT", "INTERNAL_ERROR", "SOLVER_FAILED", "parser"]


def parser() -> argparse.ArgumentParser:
    """The ``casadi-shock`` command's parser, with every command and option."""
    top = Parser(
        prog="casadi-shock",
        description="Parachute opening shock by the method of Heinrich, Noreen and Saari (1975): the"
        " filling time, the peak force and the force history, with the filling time solved by IPOPT.",
        epilog=examples(
            "casadi-shock solve g12d-64ft-205fps",
            "casadi-shock init my-canopy.toml && casadi-shock solve my-canopy.toml --plot force.png",
            "casadi-shock COMMAND --help",
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    top.add_argument("--version", action=Version, help="print the versions and exit")
    top.add_argument("--debug", action="store_true", help="on an error, show the traceback too")
    commands = top.add_subparsers(dest="command", required=True, metavar="COMMAND")
    new = factory(commands)

    solve = new(
        "solve",
        "filling time, peak force and force history",
        handlers.solve,
        [
            "casadi-shock solve g12d-64ft-205fps",
            "casadi-shock solve problems/g12d-64ft-205fps.toml --json",
            "casadi-shock solve my.toml --csv history.csv --plot force.png --intervals 24",
            "casadi-shock solve g12d-64ft-205fps --until 5   # 5 s after snatch",
        ],
    )
    solve.add_argument("problem", metavar="PROBLEM", help=PROBLEM)
    solve.add_argument(
        "--combination",
        type=int,
        metavar="N",
        help="the report's combination N in place of the file's functions",
    )
    solve.add_argument(
        "--until",
        type=float,
        metavar="SECONDS",
        help="run on past full inflation, under the open canopy, to this time after snatch"
        " (the file's deployment.until)",
    )
    solve.add_argument(
        "--trace",
        metavar="CSV",
        help="a measured record to set beside the result (its plot and its peak); the solve runs on"
        " to the record's end where that is past full inflation",
    )
    trace_options(solve)
    mesh(solve)
    outputs(
        solve,
        csv="write the histories (time, T, force, velocity, ...) as CSV",
        plot="write force and velocity over time as a figure",
    )
    solve.add_argument("--verbose", action="store_true", help="show IPOPT's iterations")

    keys = new(
        "keys",
        "every key of a problem file: meaning, unit, default, values",
        handlers.keys,
        [
            "casadi-shock keys",
            "casadi-shock keys --units SI",
            "casadi-shock keys g12d-64ft-205fps   # with that problem's values",
        ],
    )
    keys.add_argument("problem", nargs="?", metavar="PROBLEM", help=f"{PROBLEM}: show its values too")
    keys.add_argument(
        "--units", choices=("imperial", "SI"), help="the unit system (default: the problem's, else both)"
    )
    outputs(keys, csv="write the keys as CSV")

    init = new(
        "init",
        "write a commented template problem file",
        handlers.init,
        [
            "casadi-shock init my-canopy.toml",
            "casadi-shock init my-canopy.toml --units SI",
        ],
    )
    init.add_argument("file", metavar="FILE", help="the problem file to write")
    init.add_argument(
        "--units", choices=("imperial", "SI"), default="imperial", help="the unit system (default imperial)"
    )
    init.add_argument("--force", action="store_true", help="overwrite FILE where it exists")
    outputs(init)

    listing = new(
        "examples",
        "list the problem files installed with the package",
        handlers.examples,
        [
            "casadi-shock examples",
            "casadi-shock solve $(casadi-shock examples --names | head -1)",
        ],
    )
    listing.add_argument("--names", action="store_true", help="print the names only, one a line")
    outputs(listing)

    for name, run, text, more in (
        (
            "table1",
            handlers.table1,
            "the report's Table I beside the computed deviations",
            ["casadi-shock table1 --bands"],
        ),
        ("table2", handlers.table2, "the report's Table II filling times beside the computed ones", []),
    ):
        table = new(name, text, run, [f"casadi-shock {name}", f"casadi-shock {name} --json", *more])
        table.add_argument(
            "--problems",
            metavar="DIR",
            help="a folder of the report's problem files (default: the installed ones)",
        )
        if name == "table1":
            table.add_argument("--bands", action="store_true", help="each cell over its case's [ranges]")
            outputs(
                table,
                csv="write the cells as CSV",
                plot="write computed against published deviations as a figure",
            )
        else:
            outputs(table, csv="write the rows as CSV")

    analyses(new)
    design(new)

    sweep = new(
        "sweep",
        "a full grid over inputs: F_max and t_f envelopes",
        handlers.sweep,
        [
            "casadi-shock sweep g12d-64ft-205fps --vary deployment.velocity=150:260:12",
            "casadi-shock sweep g12d-64ft-205fps --vary deployment.velocity=150:260:12"
            " --vary load.weight=2000:2400:3 --csv grid.csv",
        ],
    )
    sweep.add_argument("problem", metavar="PROBLEM", help=PROBLEM)
    sweep.add_argument(
        "--vary",
        action="append",
        required=True,
        metavar="KEY=START:STOP:COUNT",
        help="an input over COUNT values from START to STOP (repeat)",
    )
    monte = new(
        "monte-carlo",
        "a Monte Carlo dispersion over inputs",
        handlers.monte_carlo,
        [
            "casadi-shock monte-carlo g12d-64ft-205fps --samples 1000 --seed 1"
            " --vary 'deployment.velocity=normal(205, 10)'",
            "casadi-shock monte-carlo g12d-64ft-205fps --samples 500 --seed 2"
            " --vary 'deployment.altitude=uniform(500, 1500)' --plot mc.png",
        ],
    )
    monte.add_argument("problem", metavar="PROBLEM", help=PROBLEM)
    monte.add_argument("--samples", type=int, required=True, metavar="N", help="how many cases to draw")
    monte.add_argument(
        "--seed",
        type=int,
        required=True,
        metavar="S",
        help="the random generator's seed (the same seed draws the same cases)",
    )
    monte.add_argument(
        "--vary",
        action="append",
        required=True,
        metavar="KEY=DIST(...)",
        help="an input's distribution: normal(mean, sd), lognormal(mu, sigma), uniform(low, high),"
        " truncnormal(mean, sd, low, high) (repeat)",
    )
    for batch in (sweep, monte):
        mesh(batch)
        outputs(
            batch, csv="write the table of cases as CSV", plot="write the results over the inputs as a figure"
        )
        batch.add_argument("--quiet", action="store_true", help="no progress bar")
        batch.add_argument("--scheduler", metavar="ADDRESS", help="solve on a Dask cluster (tcp://host:port)")

    compile_command = new(
        "compile",
        "compile the solves' hottest Functions as C, once, for every later run",
        handlers.compile_solvers,
        [
            "casadi-shock compile g12d-64ft-205fps",
            "casadi-shock compile g12d-64ft-205fps g11a-100ft-4550lb-184fps-reefed --jobs 2",
        ],
    )
    compile_command.add_argument("problems", nargs="+", metavar="PROBLEM", help=PROBLEM)
    compile_command.add_argument(
        "--jobs",
        type=int,
        metavar="N",
        help="compilers at once (default: $CASADI_SHOCK_COMPILE_JOBS, else the CPUs)",
    )
    mesh(compile_command)
    outputs(compile_command)
    cache.add_parser(commands)

    figures = new(
        "figures",
        "the report's figures, recomputed, as PNG files",
        handlers.figures,
        [
            "casadi-shock figures --out figures",
        ],
    )
    figures.add_argument(
        "--out", default="figures", metavar="DIR", help="the folder to write them in (default figures/)"
    )
    figures.add_argument(
        "--problems",
        metavar="DIR",
        help="a folder of the report's problem files (default: the installed ones)",
    )
    outputs(figures)
    return top
