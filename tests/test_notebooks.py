"""The tutorial notebooks use the public API only and are committed without outputs.

Their code cells are parsed, not run (the notebooks themselves run under nbmake and in the docs
build): the only module of the package a notebook imports is ``casadi_shock`` itself, every
``cs.NAME`` it uses is in ``casadi_shock.__all__`` (or is ``__version__``), nothing private is
reached through a public module, and its other imports are the standard library's and those the
tutorials may use. A committed notebook has no outputs and no execution counts (the docs build
executes the notebooks and shows the outputs of the code it was built from), and every cell keeps
an id of its own.
"""

from __future__ import annotations

import ast
import json
import sys

import pytest

import casadi_shock
from tests.conftest import ROOT

NOTEBOOKS = sorted((ROOT / "docs" / "tutorials").glob("*.ipynb"))
PUBLIC = frozenset(casadi_shock.__all__) | {"__version__"}
#: What a notebook may import besides casadi_shock and the standard library.
ALLOWED = frozenset({"numpy", "matplotlib.pyplot", "pandas", "IPython.display"})


def _code_cells(notebook: dict) -> list[str]:
    """The sources of a notebook's code cells, without IPython's magics and shell escapes."""
    sources = []
    for cell in notebook["cells"]:
        if cell["cell_type"] == "code":
            lines = "".join(cell["source"]).splitlines()
            sources.append("\n".join(line for line in lines if line.lstrip()[:1] not in ("%", "!")))
    return sources


def _allowed(module: str) -> bool:
    return module in ALLOWED or module.split(".")[0] in sys.stdlib_module_names


def _root_name(node: ast.expr) -> str | None:
    while isinstance(node, ast.Attribute):
        node = node.value
    return node.id if isinstance(node, ast.Name) else None


def violations(sources: list[str]) -> list[str]:
    """What in these code cells (one notebook's, in order) goes past the public API."""
    # (where, node): "code cell N, line L" for every node of every cell
    nodes = [
        (f"code cell {number}, line {getattr(node, 'lineno', '?')}", node)
        for number, source in enumerate(sources, start=1)
        for node in ast.walk(ast.parse(source))
    ]
    found = []
    aliases = set()  # the names the notebook binds to the package itself
    for where, node in nodes:
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == "casadi_shock":
                    aliases.add(alias.asname or "casadi_shock")
                elif alias.name.startswith("casadi_shock."):
                    found.append(f"{where}: imports the module {alias.name}")
                elif not _allowed(alias.name):
                    found.append(f"{where}: imports {alias.name}")
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level:
                found.append(f"{where}: a relative import")
            elif module == "casadi_shock":
                for alias in node.names:
                    if alias.name not in PUBLIC:
                        found.append(f"{where}: imports {alias.name!r}, not a public name")
            elif module.startswith("casadi_shock."):
                found.append(f"{where}: imports from the module {module}")
            elif not _allowed(module):
                found.append(f"{where}: imports from {module}")
    for where, node in nodes:
        if isinstance(node, ast.Attribute) and _root_name(node) in aliases:
            chain = []
            part = node
            while isinstance(part, ast.Attribute):
                chain.append(part.attr)
                part = part.value
            first, *rest = reversed(chain)
            if first not in PUBLIC:
                found.append(f"{where}: {part.id}.{first} is not in casadi_shock.__all__")
            elif any(name.startswith("_") for name in rest):
                found.append(f"{where}: {part.id}.{'.'.join(reversed(chain))} is private")
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id in ("getattr", "hasattr")
            and len(node.args) >= 2
            and isinstance(node.args[0], ast.Name)
            and node.args[0].id in aliases
            and not (isinstance(node.args[1], ast.Constant) and node.args[1].value in PUBLIC)
        ):
            found.append(f"{where}: {node.func.id} of the package by a name not in __all__")
    return sorted(set(found))


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 7, NOTEBOOKS


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda path: path.name)
def test_a_notebook_uses_only_the_public_api(path):
    sources = _code_cells(json.loads(path.read_text()))
    assert sources, f"{path.name} has no code"
    assert violations(sources) == []
    assert any("import casadi_shock as cs" in source for source in sources), "the notebooks import it as cs"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda path: path.name)
def test_a_notebook_is_committed_without_outputs(path):
    notebook = json.loads(path.read_text())
    assert (notebook["nbformat"], notebook["nbformat_minor"]) >= (4, 5), "cell ids need nbformat 4.5"
    ids = [cell.get("id") for cell in notebook["cells"]]
    assert all(ids) and len(set(ids)) == len(ids), f"cell ids missing or repeated: {ids}"
    for cell in notebook["cells"]:
        if cell["cell_type"] == "code":
            assert cell["outputs"] == [], f"cell {cell['id']} has outputs"
            assert cell["execution_count"] is None, f"cell {cell['id']} has an execution count"


@pytest.mark.parametrize(
    "source",
    [
        "from casadi_shock.physics import equations",
        "import casadi_shock.figures",
        "from casadi_shock import plotting",
        "import casadi_shock as cs\ncs.plotting.axes()",
        "import casadi_shock as cs\nx = cs.equations._private",
        "import casadi_shock as cs\ngetattr(cs, 'plotting')",
        "import scipy",
        "from .local import thing",
    ],
)
def test_the_check_finds_what_goes_past_the_public_api(source):
    assert violations([source])


def test_the_check_passes_the_public_api_across_cells():
    cells = [
        "import numpy as np\nimport casadi_shock as cs\nfrom casadi_shock import solve",
        "s = cs.solve(cs.load_example('g12d-64ft-205fps'))\nv = cs.equations.max_volume",
        "print(cs.__version__, cs.published.TABLE_I[11])",
        "import tempfile\nfrom IPython.display import Image\n%matplotlib inline",
    ]
    assert violations(_code_cells({"cells": [{"cell_type": "code", "source": c} for c in cells]})) == []
