"""The documentation: the whole site builds with warnings as errors (slow), and the pages made from
the package cannot leave anything out: every public name is in a group of the API reference,
every key of a problem file is in the problem-file page, every result and history column has its
unit listed; the citation file and the changelog name the package's version."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS / "_ext"))

docs_extension = pytest.importorskip("casadi_shock_docs", reason="the docs extension needs Sphinx")

VERSION = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]


def test_every_public_name_is_in_one_group_of_the_api_reference():
    assert docs_extension.grouping_problems() == []


def test_a_public_name_in_no_group_is_found():
    problems = docs_extension.grouping_problems([*docs_extension.public_names(), "brand_new_function"])
    assert len(problems) == 1 and "brand_new_function" in problems[0]


def test_every_group_member_resolves_to_an_object():
    for group in docs_extension.API_GROUPS:
        for directive, target in docs_extension.api_entries(group):
            assert directive in ("autofunction", "autoclass", "autoexception", "automodule"), target


def test_the_problem_file_tables_list_every_key_of_the_catalogue():
    from casadi_shock.problem import catalogue

    shown = {row["key"] for section in catalogue.SECTIONS for row in docs_extension.key_rows(section)}
    assert shown == {docs_extension.shown_key(entry.key) for entry in catalogue.ENTRIES}
    for section in catalogue.SECTIONS:
        for row in docs_extension.key_rows(section):
            assert row["meaning"] and row["default"] and row["values"], row
            assert row["imperial"] and row["SI"], row


def test_the_problem_file_page_renders_every_section():
    from casadi_shock.problem import catalogue

    page = (DOCS / "reference" / "problem-file.md").read_text()
    rendered = set(re.findall(r"```\{problem-file-keys\} (\S+)", page))
    arguments = {docs_extension.SECTION_ARGUMENTS.get(name, name) for name in rendered}
    assert arguments == set(catalogue.SECTIONS)


def test_every_result_and_history_column_has_its_units():
    from casadi_shock.problem import units

    results = {row[0] for row in docs_extension.quantity_rows("results")}
    history = {row[0] for row in docs_extension.quantity_rows("history")}
    assert results == set(units.RESULT_QUANTITIES)
    assert history == set(units.HISTORY_QUANTITIES)
    for row in docs_extension.quantity_rows("results") + docs_extension.quantity_rows("history"):
        assert row[1] in units.QUANTITIES and all(row[2:]), row


def test_the_report_data_tables_hold_every_published_number():
    from casadi_shock.physics.published import COMBINATIONS, TABLE_I, TABLE_II

    for number, combination in COMBINATIONS.items():
        rows = docs_extension.combination_rows(number)
        assert [float(r[1]) for r in rows if r[1] != "—"] == list(combination.area)
        assert [float(r[2]) for r in rows if r[2] != "—"] == list(combination.inflow)
    header, rows = docs_extension.table_one_rows()
    assert [[int(v) for v in row[1:]] for row in rows] == [list(v) for v in TABLE_I.values()]
    assert len(docs_extension.table_two_rows()) == len(TABLE_II)


def test_the_citation_file_cites_this_version_and_the_report():
    yaml = pytest.importorskip("yaml")
    citation = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert citation["cff-version"] == "1.2.0"
    assert citation["title"] == "casadi-shock"
    assert str(citation["version"]) == VERSION
    assert citation["license"] == "MIT"
    assert citation["authors"] == [{"name": "The casadi-shock developers"}]
    (report,) = citation["references"]
    assert report["type"] == "report" and report["year"] == 1975
    assert [a["family-names"] for a in report["authors"]] == ["Heinrich", "Noreen", "Saari"]


def test_the_changelog_has_a_section_for_this_version():
    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert re.search(rf"^## \[{re.escape(VERSION)}\] - \d{{4}}-\d{{2}}-\d{{2}}$", changelog, re.MULTILINE)


def test_the_recorder_refuses_a_benchmark_that_does_not_exist(capsys):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import record

    assert record.main(["no_such_benchmark"]) == 2
    assert "no benchmark named" in capsys.readouterr().err
    header = record.header("solve_speed", ["--repeats", "3"])
    assert header.startswith("$ python3 benchmarks/solve_speed.py --repeats 3\n")
    assert "casadi-shock" in header and "CPUs" in header


@pytest.mark.slow
def test_the_site_builds_with_warnings_as_errors(tmp_path):
    pytest.importorskip("myst_nb")
    command = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html"]
    done = subprocess.run(
        [*command, str(DOCS), str(tmp_path / "html")],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-6000:]
    assert (tmp_path / "html" / "explanation" / "model.html").is_file()
    assert (tmp_path / "html" / "tutorials" / "00_quickstart.html").is_file()
