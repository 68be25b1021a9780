"""A unit on every number that leaves the package: each command's JSON document, CSV headers,
text tables, pandas frames and the derivatives' units."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import casadi_shock as cs
from casadi_shock.cli import main
from casadi_shock.problem import units
from tests.conftest import C9_TEST44, G11A_REEFED, G12D_205, SI_PROBLEM

G12D = str(G12D_205)
REEFED = str(G11A_REEFED)
#: Fields whose numbers are not quantities: a count of lists' places, the versions.
LEAVES_WITHOUT_UNITS = {"exit_status"}


def numbers_without_units(document: dict) -> list[str]:
    """Every number of a JSON document that has no unit: none in the document's ``units`` (or a
    ``units`` map of an enclosing object's) by its field's name, nor a ``unit`` beside it or in an
    enclosing object (value/unit pairs), nor a ``<field>_unit`` beside it."""
    found = []

    def walk(value, path: list[str], names: dict, paired: bool, beside: dict):
        if isinstance(value, bool) or value is None or isinstance(value, str):
            return
        if isinstance(value, (int, float)):
            field = path[-1] if path else ""
            known = field in names or paired or f"{field}_unit" in beside or field in LEAVES_WITHOUT_UNITS
            if not known:
                found.append(".".join(path))
            return
        if isinstance(value, list):
            for item in value:
                walk(item, path, names, paired, beside)
            return
        own = {**names, **value["units"]} if isinstance(value.get("units"), dict) else dict(names)
        if isinstance(value.get("value_units"), dict):
            own.update(value["value_units"])
        if isinstance(value.get("units"), dict) and "problem" in value:  # the inputs, by dotted key
            own.update(dict.fromkeys((k.rpartition(".")[2] for k in value["units"]), ""))
        inner = paired or "unit" in value
        for key, item in value.items():
            if key not in ("units", "versions", "value_units"):
                walk(item, [*path, key], own, inner, value)

    walk(document, [], {}, False, {})
    return found


def run_json(capsys, *args: str) -> dict:
    assert main([*args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize(
    "args",
    [
        ["solve", G12D],
        ["solve", REEFED],
        ["sensitivity", G12D, "--wrt", "deployment.velocity", "--wrt", "load.weight"],
        ["sweep", G12D, "--vary", "deployment.velocity=190:210:3", "--quiet"],
        [
            "monte-carlo",
            G12D,
            "--samples",
            "8",
            "--seed",
            "1",
            "--vary",
            "load.weight=normal(2200, 20)",
            "--quiet",
        ],
        ["compare", G12D],
        ["extract-inflow", str(C9_TEST44), "--filling-time", "0.93"],
        ["keys", G12D],
        ["examples"],
        ["cache"],
    ],
    ids=lambda args: args[0],
)
def test_every_number_of_a_json_document_has_its_unit(capsys, args):
    document = run_json(capsys, *args)
    assert numbers_without_units(document) == []
    assert document["versions"]["casadi-shock"] == cs.__version__
    assert document["command"] == args[0]


@pytest.mark.slow
def test_every_number_of_the_report_tables_documents_has_its_unit(capsys):
    for args in (["table1"], ["table2"]):
        assert numbers_without_units(run_json(capsys, *args)) == []


def test_the_checker_finds_a_number_without_a_unit():
    assert numbers_without_units({"max_force": 1.0, "units": {}}) == ["max_force"]
    assert numbers_without_units({"a": {"b": 2.0}, "units": {"b": "s"}}) == []
    assert numbers_without_units({"rows": [{"value": 1.0, "unit": "s"}], "units": {}}) == []


def test_a_solve_documents_its_inputs_with_their_units(capsys):
    document = run_json(capsys, "solve", G12D)
    assert document["inputs"]["problem"]["deployment"]["velocity"] == 205.0
    assert document["inputs"]["units"]["deployment.velocity"] == "ft/s"
    assert document["inputs"]["units"]["load.weight"] == "lbf"
    assert document["units"]["max_force"] == "lbf" and document["unit_system"] == "imperial"


def test_si_results_carry_si_units():
    solution = cs.solve(SI_PROBLEM)
    assert solution.unit("max_force") == "N" and solution.unit("final_velocity") == "m/s"
    assert solution.to_dict()["units"]["max_force"] == "N"
    assert "N at t" in solution.describe()
    history = solution.history
    assert history.unit("force") == "N" and history.unit("volume") == "m^3"
    found = cs.sensitivities(SI_PROBLEM, wrt=["load.mass", "deployment.velocity"])
    assert found.derivative_unit("max_force", "load.mass") == "N/kg"
    assert found.derivative_unit("filling_time", "deployment.velocity") == "s/(m/s)"


def test_csv_headers_carry_units(tmp_path, capsys):
    paths = {name: tmp_path / f"{name}.csv" for name in ("history", "sweep", "sensitivity")}
    assert main(["solve", G12D, "--csv", str(paths["history"])]) == 0
    assert (
        main(
            [
                "sweep",
                G12D,
                "--vary",
                "deployment.velocity=190:210:3",
                "--quiet",
                "--csv",
                str(paths["sweep"]),
            ]
        )
        == 0
    )
    assert main(["sensitivity", G12D, "--wrt", "load.weight", "--csv", str(paths["sensitivity"])]) == 0
    capsys.readouterr()
    headers = {name: next(csv.reader(path.open())) for name, path in paths.items()}
    assert headers["history"][:4] == ["time [s]", "T [1]", "force [lbf]", "velocity [ft/s]"]
    assert "deployment.velocity [ft/s]" in headers["sweep"] and "max_force [lbf]" in headers["sweep"]
    assert "filling_time [s]" in headers["sweep"] and "status" in headers["sweep"]
    rows = list(csv.DictReader(paths["sensitivity"].open()))
    weight = next(row for row in rows if row["result"] == "max_force")
    assert weight["input_unit"] == "lbf" and weight["derivative_unit"] == "1"


def test_pandas_frames_carry_their_units(g12d_problem):
    solution = cs.solve(g12d_problem)
    frame = solution.history.to_pandas()
    assert frame.attrs["units"]["force"] == "lbf" and frame.attrs["units"]["time"] == "s"
    np.testing.assert_array_equal(frame["force"].to_numpy(), solution.history.force)
    table = cs.sweep(g12d_problem, {"deployment.velocity": [195.0, 205.0]}, progress=False)
    assert table.to_pandas().attrs["units"]["deployment.velocity"] == "ft/s"


def test_text_tables_name_their_units(g12d_problem):
    table = cs.sweep(g12d_problem, {"deployment.velocity": [195.0, 205.0]}, progress=False)
    header = table.describe().splitlines()[0]
    assert "deployment.velocity [ft/s]" in header and "F_max [lbf]" in header and "t_f [s]" in header
    found = cs.sensitivities(g12d_problem, wrt=["deployment.velocity"])
    assert "lbf/(ft/s)" in found.describe() and "max_force = 7268.29 lbf" in found.describe()


@pytest.mark.parametrize(
    "numerator, denominator, expected",
    [
        ("lbf", "ft/s", "lbf/(ft/s)"),
        ("s", "lbf", "s/lbf"),
        ("lbf", "1", "lbf"),
        ("1", "deg", "1/deg"),
        ("N", "N", "1"),
    ],
)
def test_a_derivatives_unit(numerator, denominator, expected):
    assert units.per(numerator, denominator) == expected
