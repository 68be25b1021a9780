"""The command line as a newcomer meets it: help and examples on every command, options that
repeat around the file, ``keys``, ``init`` and ``examples``, misspelt keys, the unit-system
hint, ``--debug``, the exit status of an internal error and JSON errors."""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys

import pytest

import casadi_shock as cs
from casadi_shock.cli import commands, main
from casadi_shock.cli.parser import INTERNAL_ERROR, parser
from casadi_shock.problem import catalogue
from tests.conftest import G12D_205

G12D = str(G12D_205)


def subcommands() -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


@pytest.mark.parametrize("name", sorted(subcommands()))
def test_every_option_has_help_and_every_command_examples(name):
    command = subcommands()[name]
    missing = [a.dest for a in command._actions if not a.help]
    assert missing == [], f"{name}: options without help: {missing}"
    assert "--json" in command._option_string_actions and "--debug" in command._option_string_actions
    assert "examples:" in (command.epilog or "") and f"casadi-shock {name}" in command.epilog


def test_repeated_options_stand_anywhere_around_the_file(capsys):
    assert main(["sensitivity", "--wrt", "deployment.velocity", G12D, "--wrt", "load.weight", "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert main(["sensitivity", G12D, "--wrt", "deployment.velocity,load.weight", "--json"]) == 0
    second = json.loads(capsys.readouterr().out)
    inputs = [row["input"] for row in first["results"]["max_force"]["derivatives"]]
    assert inputs == ["deployment.velocity", "load.weight"]
    assert first["results"] == second["results"]


def test_sensitivity_gives_physical_inputs_unless_coefficients_are_asked_for(capsys):
    assert main(["sensitivity", G12D, "--json"]) == 0
    physical = json.loads(capsys.readouterr().out)["results"]["max_force"]["derivatives"]
    assert not any(".area." in row["input"] or ".inflow." in row["input"] for row in physical)
    assert {row["input"] for row in physical} >= {
        "deployment.velocity",
        "load.weight",
        "model.drag_coefficient",
    }
    assert main(["sensitivity", G12D, "--coefficients", "--json"]) == 0
    every = json.loads(capsys.readouterr().out)["results"]["max_force"]["derivatives"]
    assert any(row["input"] == "inflation.area.3" for row in every) and len(every) > len(physical)
    row = next(row for row in physical if row["input"] == "deployment.velocity")
    assert row["unit"] == "ft/s" and row["derivative_unit"] == "lbf/(ft/s)"
    assert row["normalised"] == pytest.approx(row["derivative"] * 205.0 / 7268.29, rel=1e-5)


def test_keys_lists_every_key_with_its_unit_default_and_values(capsys):
    assert main(["keys", "--units", "SI", "--json"]) == 0
    rows = {row["key"]: row for row in json.loads(capsys.readouterr().out)["keys"]}
    assert rows["load.mass"]["unit"] == "kg" and "load.weight" not in rows
    assert rows["deployment.angle"] == {**rows["deployment.angle"], "default": "90", "values": "[0, 180]"}
    assert set(rows) == {entry.key for entry in catalogue.ENTRIES if entry.system in (None, "SI")}
    assert main(["keys", G12D]) == 0
    text = capsys.readouterr().out
    assert "parachute.diameter" in text and "64" in text and "ft" in text


@pytest.mark.parametrize("system", ["imperial", "SI"])
def test_init_writes_a_template_that_solves_and_names_every_key(tmp_path, capsys, system):
    path = tmp_path / "mine.toml"
    assert main(["init", str(path), "--units", system]) == 0
    assert f"wrote {path}" in capsys.readouterr().out
    problem = cs.load_problem(path)
    assert problem.units == system and cs.solve(problem).max_force > 0
    text = path.read_text()
    for row in catalogue.rows(system):
        assert f"{row['key'].rpartition('.')[2]} = " in text, row["key"]
    assert main(["init", str(path)]) == 2  # not overwritten without --force
    assert "--force" in capsys.readouterr().err


def test_examples_are_listed_and_solved_by_name_from_any_folder(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "casadi_shock", "examples", "--names"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    names = done.stdout.split()
    assert "g12d-64ft-205fps" in names and names == cs.example_names()
    done = subprocess.run(
        [sys.executable, "-m", "casadi_shock", "solve", "g12d-64ft-205fps"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "F_max = 7268.29 lbf" in done.stdout


@pytest.mark.slow
def test_table1_runs_from_an_empty_folder(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "casadi_shock", "table1"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    assert " of 60 cells agree within 10 points" in done.stdout


@pytest.mark.parametrize(
    "contents, words",
    [
        ("[parachute]\ndiamter = 64.0\n", "unknown key parachute.diamter; did you mean parachute.diameter?"),
        ("[parachte]\ndiameter = 64.0\n", "unknown key 'parachte'; did you mean parachute?"),
        (
            "[parachute]\ndiameter = 19.5\n[load]\nmass = 1000.0\n[deployment]\nvelocity = 62.5\n"
            "altitude = 1500.0\n[inflation]\ncombination = 11\n",
            "load.mass: masses are given in SI problems, and this problem is imperial (the default):"
            ' add units = "SI"',
        ),
    ],
)
def test_a_misspelt_key_or_a_unit_system_slip_gets_a_hint(tmp_path, capsys, contents, words):
    path = tmp_path / "bad.toml"
    path.write_text(contents)
    assert main(["solve", str(path)]) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1


def test_a_misspelt_input_gets_a_hint(capsys):
    assert main(["sensitivity", G12D, "--wrt", "deployment.velocty"]) == 2
    assert "did you mean deployment.velocity?" in capsys.readouterr().err


def test_an_internal_error_has_its_own_status_and_debug_shows_its_traceback(monkeypatch, capsys):
    def broken(args):
        raise RuntimeError("a defect")

    monkeypatch.setattr(commands, "solve", broken)
    assert main(["solve", G12D]) == INTERNAL_ERROR
    err = capsys.readouterr().err
    assert err.strip() == "casadi-shock: internal error (RuntimeError: a defect); --debug shows where"
    assert main(["--debug", "solve", G12D]) == INTERNAL_ERROR
    assert "Traceback (most recent call last)" in capsys.readouterr().err
    assert main(["solve", G12D, "--debug"]) == INTERNAL_ERROR
    assert "in broken" in capsys.readouterr().err


FAILING = """
import sys, warnings
from casadi_shock.cli import commands, main
from casadi_shock.errors import SolverError

def failing(args):
    warnings.warn("divide by zero", RuntimeWarning)
    raise SolverError("no verified solution")

commands.solve = failing
sys.exit(main(sys.argv[1:]))
"""


def test_a_failure_after_another_warning_is_said_once():
    """A warning other than the validity's (numpy's, say) is shown as Python shows it, and the
    failure after it in one line (the recorded warnings were once shown into the record itself,
    which grew without end)."""
    done = subprocess.run(
        [sys.executable, "-c", FAILING, "solve", G12D], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 3
    assert "RuntimeWarning: divide by zero" in done.stderr
    assert done.stderr.strip().endswith("casadi-shock: solver failed: no verified solution")


def test_keys_of_a_problem_take_its_unit_system(capsys):
    assert main(["keys", G12D, "--units", "SI"]) == 2
    assert "is a problem in imperial units" in capsys.readouterr().err


def test_an_empty_wrt_is_refused_in_one_line(capsys, g12d_problem):
    assert main(["sensitivity", G12D, "--wrt", ","]) == 2
    assert capsys.readouterr().err.strip() == (
        "casadi-shock: error: --wrt: name an input, e.g. --wrt deployment.velocity"
    )
    with pytest.raises(cs.ProblemError, match="name at least one input"):
        cs.sensitivities(g12d_problem, wrt=[])


def test_a_json_failure_prints_an_error_object(tmp_path, capsys):
    assert main(["solve", str(tmp_path / "missing.toml"), "--json"]) == 2
    captured = capsys.readouterr()
    error = json.loads(captured.out)["error"]
    assert error["kind"] == "bad input" and error["exit_status"] == 2 and "missing.toml" in error["message"]
    assert captured.err.startswith("casadi-shock: error: ")


def test_csv_writes_whole_numbers_and_truth_values_as_they_are(tmp_path, capsys):
    path = tmp_path / "bands.csv"
    assert main(["table2", "--csv", str(path)]) == 0
    capsys.readouterr()
    rows = list(csv.DictReader(path.open()))
    assert rows[0]["combination [1]"] == "1" and float(rows[0]["paper_filling_time [s]"]) > 0
    from casadi_shock.problem.units import write_table

    write_table(tmp_path / "t.csv", {"used": [True, False], "count": [3, 4], "x": [0.5, 1.0]}, {"x": "s"})
    assert (tmp_path / "t.csv").read_text().splitlines() == ["used,count,x [s]", "True,3,0.5", "False,4,1.0"]


def test_keys_of_a_problem_documents_it_as_every_command_does(capsys):
    assert main(["keys", G12D, "--json"]) == 0
    inputs = json.loads(capsys.readouterr().out)["inputs"]
    assert (
        inputs["problem"]["parachute"]["diameter"] == 64.0 and inputs["units"]["parachute.diameter"] == "ft"
    )


def test_sweep_json_is_one_object_with_its_cases(capsys):
    assert main(["sweep", G12D, "--vary", "deployment.velocity=190:210:3", "--quiet", "--json"]) == 0
    document = json.loads(capsys.readouterr().out)
    assert [case["deployment.velocity"] for case in document["cases"]] == [190.0, 200.0, 210.0]
    assert document["inputs"]["vary"] == {"deployment.velocity": [190.0, 200.0, 210.0]}


def test_version(capsys):
    assert main(["--version"]) == 0
    assert (
        capsys.readouterr().out.strip()
        == f"casadi-shock {cs.__version__} (CasADi {__import__('casadi').__version__})"
    )
