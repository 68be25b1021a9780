"""Every kind of bad input at the command line: one line on stderr naming what is wrong, exit 2,
nothing on stdout and no output file written."""

from __future__ import annotations

import pytest

from casadi_shock.cli import main
from tests.conftest import G12D_205

VALID = G12D_205.read_text(encoding="utf-8")
TRACE = "time,force\n" + "".join(f"{0.05 * i},{100.0 * i}\n" for i in range(40))


def _edit(old: str, new: str) -> str:
    assert old in VALID
    return VALID.replace(old, new)


#: (file contents or None for the G-12D file, command after "PROBLEM", words in the message)
FILES = {
    "not UTF-8": (b"\xff\xfe[parachute]", [], "not UTF-8 text"),
    "not TOML": ("[parachute\n", [], "not valid TOML"),
    "unknown key": (_edit("[load]", "[load]\ncolour = 1"), [], "unknown key load.colour"),
    "tethered not a boolean": (
        _edit("[load]", '[load]\ntethered = "yes"'),
        [],
        "load.tethered must be true or false",
    ),
    "a range beyond an input's limits": (
        _edit('"deployment.angle" = [60.0, 90.0]', '"deployment.angle" = [0.0, 500.0]'),
        [],
        "ranges.deployment.angle: [0, 500] reaches beyond the values",
    ),
    "unknown section": (VALID + "\n[extra]\nx = 1\n", [], "unknown key 'extra'"),
    "section not a table": ('load = "heavy"\n[parachute]\ndiameter = 64.0\n', [], "load must be a table"),
    "missing diameter": (_edit("diameter = 64.0", ""), [], "missing key parachute.diameter"),
    "negative diameter": (
        _edit("diameter = 64.0", "diameter = -64.0"),
        [],
        "parachute.diameter must be greater than 0",
    ),
    "diameter a string": (
        _edit("diameter = 64.0", 'diameter = "64 ft"'),
        [],
        "parachute.diameter must be a number",
    ),
    "diameter a boolean": (
        _edit("diameter = 64.0", "diameter = true"),
        [],
        "parachute.diameter must be a number",
    ),
    "velocity nan": (_edit("velocity = 205.0", "velocity = nan"), [], "deployment.velocity must be finite"),
    "velocity infinite": (
        _edit("velocity = 205.0", "velocity = inf"),
        [],
        "deployment.velocity must be finite",
    ),
    "angle over 180": (_edit("angle = 90.0", "angle = 200.0"), [], "deployment.angle must be at most 180"),
    "altitude and density": (
        _edit("[deployment]", "[deployment]\ndensity = 0.002"),
        [],
        "exactly one of altitude and density",
    ),
    "altitude out of the atmosphere": (
        _edit("altitude = 1000.0", "altitude = 1e6"),
        [],
        "outside the standard atmosphere",
    ),
    "unknown units": (
        _edit('units = "imperial"', 'units = "metric"'),
        [],
        "units must be 'imperial' or 'SI'",
    ),
    "mass in an imperial file": (
        _edit("weight = 2200.0", "mass = 1000.0"),
        [],
        "load.mass: masses are given in SI problems",
    ),
    "unpublished combination": (
        _edit("combination = 11", "combination = 2"),
        [],
        "inflation.combination must be one of",
    ),
    "area not a list": (
        _edit("combination = 11", "area = 0.4\ninflow = [1.0]"),
        [],
        "inflation.area must be a list",
    ),
    "empty area": (_edit("combination = 11", "area = []\ninflow = [1.0]"), [], "at least one coefficient"),
    "area without inflow": (_edit("combination = 11", "area = [0.01, 0.41]"), [], "both area and inflow"),
    "negative area": (
        _edit("combination = 11", "combination = 11\narea = [0.3, -0.5]"),
        [],
        "must be positive",
    ),
    "area coefficient beyond the numbers": (
        _edit("combination = 11", "combination = 11\narea = [0.01, 0.0, 1e308]"),
        [],
        "a coefficient is too large to work with",
    ),
    "no inflow": (
        _edit("combination = 11", "combination = 11\ninflow = [-1.0]"),
        [],
        "the canopy never fills",
    ),
    "nothing to fill": (
        _edit("combination = 11", "combination = 11\narea = [0.5]"),
        [],
        "a(T_0) must be below",
    ),
    "short lines": (
        _edit("line_length = 64.0", "line_length = 10.0"),
        [],
        "parachute.line_length: the canopy shape",
    ),
    "area ratio over 1": (
        VALID + "\n[model]\nsteady_area_ratio = 1.5\n",
        [],
        "model.steady_area_ratio must be at most 1",
    ),
    "initial drag over the steady drag": (
        VALID + "\n[model]\ninitial_drag_fraction = 5.0\n",
        [],
        "model.initial_drag_fraction must be at most 1",
    ),
    "a load beyond the numbers": (
        _edit("weight = 2200.0 ", "weight = 1e300 "),
        [],
        "the mass, m_s + m_ss + m_p comes out as 3.11e+298",
    ),
    "T_0 of 1": (
        VALID + "\n[model]\ndrag_only_until = 1.0\n",
        [],
        "model.drag_only_until must be less than 1",
    ),
    "negative measurement": (
        _edit("max_force = 6356.0", "max_force = -1.0"),
        [],
        "measured.max_force must be greater than 0",
    ),
    "name a number": (_edit('name = "G-12D', 'title = "G-12D'), [], "unknown key 'title'"),
    "combination option": (None, ["--combination", "3"], "inflation.combination must be one of"),
    "zero intervals": (None, ["--intervals", "0"], "inflation_intervals must be a positive integer"),
    "intervals not a number": (None, ["--intervals", "many"], "argument --intervals: invalid int value"),
    "degree too high": (None, ["--degree", "12"], "degree must be 9 or less"),
    "unknown scheme": (None, ["--scheme", "chebyshev"], "argument --scheme: invalid choice"),
    "a thousand intervals": (None, ["--intervals", "1000"], "collocation intervals must be at most 256"),
    "unknown option": (None, ["--colour", "red"], "unrecognized arguments: --colour red"),
    "csv into a missing folder": (None, ["--csv", "{tmp}/absent/out.csv"], "cannot write"),
}

