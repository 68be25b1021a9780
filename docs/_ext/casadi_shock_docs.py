"""Pages of the casadi-shock documentation made from the package itself, so that they cannot drift
from the code.

Directives:

``casadi-shock-api GROUP``
    The autodoc entries of one group of the public API (:data:`API_GROUPS`). Every name of
    ``casadi_shock.__all__`` must be in exactly one group: a name in none (or in two) is a
    warning, which ``sphinx -W`` turns into a failed build, so a new public name cannot be left
    out of the reference.
``problem-file-keys SECTION``
    The keys of one section of a problem file ("top-level" for the keys outside any table), from
    ``casadi_shock.problem.catalogue.rows``: meaning, unit in imperial and in SI files, default
    and the values the checks accept. A section of the catalogue that no page renders is a
    warning.
``output-quantities WHICH``
    ``results``: the scalar results and their units; ``history``: the history columns;
    ``quantities``: every kind of quantity with its imperial and SI unit
    (``casadi_shock.problem.units``).
``report-data WHAT``
    The report's data as the package holds it (``casadi_shock.physics.published``):
    ``combination N`` (the coefficients of Tables III-VII), ``table-1``, ``table-2``, and
    ``test-cases`` (the problem files of Table I's columns).
``command-output ARGS...``
    Runs ``casadi-shock ARGS`` while the docs are built and shows the command with what it
    printed, so that the pages show the current code's output. A command that fails is a warning.
    With ``CASADI_SHOCK_DOCS_EXECUTE=off`` (as for the notebooks) the command is shown without
    running it.
"""

from __future__ import annotations

import importlib
import inspect
import os
import shlex
import subprocess
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective

LOGGER = logging.getLogger(__name__)

#: The public API by page: (title, names). A name of ``casadi_shock.__all__`` is written bare;
#: a dotted path documents an object the API returns but does not export by name.
API_GROUPS: dict[str, tuple[str, tuple[str, ...]]] = {
    "solving": (
        "Solving",
        (
            "solve",
            "solve_parameters",
            "Solution",
            "History",
            "casadi_shock.solver.solution.Stage",
            "casadi_shock.solver.solution.SolverReport",
            "Collocation",
            "SolveOptions",
            "IpoptOptions",
            "VerificationOptions",
            "RefinementOptions",
            "BatchOptions",
            "Parameters",
        ),
    ),
    "problems": (
        "Problems",
        (
            "Problem",
            "Parachute",
            "Load",
            "Deployment",
            "Inflation",
            "Reefing",
            "ModelConstants",
            "Measured",
            "load_problem",
            "write_problem",
            "load_example",
            "example_names",
            "example_path",
            "examples_folder",
        ),
    ),
    "analyses": (
        "Analyses",
        (
            "sensitivities",
            "Sensitivities",
            "extract_inflow",
            "InflowExtraction",
            "fit_polynomial",
            "PolynomialFit",
            "fit_area",
            "FitOptions",
            "AreaFit",
            "read_trace",
            "Trace",
            "calibrate",
            "CalibrationOptions",
            "Calibration",
            "optimise",
            "Design",
            "casadi_shock.analysis.design.result.Multiplier",
            "compare",
            "Comparison",
            "handbook",
        ),
    ),
    "studies": ("Studies", ("sweep", "monte_carlo", "Table", "MonteCarlo", "Distribution")),
    "report": (
        "The report",
        ("table1", "table2", "table1_bands", "table1_summary", "report_figures", "equations", "published"),
    ),
    "compiling": ("Compiling", ("compile_solvers",)),
    "errors": (
        "Errors and warnings",
        ("CasadiShockError", "ProblemError", "SolverError", "ValidityWarning", "FitQualityWarning"),
    ),
}
#: Public names that are modules, documented by their real module path.
MODULES = {
    "handbook": "casadi_shock.analysis.handbook",
    "equations": "casadi_shock.physics.equations",
    "published": "casadi_shock.physics.published",
}


def public_names() -> list[str]:
    import casadi_shock

    return list(casadi_shock.__all__)


def grouping_problems(names: Iterable[str] | None = None) -> list[str]:
    """What is wrong with :data:`API_GROUPS` against ``casadi_shock.__all__``: one message per
    public name in no group or in several, and per bare name of a group that is not public."""
    names = list(public_names() if names is None else names)
    where: dict[str, list[str]] = {}
    for group, (_, members) in API_GROUPS.items():
        for member in members:
            where.setdefault(member, []).append(group)
    problems = []
    for name in names:
        groups = where.get(name, [])
        if not groups:
            problems.append(
                f"casadi_shock.{name} is public (in __all__) but in no group of the API reference:"
                " add it to API_GROUPS in docs/_ext/casadi_shock_docs.py"
            )
        elif len(groups) > 1:
            problems.append(f"casadi_shock.{name} is in several groups of the API reference: {groups}")
    for member in where:
        if "." not in member and member not in names:
            problems.append(
                f"the API reference's group {where[member][0]!r} names {member}, which casadi_shock"
                " does not export (not in __all__)"
            )
    return problems


