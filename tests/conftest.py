"""Shared fixtures: the problem files of ``problems/`` and the report's combinations, and the
``slow`` tests left out unless ``--slow`` is given or ``CI`` is set (CI runs them)."""

from __future__ import annotations

import atexit
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

from casadi_shock import (
    BatchOptions,
    Deployment,
    Inflation,
    Load,
    Parachute,
    Problem,
    SolveOptions,
    load_problem,
    solve,
)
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
#: The problem files, and those the tests name: the G-12D at 205 ft/s (the tests' usual case),
#: C-9 Test 44 (Table II's extraction), the reefed G-11A and the two unreefed G-11A cases.
PROBLEMS = ROOT / "problems"
G12D_205 = PROBLEMS / "g12d-64ft-205fps.toml"
C9_TEST44 = PROBLEMS / "c9-28ft-test44-255fps.toml"
G11A_REEFED = PROBLEMS / "g11a-100ft-4550lb-184fps-reefed.toml"
G11A_184 = PROBLEMS / "g11a-100ft-4550lb-184fps.toml"
G11A_156 = PROBLEMS / "g11a-100ft-5410lb-156fps.toml"
#: The report's cases (unreefed), and the worked examples of reefed openings.
PROBLEM_FILES = sorted(p for p in PROBLEMS.glob("*.toml") if "[[reefing]]" not in p.read_text())
REEFED_FILES = sorted(p for p in PROBLEMS.glob("*.toml") if "[[reefing]]" in p.read_text())
#: A problem in SI units: a 19.5 m canopy, 1000 kg, 62.5 m/s at 1500 m.
SI_PROBLEM = Problem(
    units="SI",
    parachute=Parachute(diameter=19.5, line_length=19.5),
    load=Load(mass=1000.0),
    deployment=Deployment(velocity=62.5, altitude=1500.0),
    inflation=Inflation(combination=11),
)


#: Values of the environment variable CI that do not mean "in CI".
NOT_CI = ("", "0", "false")


def pytest_addoption(parser):
    parser.addoption(
        "--slow",
        action="store_true",
        default=False,
        help="run the tests marked slow too (left out by default; CI runs them: CI set, not 0 or false)",
    )


def runs_slow_tests(config) -> bool:
    """Whether the ``slow`` tests run: with ``--slow``, in CI (the environment variable CI set to
    anything but "0" or "false"), or when ``-m`` names the marker (``-m slow``, ``-m "not slow"``:
    the expression chooses)."""
    return (
        config.getoption("--slow")
        or os.environ.get("CI", "").strip().lower() not in NOT_CI
        or "slow" in (config.getoption("markexpr") or "")
    )


def pytest_report_header(config):
    if not runs_slow_tests(config):
        return "slow tests: deselected (run them with --slow, as CI does with CI=1)"
    return None


def pytest_collection_modifyitems(config, items):
    """Deselects the ``slow`` tests on a developer's machine (pytest's summary counts them)."""
    if runs_slow_tests(config):
        return
    slow = [item for item in items if item.get_closest_marker("slow") is not None]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if item.get_closest_marker("slow") is None]


#: Whether xdist's controller has counted the workers' deselected tests already.
_DESELECTIONS_COUNTED = pytest.StashKey[bool]()


class _Deselected:
    """A test an xdist worker deselected, by its node id: what the controller's summary counts
    (and other plugins' summaries read as a report, with a ``__dict__``)."""

    def __init__(self, nodeid: str) -> None:
        self.nodeid = nodeid


def pytest_deselected(items):
    """In an xdist worker, the tests it deselected (by the hook above, by -m or -k) for the
    controller, whose summary would otherwise not count them: the worker collects, not it."""
    config = getattr(items[0], "config", None) if items else None  # none in the controller's
    if config is not None and hasattr(config, "workeroutput"):
        config.workeroutput.setdefault("deselected", []).extend(item.nodeid for item in items)


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    """xdist's controller: the deselected tests of the first worker that finishes (each worker
    collects the whole suite and deselects the same), counted in the summary."""
    deselected = getattr(node, "workeroutput", {}).get("deselected")
    if deselected and not node.config.stash.get(_DESELECTIONS_COUNTED, False):
        node.config.stash[_DESELECTIONS_COUNTED] = True
        node.config.hook.pytest_deselected(items=[_Deselected(nodeid) for nodeid in deselected])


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


def batched(**fields) -> SolveOptions:
    """SolveOptions whose batch settings are ``fields`` (:class:`~casadi_shock.BatchOptions`)."""
    return SolveOptions(batch=BatchOptions(**fields))