#: (command line with {problem}, {test44}, {tmp} and {trace} to fill in, words in the message)
COMMANDS = {
    "missing problem file": (
        ["solve", "{tmp}/absent.toml"],
        "absent.toml: no such problem file, nor an installed example",
    ),
    "no command": ([], "the following arguments are required: COMMAND"),
    "unknown command": (["simulate", "{problem}"], "invalid choice: 'simulate'"),
    "negative filling time": (
        ["extract-inflow", "{test44}", "--filling-time", "-1"],
        "filling time must be a positive",
    ),
    "inflow degree 11": (
        ["extract-inflow", "{test44}", "--filling-time", "0.93", "--degree", "11"],
        "degree must be",
    ),
    "missing area file": (
        ["extract-inflow", "{test44}", "--filling-time", "0.93", "--area-csv", "{tmp}/no.csv"],
        "cannot read",
    ),
    "bad area row": (
        ["extract-inflow", "{test44}", "--filling-time", "0.93", "--area-csv", "{area}"],
        "data row 2",
    ),
    "unknown sensitivity input": (
        ["sensitivity", "{problem}", "--wrt", "load.colour"],
        "unknown input 'load.colour'",
    ),
    "trace without columns": (
        ["fit-area", "{problem}", "--trace", "{badtrace}"],
        "needs the columns 'time' and 'force'",
    ),
    "missing trace": (["fit-area", "{problem}", "--trace", "{tmp}/no.csv"], "cannot read the trace"),
    "fit degree 0": (
        ["fit-area", "{problem}", "--trace", "{trace}", "--degree", "0"],
        "degree must be a whole number",
    ),
    "negative regularisation": (
        ["fit-area", "{problem}", "--trace", "{trace}", "--regularisation", "-1"],
        "regularisation must be a number >= 0",
    ),
    "sweep grid without a count": (
        ["sweep", "{problem}", "--vary", "deployment.velocity=180:240"],
        "KEY=START:STOP:COUNT",
    ),
    "a sweep of more values than memory holds": (
        ["sweep", "{problem}", "--vary", "deployment.velocity=1:2:100000000000"],
        "1e+11 values are more than a batch takes",
    ),
    "a sweep to infinity": (
        ["sweep", "{problem}", "--vary", "deployment.velocity=1:1e309:3"],
        "START and STOP must be finite numbers",
    ),
    "sweep of an unknown key": (
        ["sweep", "{problem}", "--vary", "load.colour=1:2:3"],
        "unknown input 'load.colour'",
    ),
    "unknown distribution": (
        [
            "monte-carlo",
            "{problem}",
            "--samples",
            "10",
            "--seed",
            "1",
            "--vary",
            "deployment.velocity=gauss(1,2)",
        ],
        "distribution must be one of",
    ),
    "one sample": (
        [
            "monte-carlo",
            "{problem}",
            "--samples",
            "1",
            "--seed",
            "1",
            "--vary",
            "deployment.velocity=normal(205,5)",
        ],
        "samples must be a whole number from 2",
    ),
    "window far in the tail": (
        [
            "monte-carlo",
            "{problem}",
            "--samples",
            "10",
            "--seed",
            "1",
            "--vary",
            "load.weight=truncnormal(0,1,1e4,2e4)",
        ],
        "too far in the tail",
    ),
    "negative spread": (
        [
            "monte-carlo",
            "{problem}",
            "--samples",
            "10",
            "--seed",
            "1",
            "--vary",
            "deployment.velocity=normal(205,-5)",
        ],
        "the spread must be positive",
    ),
    "missing problems folder": (
        ["table1", "--problems", "{tmp}/none"],
        "not a folder of the report's 12 test cases",
    ),
    "figure of an unknown kind": (
        ["solve", "{problem}", "--plot", "{tmp}/f.txt2"],
        "a figure is written as one of",
    ),
    "sweep table into a missing folder": (
        ["sweep", "{problem}", "--vary", "deployment.velocity=180:240:2", "--csv", "{tmp}/no/a.csv"],
        "cannot write in the folder",
    ),
    "fitted problem into a missing folder": (
        ["fit-area", "{problem}", "--trace", "{trace}", "--write-problem", "{tmp}/no/p.toml"],
        "cannot write in the folder",
    ),
    "a blank file name": (["solve", "{problem}", "--csv", " "], "give the name of a file"),
    "figures into a file": (["figures", "--out", "{trace}"], "a file is there, not a folder"),
    "figures of a missing problems folder": (  # and no empty --out folder left behind
        ["figures", "--out", "{tmp}/figures", "--problems", "{tmp}/absent"],
        "not a folder of the report's 12 test cases",
    ),
    "fit the inflow too and only": (
        ["fit-area", "{problem}", "--trace", "{trace}", "--fit-inflow", "--inflow-only"],
        "not allowed with argument",
    ),
}