def api_entries(group: str) -> list[tuple[str, str]]:
    """(directive, target) of each object of a group, in the group's order."""
    import casadi_shock

    out = []
    for member in API_GROUPS[group][1]:
        if "." in member:
            module, _, name = member.rpartition(".")
            obj = getattr(importlib.import_module(module), name)
            target = member
        elif member in MODULES:
            out.append(("automodule", MODULES[member]))
            continue
        else:
            obj = getattr(casadi_shock, member)
            target = f"casadi_shock.{member}"
        if inspect.isclass(obj) and issubclass(obj, BaseException):
            out.append(("autoexception", target))
        elif inspect.isclass(obj):
            out.append(("autoclass", target))
        else:
            out.append(("autofunction", target))
    return out


class ApiGroup(SphinxDirective):
    """The autodoc directives of one group of the public API."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        group = self.arguments[0]
        if group not in API_GROUPS:
            raise self.error(f"no API group {group!r}; the groups are {', '.join(API_GROUPS)}")
        lines: list[str] = []
        for directive, target in api_entries(group):
            lines.append(f".. {directive}:: {target}")
            if directive in ("autoclass", "automodule", "autoexception"):
                lines.append("   :members:")
            if directive == "autoexception":
                lines.append("   :show-inheritance:")
            lines.append("")
        container = nodes.container()
        self.state.nested_parse(StringList(lines, source=self.get_source_info()[0]), 0, container)
        return container.children


# -- Tables ----------------------------------------------------------------------------------


def _cell(value) -> nodes.entry:
    """A table cell: plain text, or ("code", text) for a literal."""
    entry = nodes.entry()
    paragraph = nodes.paragraph()
    if isinstance(value, tuple) and value[0] == "code":
        paragraph += nodes.literal(text=value[1])
    else:
        paragraph += nodes.Text(str(value))
    entry += paragraph
    return entry


def table(header: Sequence[str], rows: Sequence[Sequence], classes: Sequence[str] = ()) -> nodes.table:
    """A docutils table of a header row and body rows."""
    node = nodes.table(classes=["casadi-shock-table", *classes])
    group = nodes.tgroup(cols=len(header))
    node += group
    for _ in header:
        group += nodes.colspec(colwidth=1)
    head = nodes.thead()
    group += head
    row = nodes.row()
    for title in header:
        row += _cell(title)
    head += row
    body = nodes.tbody()
    group += body
    for values in rows:
        row = nodes.row()
        for value in values:
            row += _cell(value)
        body += row
    return node


# -- The problem file -------------------------------------------------------------------------

#: The section names the directive takes, and the catalogue's name of each ("" top-level).
SECTION_ARGUMENTS = {"top-level": ""}


def catalogue_sections() -> tuple[str, ...]:
    from casadi_shock.problem import catalogue

    return catalogue.SECTIONS


def shown_key(key: str) -> str:
    """A key as a reader names it: reefing lines' keys as ``reefing.N.<name>``."""
    section, _, name = key.rpartition(".")
    return f"reefing.N.{name}" if section == "reefing" else key


def key_rows(section: str) -> list[dict[str, str]]:
    """The keys of one section of the catalogue ("" top-level), in the catalogue's order, the
    imperial and SI rows merged: key (as a reader names it), meaning, imperial unit, SI unit,
    default ("required" where a file must give it), values."""
    from casadi_shock.problem import catalogue

    units: dict[str, dict[str, str]] = {}
    found: dict[str, dict[str, str]] = {}
    for system in ("imperial", "SI"):
        for row in catalogue.rows(system):
            found.setdefault(row["key"], row)
            units.setdefault(row["key"], {})[system] = row["unit"] or "—"
    out = []
    for entry in catalogue.ENTRIES:
        if entry.key.rpartition(".")[0] != section:
            continue
        row = found[entry.key]
        meaning = row["meaning"]
        if entry.system is not None:
            meaning += f" ({entry.system} files only)"
        if catalogue.required(entry.key):
            default = "required, unless tethered" if entry.key.startswith("load.") else "required"
        else:
            default = row["default"] or "—"
        out.append(
            {
                "key": shown_key(entry.key),
                "meaning": meaning,
                "imperial": units[entry.key].get("imperial", "—"),
                "SI": units[entry.key].get("SI", "—"),
                "default": default,
                "values": row["values"],
            }
        )
    return out


