"""What the wheel carries: every subpackage, the problem files, ``py.typed`` and the licence; and
that an installed package finds its problem files from any folder."""

from __future__ import annotations

import subprocess
import sys
import tomllib
import zipfile

import pytest

from tests.conftest import ROOT


def test_the_listed_packages_are_every_folder_of_the_package():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {
        ".".join(path.parent.relative_to(ROOT).parts) for path in (ROOT / "casadi_shock").rglob("__init__.py")
    }
    assert listed == found | {"casadi_shock.problems"}


@pytest.mark.slow
def test_the_wheel_carries_the_problem_files_and_finds_them_installed(tmp_path):
    built = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(tmp_path), str(ROOT)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert built.returncode == 0, built.stderr
    wheel = next(tmp_path.glob("casadi_shock-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    problems = sorted(p.name for p in (ROOT / "problems").glob("*.toml"))
    assert sorted(n.rpartition("/")[2] for n in names if n.startswith("casadi_shock/problems/")) == problems
    assert "casadi_shock/py.typed" in names
    assert any(n.endswith("LICENSE") for n in names)
    installed = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(installed)
    script = (
        "import casadi_shock as cs; folder = cs.examples_folder();"
        f" assert str(folder).startswith({str(installed)!r}), folder;"
        " print(cs.solve(cs.load_example('g12d-64ft-205fps')).max_force)"
    )
    done = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={"PYTHONPATH": str(installed), "CASADI_SHOCK_AUTOCOMPILE": "off", "CASADI_SHOCK_CACHE": "off"},
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert float(done.stdout) == pytest.approx(7268.29, rel=1e-6)
