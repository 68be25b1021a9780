"""Shared fixtures: the problem files of ``problems/`` and the report's combinations."""

from __future__ import annotations

import atexit
import math
import os
import shutil
import tempfile
from pathlib import Path

import pytest

from casadi_shock import Deployment, Inflation, Load, Parachute, Problem, load_problem
from casadi_shock.physics.published import COMBINATIONS

ROOT = Path(__file__).resolve().parent.parent
# The suite solves with CasADi's virtual machine, not with what `casadi-shock compile` left in
# the user's cache (tests/test_compiled.py makes caches of its own): an empty folder of its own,
# unless CASADI_SHOCK_CACHE names one (to run the suite on a compiled cache). Nor does a solve of
# the command line compile in the background (tests/test_compiled.py turns it on where it tests it).
os.environ.setdefault("CASADI_SHOCK_AUTOCOMPILE", "off")
if "CASADI_SHOCK_CACHE" not in os.environ:
    os.environ["CASADI_SHOCK_CACHE"] = _EMPTY_CACHE = tempfile.mkdtemp(prefix="casadi-shock-cache-")
    atexit.register(shutil.rmtree, _EMPTY_CACHE, ignore_errors=True)
#: The report's cases (unreefed), and the worked examples of reefed openings.
PROBLEM_FILES = sorted(p for p in (ROOT / "problems").glob("*.toml") if "[[reefing]]" not in p.read_text())
REEFED_FILES = sorted(p for p in (ROOT / "problems").glob("*.toml") if "[[reefing]]" in p.read_text())
#: A problem in SI units: a 19.5 m canopy, 1000 kg, 62.5 m/s at 1500 m.
SI_PROBLEM = Problem(
    units="SI",
    parachute=Parachute(diameter=19.5, line_length=19.5),
    load=Load(mass=1000.0),
    deployment=Deployment(velocity=62.5, altitude=1500.0),
    inflation=Inflation(combination=11),
)


def envelope_problem(
    diameter, loading, lines, chute, suspension, drag, velocity, angle, density, combination
) -> Problem:
    """A case of a wide envelope from its shares: load weight = loading * S_o, line length =
    lines * D_o, parachute and suspension weights as shares of the load's, load drag area as a
    share of S_o (imperial units)."""
    area = math.pi * diameter**2 / 4
    load = loading * area
    return Problem(
        parachute=Parachute(
            diameter=diameter,
            line_length=lines * diameter,
            weight=chute * load,
            suspension_weight=suspension * load,
        ),
        load=Load(weight=load, drag_area=drag * area),
        deployment=Deployment(velocity=velocity, angle=angle, density=density),
        inflation=Inflation(combination=combination),
    )


def reference_case(params) -> dict:
    """A :class:`~casadi_shock.physics.parameters.Parameters` as the reference solver's plain dict."""
    case = {name: getattr(params, name) for name in params.__dataclass_fields__}
    case["area"] = list(params.area)
    case["inflow"] = list(params.inflow)
    return case


@pytest.fixture(scope="session", autouse=True)
def batches_take_the_fast_path():
    """The suite's batches are small: they take the fast path they test, not the single solves
    a small batch takes before its fast path is built (``batch.SINGLE_SOLVES_BELOW``, tested on
    its own in test_studies.py). Session-wide, so that module-scoped batches see it too."""
    from casadi_shock.solver import batch

    kept, batch.SINGLE_SOLVES_BELOW = batch.SINGLE_SOLVES_BELOW, 0
    yield
    batch.SINGLE_SOLVES_BELOW = kept


@pytest.fixture(params=PROBLEM_FILES, ids=[path.stem for path in PROBLEM_FILES])
def problem(request):
    return load_problem(request.param)


@pytest.fixture(params=sorted(COMBINATIONS))
def combination(request) -> int:
    return request.param
