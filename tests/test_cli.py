"""The ``casadi-shock`` command end to end: output, files, and exit status by kind of failure."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from casadi_shock import solve
from casadi_shock.cli import main
from tests.conftest import G12D_205

G12D = str(G12D_205)
VALID = """
[parachute]
diameter = 64.0
[load]
weight = 2200.0
[deployment]
velocity = 205.0
density = 0.00231
[inflation]
combination = 11
"""


def run(*args: str) -> subprocess.CompletedProcess:
    """The installed console script where there is one, else the module."""
    script = shutil.which("casadi-shock")
    command = [script] if script else [sys.executable, "-m", "casadi_shock.cli"]
    return subprocess.run([*command, *args], capture_output=True, text=True, timeout=120)


def test_solve_prints_a_summary():
    done = run("solve", G12D)
    assert done.returncode == 0, done.stderr
    assert "filling time" in done.stdout
    assert "maximum force" in done.stdout
    assert "measured F_max" in done.stdout


def test_json_output_has_the_results_of_a_python_solve(capsys, g12d_problem):
    assert main(["solve", G12D, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    expected = solve(g12d_problem)
    for key in ("filling_time", "max_force", "time_of_max_force", "final_velocity", "opening_shock_factor"):
        assert out[key] == pytest.approx(getattr(expected, key), rel=1e-9)
    assert out["unit_system"] == "imperial" and out["units"]["max_force"] == "lbf"
    assert set(out["solver"]) >= {"status", "iterations", "continuity_residual"}
    assert out["measured"]["max_force"] == 6356.0


def test_combination_option_replaces_the_files(capsys, g12d_problem):
    main(["solve", G12D, "--json"])
    own = json.loads(capsys.readouterr().out)
    main(["solve", G12D, "--json", "--combination", "4"])
    other = json.loads(capsys.readouterr().out)
    expected = solve(g12d_problem.with_combination(4))
    assert other["max_force"] == pytest.approx(expected.max_force, rel=1e-9)
    assert other["max_force"] != pytest.approx(own["max_force"], rel=1e-3)


def test_csv_and_plot_files(tmp_path):
    csv_path, png_path = tmp_path / "history.csv", tmp_path / "force.png"
    done = run("solve", G12D, "--csv", str(csv_path), "--plot", str(png_path))
    assert done.returncode == 0, done.stderr
    lines = csv_path.read_text().splitlines()
    assert lines[0].startswith("time [s],T [1],force [lbf],velocity [ft/s]")
    rows = [list(map(float, line.split(","))) for line in lines[1:]]
    assert len(rows) > 200
    assert rows[0][1] == 0.0 and rows[-1][1] == 1.0
    assert png_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "contents, words",
    [
        ("[parachute\n", "not valid TOML"),
        ('[parachute]\ndiameter = 64.0\ncolour = "red"\n', "unknown key parachute.colour"),
        ("[parachute]\ndiameter = 64.0\n", "missing section [load]"),
        (VALID.replace("diameter = 64.0", "diameter = -64.0"), "parachute.diameter must be greater than 0"),
        (VALID.replace("velocity = 205.0", "velocity = nan"), "deployment.velocity must be finite"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, contents, words):
    path = tmp_path / "bad.toml"
    path.write_text(contents)
    done = run("solve", str(path))
    assert done.returncode == 2
    assert done.stdout == ""
    assert done.stderr.count("\n") == 1 and words in done.stderr
    assert "Traceback" not in done.stderr


def test_missing_file_and_unpublished_combination_exit_2():
    assert run("solve", "no-such-problem.toml").returncode == 2
    done = run("solve", G12D, "--combination", "3")
    assert done.returncode == 2
    assert "inflation.combination must be one of [1, 4, 5, 6, 11]" in done.stderr


def test_unwritable_output_exits_2(tmp_path):
    done = run("solve", G12D, "--csv", str(tmp_path / "no-such-dir" / "out.csv"))
    assert done.returncode == 2
    assert "cannot write" in done.stderr and done.stderr.count("\n") == 1


def test_solver_failure_exits_3_with_one_line():
    done = run("solve", G12D, "--intervals", "1", "--degree", "1")
    assert done.returncode == 3
    assert done.stderr.startswith("casadi-shock: solver failed:")
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr


def test_extract_inflow_json(capsys, tmp_path, c9_path):
    test44 = str(c9_path)
    plot = tmp_path / "inflow.png"
    assert main(["extract-inflow", test44, "--filling-time", "0.93", "--json", "--plot", str(plot)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["inflow"]) == 11
    assert out["fit_rms"] < 1e-2
    assert out["roundtrip_filling_time"] == pytest.approx(0.93, rel=1e-3)
    assert plot.read_bytes()[:4] == b"\x89PNG"


def test_extract_inflow_refuses_a_bad_filling_time(c9_path):
    test44 = str(c9_path)
    done = run("extract-inflow", test44, "--filling-time", "-0.5")
    assert done.returncode == 2
    assert "filling time must be a positive number" in done.stderr


def test_sensitivity_json_is_keyed_by_result_and_input(capsys):
    wrt = ["deployment.velocity", "load.weight", "inflation.area.2"]
    assert main(["sensitivity", G12D, *(f"--wrt={key}" for key in wrt), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)["results"]
    assert set(out) == {
        "filling_time",
        "max_force",
        "time_of_max_force",
        "final_velocity",
        "opening_shock_factor",
    }
    rows = {row["input"]: row for row in out["max_force"]["derivatives"]}
    assert list(rows) == wrt
    assert rows["deployment.velocity"]["derivative"] > 0
    assert out["max_force"]["value"] == pytest.approx(7268.29, rel=1e-6) and out["max_force"]["unit"] == "lbf"
    assert rows["deployment.velocity"]["value"] == 205.0 and rows["inflation.area.2"]["unit"] == "1"


def test_sensitivity_table_and_tornado(tmp_path):
    plot = tmp_path / "tornado.png"
    done = run("sensitivity", G12D, "--plot", str(plot))
    assert done.returncode == 0, done.stderr
    assert "d ln y/d ln x" in done.stdout and "deployment.angle" in done.stdout
    assert plot.read_bytes()[:4] == b"\x89PNG"


def test_sensitivity_refuses_an_unknown_input():
    done = run("sensitivity", G12D, "--wrt", "deployment.speed")
    assert done.returncode == 2
    assert "unknown input 'deployment.speed'" in done.stderr and done.stderr.count("\n") == 1


def test_a_study_none_of_whose_cases_solves_says_so_after_its_table(capsys):
    assert main(["sweep", G12D, "--vary", "model.steady_area_ratio=2:3:2", "--quiet"]) == 2
    out, err = capsys.readouterr()
    assert out.count("bad input: model.steady_area_ratio must be at most 1") == 2
    assert err == (
        "casadi-shock: error: none of the 2 cases solved; the first: bad input:"
        " model.steady_area_ratio must be at most 1, got 2\n"
    )
    assert main(["sweep", G12D, "--vary", "model.steady_area_ratio=0.42:2:2", "--quiet"]) == 0
    assert capsys.readouterr().out.count(" ok\n") == 1


def test_a_short_time_is_written_in_significant_digits_not_as_zero(g12d_problem):
    import dataclasses

    from casadi_shock.problem.units import seconds

    assert [seconds(t) for t in (2.83771, 0.1, 0.0, 2e-5)] == ["2.8377", "0.1000", "0.0000", "2.000e-05"]
    solution = solve(g12d_problem)
    short = dataclasses.replace(solution, filling_time=2e-5, time_of_max_force=6e-6)
    assert "t_f   = 2.000e-05 s" in short.describe() and "at t = 6.000e-06 s" in short.describe()


@pytest.mark.parametrize("argv", [["solve", G12D, "--json"], ["solve", "no-such-problem", "--json"]])
def test_a_reader_that_closes_the_pipe_gets_no_traceback(argv):
    """A command's JSON, a failure's too, into a reader that has gone (`| head -0`): the status is
    the command's, and stderr holds no traceback."""
    script = shutil.which("casadi-shock")
    command = [script] if script else [sys.executable, "-m", "casadi_shock.cli"]
    with subprocess.Popen([*command, *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE) as process:
        process.stdout.close()  # before the command, still importing, writes a byte
        error = process.stderr.read().decode()
        status = process.wait(timeout=120)
    assert "Traceback" not in error and "BrokenPipeError" not in error
    assert status == (0 if argv[1] == G12D else 2)
