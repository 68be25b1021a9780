"""Tables I and II recomputed, the report's data as printed, the figures and table commands."""

from __future__ import annotations

import json

import pytest

import casadi_shock as cs
from casadi_shock import load_problem, solve
from casadi_shock.analysis.report import load_cases, table1, table1_summary, table2, table2_case
from casadi_shock.cli import main
from casadi_shock.physics.published import COMBINATIONS, TABLE_I, TABLE_I_CASES, TABLE_II
from tests.conftest import PROBLEMS

# Table I as docs/explanation/model.md prints it (row-by-row reading), copied here as text: a second
# transcription for ``tables.TABLE_I`` to be checked against.
MODEL_MD_TABLE_I = """
| 1 | -3 | 16 | -11 | -23 | -25 | 93 | 106 | 72 | 4 | 8 | 1 | 16 |
| 2 | 15 | 1 | -22 | -5 | 9 | 70 | 81 | 51 | 17 | 17 | -12 | 26 |
| 3 | 18 | 42 | 10 | 11 | 11 | 142 | 158 | 116 | 29 | 28 | -8 | 34 |
| 4 | 0 | 20 | -8 | -17 | -18 | 100 | 114 | 79 | 1 | 10 | 2 | 17 |
| 5 | -40 | -35 | -52 | -50 | -56 | -5 | 2 | -17 | 19 | -7 | -9 | -4 |
| 6 | -4 | 12 | -15 | -36 | -39 | 78 | 90 | 58 | -8 | 3 | -20 | 10 |
| 7 | -40 | -37 | -54 | -53 | -59 | -11 | -5 | -23 | -28 | -24 | -33 | -8 |
| 8 | -23 | -14 | -36 | -45 | -50 | 29 | 39 | 14 | -19 | -11 | -27 | 1 |
| 9 | 21 | -9 | -31 | -30 | -35 | 43 | 53 | 26 | 0 | 12 | -14 | -1 |
| 10 | -12 | 5 | -19 | -16 | -21 | 77 | 89 | 57 | 22 | 40 | 7 | 16 |
| 11 | 17 | 39 | 7 | -22 | -24 | 128 | 144 | 103 | 1 | 17 | -2 | 17 |
"""
MODEL_MD_CASES = [  # (D_o ft, W lb, v_s ft/s, F_max lb), the columns of Table I
    (3, 0.5, 50, 6.5), (3, 0.5, 70, 9.3), (3, 0.5, 85, 16.9),
    (28, 203, 225, 2400), (28, 220, 306, 4720),
    (28, 439, 255, 5490), (28, 439, 272, 5900), (28, 439, 275, 7050),
    (64, 2200, 205, 6356), (64, 2200, 240, 7086),
    (100, 4550, 184, 9283), (100, 5410, 156, 8285),
]  # fmt: skip


@pytest.fixture(scope="module")
def cells():
    return table1()


def test_table_i_holds_model_md_values_exactly():
    rows = [line.strip("| ").split(" | ") for line in MODEL_MD_TABLE_I.strip().splitlines()]
    expected = {int(row[0]): tuple(int(value) for value in row[1:]) for row in rows}
    assert TABLE_I == expected


def test_table_i_columns_are_the_problem_files_in_order():
    cases = load_cases()
    for case, (diameter, weight, velocity, force) in zip(TABLE_I_CASES, MODEL_MD_CASES, strict=True):
        problem = cases[case]
        assert problem.parachute.diameter == diameter
        assert problem.load.weight == weight
        assert problem.deployment.velocity == velocity
        assert problem.measured.max_force == force


def test_published_coefficients_as_printed():
    # Spot checks against the report's Tables III-VII (first, last and a middle entry).
    assert COMBINATIONS[11].area[1] == 0.2971001416 and COMBINATIONS[11].area[-1] == 161.4535189751
    assert COMBINATIONS[11].inflow[0] == 5.2738316591 and COMBINATIONS[11].inflow[-1] == -10148.8700778727
    assert COMBINATIONS[1].inflow[3] == -6430.731274966 and len(COMBINATIONS[1].area) == 8
    assert COMBINATIONS[4].inflow[10] == 2747.4930266612
    assert COMBINATIONS[5].inflow[5] == -54643.8108733129
    assert COMBINATIONS[6].area[-1] == -375.012364099 and len(COMBINATIONS[6].inflow) == 10
    assert COMBINATIONS[1].area == COMBINATIONS[4].area == COMBINATIONS[5].area