def _expect_one_clear_line(argv: list[str], words: str, capsys, tmp_path) -> None:
    before = set(tmp_path.rglob("*"))
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("casadi-shock: error: "), err
    assert words in err
    assert set(tmp_path.rglob("*")) == before  # nothing written half-way


@pytest.mark.parametrize("name", FILES)
def test_a_bad_problem_file_or_solve_option(name, capsys, tmp_path, g12d_path):
    contents, options, words = FILES[name]
    path = g12d_path
    if contents is not None:
        path = tmp_path / "problem.toml"
        (path.write_bytes if isinstance(contents, bytes) else path.write_text)(contents)
    plot = str(tmp_path / "plot.png")
    options = [option.replace("{tmp}", str(tmp_path)) for option in options]
    _expect_one_clear_line(["solve", str(path), "--plot", plot, *options], words, capsys, tmp_path)


@pytest.mark.parametrize("name", COMMANDS)
def test_a_bad_command_line(name, capsys, tmp_path, g12d_path, c9_path):
    argv, words = COMMANDS[name]
    files = {"trace": TRACE, "badtrace": "t,force\n0,1\n", "area": "T,area\n0.1,0.2\n0.3\n"}
    for key, text in files.items():
        (tmp_path / f"{key}.csv").write_text(text)
    fill = {"problem": str(g12d_path), "test44": str(c9_path), "tmp": str(tmp_path)}
    fill.update({key: str(tmp_path / f"{key}.csv") for key in files})
    _expect_one_clear_line([part.format(**fill) for part in argv], words, capsys, tmp_path)


def test_there_are_at_least_forty_kinds():
    assert len(FILES) + len(COMMANDS) >= 40


def test_a_casadi_failure_is_said_by_its_cause_in_one_line():
    import casadi as ca

    from casadi_shock.errors import reason

    x = ca.SX.sym("x")
    blows_up = ca.integrator("blows_up", "cvodes", {"x": x, "ode": x**2}, 0.0, 2.0, {"max_num_steps": 50})
    with pytest.raises(RuntimeError) as raised:
        blows_up(x0=1.0)  # x = 1 / (1 - t): infinite at t = 1
    message = str(raised.value)
    assert "\n" in message  # CasADi's own: the calls it passed through, then the cause
    said = reason(raised.value)
    assert "\n" not in said and ".cpp:" not in said and "CV_" in said
    assert said in message.splitlines()[-1]