class ProblemFileKeys(SphinxDirective):
    """The keys of one section of a problem file, from the package's catalogue."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        argument = self.arguments[0]
        section = SECTION_ARGUMENTS.get(argument, argument)
        if section not in catalogue_sections():
            names = ", ".join(s or "top-level" for s in catalogue_sections())
            raise self.error(f"no section {argument!r} in the problem file's catalogue; there are {names}")
        self.env.note_dependency(__file__)
        shown = getattr(self.env, "casadi_shock_sections", {})
        shown.setdefault(self.env.docname, set()).add(section)
        self.env.casadi_shock_sections = shown
        rows = [
            [("code", r["key"]), r["meaning"], r["imperial"], r["SI"], r["default"], r["values"]]
            for r in key_rows(section)
        ]
        header = ["key", "meaning", "unit (imperial)", "unit (SI)", "default", "values"]
        return [table(header, rows)]


def _purge_sections(app: Sphinx, env, docname: str) -> None:
    getattr(env, "casadi_shock_sections", {}).pop(docname, None)


def _merge_sections(app: Sphinx, env, docnames, other) -> None:
    mine = getattr(env, "casadi_shock_sections", {})
    for docname in docnames:
        if docname in getattr(other, "casadi_shock_sections", {}):
            mine[docname] = other.casadi_shock_sections[docname]
    env.casadi_shock_sections = mine


def _check_consistency(app: Sphinx, env) -> None:
    for problem in grouping_problems():
        LOGGER.warning(problem, type="casadi_shock", subtype="api")
    shown = set().union(*getattr(env, "casadi_shock_sections", {}).values())
    for section in catalogue_sections():
        if section not in shown:
            LOGGER.warning(
                f"the problem file's section {section or 'top-level'!r} is in no"
                " problem-file-keys directive of the docs",
                type="casadi_shock",
                subtype="keys",
            )


# -- Outputs ------------------------------------------------------------------------------------


def quantity_rows(which: str) -> list[list[str]]:
    """Rows of (name, kind of quantity, imperial unit, SI unit) for the results or the history's
    columns, or (kind, imperial, SI) for every kind of quantity."""
    from casadi_shock.problem import units

    if which == "quantities":
        return [[kind, *pair] for kind, pair in units.QUANTITIES.items()]
    source = {"results": units.RESULT_QUANTITIES, "history": units.HISTORY_QUANTITIES}[which]
    return [[name, kind, *units.QUANTITIES[kind]] for name, kind in source.items()]


class OutputQuantities(SphinxDirective):
    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        which = self.arguments[0]
        if which not in ("results", "history", "quantities"):
            raise self.error("output-quantities takes results, history or quantities")
        rows = quantity_rows(which)
        if which == "quantities":
            return [table(["kind of quantity", "imperial", "SI"], rows)]
        name = "result" if which == "results" else "column"
        return [table([name, "kind of quantity", "imperial", "SI"], [[("code", r[0]), *r[1:]] for r in rows])]


# -- The report's data ---------------------------------------------------------------------------

#: Short column titles of Table I's cases.
CASE_TITLES = {
    "model-3ft-test02-50fps": "3 ft, 50",
    "model-3ft-test06-70fps": "3 ft, 70",
    "model-3ft-test10-85fps": "3 ft, 85",
    "c9-28ft-test01-225fps": "28 ft/200 lb, 225",
    "c9-28ft-test09-306fps": "28 ft/200 lb, 306",
    "c9-28ft-test44-255fps": "28 ft/440 lb, 255",
    "c9-28ft-test39-272fps": "28 ft/440 lb, 272",
    "c9-28ft-test43-275fps": "28 ft/440 lb, 275",
    "g12d-64ft-205fps": "64 ft, 205*",
    "g12d-64ft-240fps": "64 ft, 240*",
    "g11a-100ft-4550lb-184fps": "100 ft/4550 lb, 184*",
    "g11a-100ft-5410lb-156fps": "100 ft/5410 lb, 156*",
}


def _number(value) -> str:
    return "—" if value is None else f"{value:g}"


def combination_rows(number: int) -> list[list[str]]:
    from casadi_shock.physics.published import COMBINATIONS

    combination = COMBINATIONS[number]
    length = max(len(combination.area), len(combination.inflow))
    rows = []
    for n in range(length):
        area = repr(combination.area[n]) if n < len(combination.area) else "—"
        inflow = repr(combination.inflow[n]) if n < len(combination.inflow) else "—"
        rows.append([str(n), area, inflow])
    return rows


def table_one_rows() -> tuple[list[str], list[list[str]]]:
    from casadi_shock.physics.published import TABLE_I, TABLE_I_CASES

    header = ["combination", *(CASE_TITLES.get(case, case) for case in TABLE_I_CASES)]
    rows = [[str(n), *(f"{v:+d}" if v else "0" for v in values)] for n, values in TABLE_I.items()]
    return header, rows


def table_two_rows() -> list[list[str]]:
    from casadi_shock.physics.published import TABLE_II

    return [
        [
            str(n),
            source.area_curve,
            _number(source.diameter),
            _number(source.weight),
            _number(source.velocity),
            _number(source.filling_time),
        ]
        for n, source in TABLE_II.items()
    ]


def report_case_rows() -> list[list]:
    import casadi_shock
    from casadi_shock.physics.published import TABLE_I_CASES

    rows = []
    for stem in TABLE_I_CASES:
        problem = casadi_shock.load_example(stem)
        deployment = problem.deployment
        if deployment.altitude is not None:
            air = f"{deployment.altitude:g} ft"
        else:
            air = f"{deployment.density:g} slug/ft^3"
        rows.append(
            [
                ("code", stem),
                problem.name,
                _number(problem.parachute.diameter),
                _number(problem.load.weight),
                _number(deployment.velocity),
                air,
                _number(problem.inflation.combination),
                _number(problem.measured.max_force),
                _number(problem.measured.filling_time),
            ]
        )
    return rows


class ReportData(SphinxDirective):
    required_arguments = 1
    optional_arguments = 1

    def run(self) -> list[nodes.Node]:
        what = self.arguments[0]
        if what == "combination":
            from casadi_shock.physics.published import COMBINATIONS

            number = int(self.arguments[1]) if len(self.arguments) > 1 else None
            if number not in COMBINATIONS:
                raise self.error(f"report-data combination takes one of {sorted(COMBINATIONS)}")
            return [table(["n", "S_p/S_o", "v_in*/v"], combination_rows(number))]
        if what == "table-1":
            header, rows = table_one_rows()
            return [table(header, rows)]
        if what == "table-2":
            header = ["combination", "area curve", "D_o [ft]", "W [lb]", "v_s [ft/s]", "t_f [s]"]
            return [table(header, table_two_rows())]
        if what == "test-cases":
            header = [
                "problem file",
                "case",
                "D_o [ft]",
                "W_s [lbf]",
                "v_s [ft/s]",
                "air at snatch",
                "combination",
                "measured F_max [lbf]",
                "measured t_f [s]",
            ]
            return [table(header, report_case_rows())]
        raise self.error("report-data takes combination N, table-1, table-2 or test-cases")


# -- Commands' output -------------------------------------------------------------------------

#: Where the commands run: the repository's top folder (the report's problems/ are there).
ROOT = Path(__file__).resolve().parents[2]


def executing() -> bool:
    """Whether the build runs code (the notebooks and the commands): CASADI_SHOCK_DOCS_EXECUTE."""
    setting = os.environ.get("CASADI_SHOCK_DOCS_EXECUTE", "force").strip().lower()
    return setting not in ("off", "0", "no", "false")


def command_output(arguments: Sequence[str], timeout: float = 600.0) -> tuple[int, str]:
    """The exit status and the output (stdout, then stderr) of ``casadi-shock ARGUMENTS``, run
    from the repository's top folder without starting a background compile."""
    env = {**os.environ, "CASADI_SHOCK_AUTOCOMPILE": "off", "COLUMNS": "100"}
    done = subprocess.run(
        [sys.executable, "-m", "casadi_shock.cli", *arguments],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    return done.returncode, (done.stdout + done.stderr).rstrip()


class CommandOutput(SphinxDirective):
    """``$ casadi-shock ARGS`` and what it prints, run at build time."""

    required_arguments = 1
    final_argument_whitespace = True
    option_spec = {"status": int}

    def run(self) -> list[nodes.Node]:
        arguments = shlex.split(self.arguments[0])
        shown = "$ " + shlex.join(["casadi-shock", *arguments])
        if not executing():
            text = shown + "\n(not run: the docs were built with CASADI_SHOCK_DOCS_EXECUTE=off)"
        else:
            status, output = command_output(arguments)
            expected = self.options.get("status", 0)
            if status != expected:
                LOGGER.warning(
                    f"{shown} exited with status {status} (expected {expected}): {output[-500:]}",
                    location=self.get_location(),
                    type="casadi_shock",
                    subtype="command",
                )
            text = f"{shown}\n{output}"
        block = nodes.literal_block(text, text)
        block["language"] = "text"
        return [block]


def setup(app: Sphinx) -> dict:
    app.add_directive("casadi-shock-api", ApiGroup)
    app.add_directive("problem-file-keys", ProblemFileKeys)
    app.add_directive("output-quantities", OutputQuantities)
    app.add_directive("report-data", ReportData)
    app.add_directive("command-output", CommandOutput)
    app.connect("env-purge-doc", _purge_sections)
    app.connect("env-merge-info", _merge_sections)
    app.connect("env-check-consistency", _check_consistency)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