def test_every_cell_is_present_with_the_papers_value(cells):
    assert [(c.combination, c.case) for c in cells] == [
        (number, case) for number in sorted(COMBINATIONS) for case in TABLE_I_CASES
    ]
    for cell in cells:
        assert cell.paper_deviation == TABLE_I[cell.combination][TABLE_I_CASES.index(cell.case)]
        assert cell.status == "ok"


def test_a_cell_is_the_solve_of_its_problem_file(cells):
    cell = next(c for c in cells if c.combination == 4 and c.case == "c9-28ft-test01-225fps")
    solution = solve(load_problem(PROBLEMS / f"{cell.case}.toml").with_combination(4))
    assert cell.computed_max_force == solution.max_force
    assert cell.computed_deviation == pytest.approx(100 * (solution.max_force / 2400 - 1), rel=1e-12)
    assert cell.difference == pytest.approx(cell.computed_deviation - (-17), rel=1e-12)


def test_summary_counts(cells):
    summary = table1_summary(cells)
    assert summary["cells"] == summary["solved"] == 60
    assert summary["within_10_points"] == sum(abs(c.difference) <= 10 for c in cells)
    assert summary["paper_fits"] == sum(abs(c.paper_deviation) <= 10 for c in cells)


def test_table_ii_rows_use_its_data():
    rows = table2()
    assert [row.combination for row in rows] == [1, 4, 5, 6]
    for row in rows:
        source = TABLE_II[row.combination]
        assert (row.diameter, row.weight, row.velocity) == (source.diameter, source.weight, source.velocity)
        assert row.paper_filling_time == source.filling_time


def test_table_ii_case_takes_the_series_assumptions():
    cases = load_cases()
    case, problem = table2_case(cases, 1)  # 28 ft, 203 lb at 255 ft/s: no such test
    assert case == "c9-28ft-test01-225fps"
    assert problem.deployment.velocity == 255.0
    assert problem.deployment.altitude == cases[case].deployment.altitude


def test_table1_command_json(capsys):
    assert main(["table1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["cells"]) == 60
    keys = {"combination", "case", "paper_deviation", "computed_deviation", "measured_max_force"}
    assert keys | {"computed_max_force", "filling_time"} <= set(out["cells"][0])
    assert out["units"]["computed_max_force"] == "lbf" and out["units"]["paper_deviation"] == "%"
    assert out["summary"]["cells"] == 60


def test_table_commands_print_their_summaries(capsys, tmp_path):
    assert main(["table1", "--plot", str(tmp_path / "t1.png")]) == 0
    assert "cells agree within 10 points" in capsys.readouterr().out
    assert (tmp_path / "t1.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["table2"]) == 0
    assert "Table II t_f" in capsys.readouterr().out
    assert main(["table1", "--problems", str(tmp_path)]) == 2


@pytest.mark.slow
def test_figures_command_writes_every_figure(tmp_path, capsys):
    assert main(["figures", "--out", str(tmp_path)]) == 0
    written = capsys.readouterr().out.split()
    assert len(written) == 7
    for path in written:
        assert open(path, "rb").read(4) == b"\x89PNG"


def test_table_i_bands_hold_the_untuned_cells_and_say_where_the_report_lies(cells):
    from casadi_shock.analysis.report import describe_bands, table1_bands

    bands = table1_bands(combinations=(11,))
    by_case = {cell.case: cell for cell in cells if cell.combination == 11}
    assert len(bands) == len(by_case) == 12
    for band in bands:
        cell = by_case[band.case]
        assert band.solved == band.cases and band.cases > 1  # every corner of the ranges solved
        assert band.low <= cell.computed_deviation <= band.high  # the file's own values inside
        assert band.inside == (band.low - 0.5 <= band.paper_deviation <= band.high + 0.5)
    assert "published cells lie inside" in describe_bands(bands)


def test_a_bad_range_is_refused(tmp_path, g12d_path):
    text = g12d_path.read_text()
    for bad, words in (
        ('"parachute.weight" = [0.0, 130.0]', '"parachute.weight" = [130.0, 0.0]'),
        ('"parachute.weight" = [0.0, 130.0]', '"parachute.colour" = [0.0, 1.0]'),
    ):
        path = tmp_path / "bad.toml"
        path.write_text(text.replace(bad, words))
        with pytest.raises(cs.ProblemError, match="ranges.parachute"):
            cs.load_problem(path)