def run_on_force(problem: Problem, time: np.ndarray, collocation=None) -> np.ndarray:
    """The force a problem makes at the times (s after snatch), the open canopy's after full
    inflation: what a record of its opening would read, noise-free."""
    time = np.asarray(time, dtype=float)
    return solve(problem.with_until(float(time[-1])), collocation).history_at(time=time).force


def reference_case(params) -> dict:
    """A :class:`~casadi_shock.physics.parameters.Parameters` as the reference solver's plain dict."""
    case = {name: getattr(params, name) for name in params.__dataclass_fields__}
    case["area"] = list(params.area)
    case["inflow"] = list(params.inflow)
    return case


def reefed_reference(problem: Problem, rtol: float = 1e-12) -> dict:
    """The problem as the independent solver's inputs, and its answer."""
    case = reference_case(problem.parameters())
    if problem.inflation.combination is None:
        case["final_area"], case["final_inflow"] = problem.inflation.polynomials()
    case["tethered"] = problem.load.tethered
    case["until"] = problem.deployment.until
    if problem.load.tethered:
        case["load_mass"] = 1.0  # plays no part; the reference divides by it
    lines = []
    for line in problem.reefing:
        entry = {
            "line_length": line.line_length,
            "area_ratio": line.area_ratio,
            "cutter_time": line.cutter_time,
        }
        entry.update({name: list(getattr(line, name)) for name in ("area", "inflow") if getattr(line, name)})
        lines.append(entry)
    from tests.reference_solver import reference_staged

    return reference_staged(case, lines, rtol)


def assert_stages_agree(solution, reference: dict, rel: float = 1e-7) -> None:
    """Every stage of a solution as the independent solver's (:func:`reefed_reference`): its kind,
    span, fill time, force maximum and that maximum's time; and the opening's maximum and stage."""
    assert [stage.kind for stage in solution.stages] == [stage["kind"] for stage in reference["stages"]]
    for found, expected in zip(solution.stages, reference["stages"]):
        assert found.start == pytest.approx(expected["start"], rel=rel, abs=1e-9)
        assert found.end == pytest.approx(expected["end"], rel=rel)
        if expected["filling_time"] is not None:
            assert found.filling_time == pytest.approx(expected["filling_time"], rel=rel)
        assert found.max_force == pytest.approx(expected["max_force"], rel=rel)
        assert found.time_of_max_force == pytest.approx(expected["time_of_max_force"], rel=rel)
    assert solution.max_force == pytest.approx(reference["max_force"], rel=rel)
    assert solution.stage_of_max_force == reference["stage_of_max_force"]


@pytest.fixture(scope="session", autouse=True)
def batches_take_the_fast_path():
    """The suite's batches are small: they take the fast path they test, not the single solves
    a small batch takes before its fast path is built (``BatchOptions.single_solves_below``'s
    default, tested on its own in test_studies.py). Session-wide, so that module-scoped batches
    see it too."""
    from casadi_shock.solver import options

    kept, options.SINGLE_SOLVES_BELOW = options.SINGLE_SOLVES_BELOW, 0
    yield
    options.SINGLE_SOLVES_BELOW = kept


@pytest.fixture(params=PROBLEM_FILES, ids=[path.stem for path in PROBLEM_FILES])
def problem(request):
    return load_problem(request.param)


@pytest.fixture(params=sorted(COMBINATIONS))
def combination(request) -> int:
    return request.param


@pytest.fixture(scope="session")
def g12d_path() -> Path:
    """The G-12D's problem file at 205 ft/s, the tests' usual case."""
    return G12D_205


@pytest.fixture(scope="session")
def g12d_problem(g12d_path) -> Problem:
    """The G-12D's problem at 205 ft/s, loaded once: a Problem is a frozen dataclass of frozen
    sections and tuples, so the tests share it (``with_value`` and the like make new ones)."""
    return load_problem(g12d_path)


@pytest.fixture(scope="session")
def c9_path() -> Path:
    """C-9 Test 44's problem file (255 ft/s), the case of Table II's inflow extraction."""
    return C9_TEST44


@pytest.fixture(scope="session")
def c9_problem(c9_path) -> Problem:
    """C-9 Test 44's problem, loaded once (shared, as :func:`g12d_problem`)."""
    return load_problem(c9_path)


@pytest.fixture(scope="session")
def reefed_path() -> Path:
    """The reefed G-11A's problem file (4550 lb at 184 ft/s, one reefing line)."""
    return G11A_REEFED


@pytest.fixture(scope="session")
def reefed_problem(reefed_path) -> Problem:
    """The reefed G-11A's problem, loaded once (shared, as :func:`g12d_problem`)."""
    return load_problem(reefed_path)
