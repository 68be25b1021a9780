"""The layout: imports only downward, small modules, and what moving files must not break."""

import ast
import json
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import casadi_shock as cs

PACKAGE = Path(cs.__file__).parent
#: The layers, lowest first: a module may import from its own layer and those before it.
LAYERS = (
    "errors",
    "memo",
    "plotting",
    "physics",
    "problem",
    "numerics",
    "solver",
    "analysis",
    "studies",
    "faces",
)
FACES = ("cli", "figures", "__main__")


def _layer(module: str) -> int:
    """The layer of a module given by its dotted name below casadi_shock."""
    top = module.split(".")[0]
    return LAYERS.index("faces" if top in FACES else top)


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        relative = path.relative_to(PACKAGE).with_suffix("")
        if relative.name == "__init__" and relative.parent == Path("."):
            continue  # the package's face re-exports the public names of every layer
        parts = relative.parts[:-1] if relative.name == "__init__" else relative.parts
        yield ".".join(parts), path


def _imports(path: Path) -> list[str]:
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("casadi_shock"):
            found += [f"{node.module}.{alias.name}" for alias in node.names]
        elif isinstance(node, ast.Import):
            found += [alias.name for alias in node.names if alias.name.startswith("casadi_shock")]
    return [name.removeprefix("casadi_shock.") for name in found]


@pytest.mark.parametrize("module, path", list(_modules()), ids=lambda v: str(v) if isinstance(v, str) else "")
def test_imports_go_only_downward(module, path):
    upward = [name for name in _imports(path) if _layer(name) > _layer(module)]
    assert not upward, f"{module} imports from a higher layer: {upward}"


def test_every_module_is_small():
    """A loose cap on length: the functions' own limits are ruff's (the test below)."""
    # by path: the packages' modules share names (problem.py, options.py)
    sizes = {
        str(path.relative_to(PACKAGE)): len(path.read_text(encoding="utf-8").splitlines())
        for _, path in _modules()
    }
    large = {name: size for name, size in sizes.items() if size > 400}
    assert not large, large


def test_the_code_keeps_to_its_lint_and_complexity_limits():
    """ruff's rules of pyproject.toml: pyflakes, pycodestyle, import order, and every function
    within a cyclomatic complexity (C901) and a number of statements (PLR0915)."""
    from tests.conftest import ROOT

    folders = [str(ROOT / name) for name in ("casadi_shock", "tests", "benchmarks")]
    done = subprocess.run(
        [sys.executable, "-m", "ruff", "check", "--no-cache", "--output-format", "concise", *folders],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-1000:]


def test_a_solution_pickles_with_its_histories(g12d_problem):
    solution = cs.solve(g12d_problem)
    copy = pickle.loads(pickle.dumps(solution))
    assert copy == solution
    np.testing.assert_array_equal(copy.history.force, solution.history.force)
    T = np.linspace(0, 1, 7)
    np.testing.assert_array_equal(copy.history_at(T).velocity, solution.history_at(T).velocity)


def in_a_new_process(script: str) -> str:
    """What a new Python process running ``script`` prints."""
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout


def test_importing_the_figures_leaves_the_matplotlib_backend_alone():
    script = (
        "import matplotlib; matplotlib.use('svg');"
        "import casadi_shock.figures, casadi_shock.cli; print(matplotlib.get_backend())"
    )
    found = in_a_new_process(script)
    assert found.strip() == "svg"


def test_loading_a_problem_defers_scipy_optimize_which_ambiance_still_gets_on_first_use(g12d_path):
    script = (
        "import sys, json, casadi_shock as cs;"
        f"cs.load_problem({str(g12d_path)!r});"
        "before = 'scipy.optimize' in sys.modules;"
        "from casadi_shock.problem.atmosphere import isa_altitude, isa_density;"
        "altitude = isa_altitude(isa_density(1500.0));"  # ambiance's from_density: scipy's newton
        "import scipy.optimize as optimize;"
        "print(json.dumps([before, altitude, type(optimize).__name__, hasattr(optimize, 'brentq')]))"
    )
    found = in_a_new_process(script)
    before, altitude, kind, whole = json.loads(found)
    assert before is False  # loading a problem imported ambiance, but not scipy.optimize
    assert altitude == pytest.approx(1500.0, abs=0.01)
    assert kind == "module" and whole  # the real module, not the stand-in


def test_a_reefed_solve_finds_its_kinks_without_scipy_optimize(reefed_path):
    """Importing scipy.optimize for the guess's brentq took 0.6 to 0.9 s of a cold reefed command."""
    script = (
        f"import sys, casadi_shock as cs; cs.solve({str(reefed_path)!r});"
        " print('scipy.optimize' in sys.modules)"
    )
    found = in_a_new_process(script)
    assert found.strip() == "False"


def test_an_unreefed_solve_imports_no_staged_module(g12d_path):
    script = (
        f"import sys, casadi_shock as cs; cs.solve({str(g12d_path)!r});"
        " print(sorted(m for m in sys.modules if 'staged' in m))"
    )
    assert in_a_new_process(script).strip() == "[]"


def test_a_batch_asks_dask_for_its_worker_only_where_dask_is_imported(g12d_path):
    """Importing distributed to ask whether this is a Dask worker took 0.8 s of a cold sweep."""
    script = (
        "import sys, casadi_shock as cs; from casadi_shock.solver import batch;"
        f"problem = cs.load_problem({str(g12d_path)!r});"
        "cs.sweep(problem, {'deployment.velocity': [180.0, 200.0]}, progress=False);"
        "print(batch.threads() >= 1, 'distributed' in sys.modules)"
    )
    found = in_a_new_process(script)
    assert found.split() == ["True", "False"]


def test_solve_parameters_refuses_what_a_problem_refuses(g12d_problem):
    params = g12d_problem.parameters()
    with pytest.raises(cs.ProblemError, match="parachute.line_length: the canopy shape"):
        cs.solve_parameters(params.replace(line_length=10.0))
    with pytest.raises(cs.ProblemError, match="a\\(T\\) = S_p/S_o must be positive"):
        cs.solve_parameters(params.replace(area=(-0.1,)))
