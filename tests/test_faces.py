"""Results as notebooks meet them: short reprs with units, HTML reprs, ``plot(ax=None)`` that
returns its Axes, ``to_pandas()``; and the package's names as type checkers see them."""

from __future__ import annotations

import ast
import subprocess
import sys

import matplotlib
import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure

import casadi_shock as cs
from casadi_shock.solver.solution import RESULTS
from tests.conftest import ROOT

matplotlib.use("Agg")


@pytest.fixture(scope="module")
def solution(g12d_problem):
    return cs.solve(g12d_problem)


@pytest.fixture(scope="module")
def reefed(reefed_problem):
    return cs.solve(reefed_problem)


@pytest.fixture(scope="module")
def study(g12d_problem):
    return cs.monte_carlo(
        g12d_problem, {"deployment.velocity": "normal(205, 5)"}, samples=12, seed=3, progress=False
    )


def axes() -> Axes:
    return Figure().subplots()


def test_a_solution_repr_is_short_and_has_units(solution, reefed):
    for found in (solution, reefed):
        text = repr(found)
        assert len(text) < 160 and "lbf" in text and " s" in text, text
    assert repr(solution).startswith("<Solution 'G-12D")
    assert "opening time" in repr(reefed)
    assert len(repr(solution.history)) < 400 and "force [lbf]" in repr(solution.history)
    assert "force [lbf]" in solution.history._repr_html_()


def test_a_solutions_html_lists_its_results_with_units(solution, reefed):
    html = solution._repr_html_()
    assert "<table>" in html and "7268.29 lbf" in html and "2.8377 s" in html
    assert "disreef: F_max" in reefed._repr_html_()


def test_plot_draws_on_the_axes_given_and_returns_them(solution, reefed, study, g12d_problem):
    sensitivities = cs.sensitivities(g12d_problem, wrt=["deployment.velocity", "load.drag_area"])
    for draw in (
        solution.plot,
        reefed.plot,
        lambda ax: solution.history.plot("velocity", ax=ax),
        lambda ax: study.plot(ax=ax),
        lambda ax: study.table.plot("filling_time", ax=ax),
        lambda ax: sensitivities.plot("max_force", ax=ax),
    ):
        given = axes()
        assert draw(ax=given) is given
        assert given.has_data()
    drawn = solution.plot(ax=axes())
    np.testing.assert_array_equal(drawn.lines[0].get_ydata(), solution.history.force)
    assert drawn.get_ylabel() == "force [lbf]" and drawn.get_xlabel() == "time after snatch [s]"


def test_plot_without_axes_makes_a_figure_of_its_own(solution):
    import matplotlib.pyplot as plt

    ax = solution.plot()
    assert isinstance(ax, Axes) and ax.figure in [plt.figure(n) for n in plt.get_fignums()]
    plt.close("all")


def test_the_tornado_draws_an_input_whose_value_is_0_by_its_derivative(g12d_problem):
    found = cs.sensitivities(g12d_problem, wrt=["deployment.velocity", "load.drag_area", "load.weight"])
    ax = found.plot("max_force", ax=axes())
    labels = [tick.get_text() for tick in ax.get_yticklabels()]
    assert set(labels) == {"load.drag_area (per ft^2)", "deployment.velocity", "load.weight"}
    widths, hatched = {}, set()
    for drawn in ax.figure.axes:  # the per-unit bars on a twin axis of their own scale
        for patch in drawn.patches:
            label = labels[round(patch.get_y() + patch.get_height() / 2)]
            widths[label] = patch.get_width()
            if patch.get_hatch():
                hatched.add(label)
    y = found.values["max_force"]
    assert widths["load.drag_area (per ft^2)"] == pytest.approx(
        found.derivatives["max_force"]["load.drag_area"] / y
    )
    assert widths["deployment.velocity"] == pytest.approx(
        found.normalised("max_force")["deployment.velocity"]
    )
    assert hatched == {"load.drag_area (per ft^2)"} and len(ax.figure.axes) == 2
    with pytest.raises(ValueError, match="no result"):
        found.plot("maximum_force", ax=axes())


def test_every_result_plots_any_result_name_it_has(study, g12d_problem):
    found = cs.sensitivities(g12d_problem, wrt=["deployment.velocity"])
    for result in found.derivatives:
        assert found.plot(result, ax=axes()).has_data()


def test_to_pandas_keeps_every_column(solution, study, g12d_problem):
    frame = solution.history.to_pandas()
    assert list(frame.columns) == list(solution.history.columns())
    table = study.table.to_pandas()
    assert len(table) == 12 and "status" in table.columns
    rows = cs.sensitivities(g12d_problem, wrt=["load.weight"]).to_pandas()
    assert set(rows["result"]) == set(RESULTS)
    assert (rows["input_unit"] == "lbf").all()


def test_reprs_of_the_other_results(study, g12d_problem):
    table = study.table
    assert repr(table).startswith("<Table: 12 cases") and "deployment.velocity [ft/s]" in repr(table)
    assert repr(study) == "<MonteCarlo: 12 cases, 12 solved, seed 3>"
    assert "<table>" in table._repr_html_()
    assert "max_force: mean" in study._repr_html_() and " lbf</td>" in study._repr_html_()
    found = cs.sensitivities(g12d_problem, wrt=["load.weight"])
    assert "F_max = 7268.29 lbf" in repr(found) and "d ln F_max / d ln load.weight" in found._repr_html_()


def test_python_m_casadi_shock_runs_the_command():
    done = subprocess.run(
        [sys.executable, "-m", "casadi_shock", "--version"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0 and done.stdout.startswith(f"casadi-shock {cs.__version__} (CasADi ")


def test_type_checkers_see_every_public_name_where_it_lives():
    """The lazy loader's homes and the TYPE_CHECKING imports name the same objects."""
    tree = ast.parse((ROOT / "casadi_shock" / "__init__.py").read_text())
    guarded = next(
        node for node in tree.body if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
    )
    seen = {}
    for node in guarded.body:
        for alias in node.names:
            assert alias.asname == alias.name  # re-exported explicitly
            seen[alias.name] = node.module
    homes = {name: home for name, home in cs._HOMES.items() if name not in cs._MODULES}
    assert {name: seen[name] for name in homes} == homes
    assert set(seen) == set(cs._HOMES) == set(cs.__all__)
    assert (ROOT / "casadi_shock" / "py.typed").is_file()


def test_the_version_is_the_packages_metadata():
    from importlib import metadata

    assert cs.__version__ == metadata.version("casadi-shock")
    assert "__version__" in dir(cs)
