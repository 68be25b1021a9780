"""Sphinx configuration of the casadi-shock documentation.

Build (warnings are errors):

    python -m sphinx -W --keep-going -b html docs docs/_build/html

The tutorials' notebooks are executed during the build; ``CASADI_SHOCK_DOCS_EXECUTE=off`` builds
without executing them (for iterating on the text), ``cache`` reuses earlier executions of
notebooks that did not change.
"""

from __future__ import annotations

import os
import sys
from importlib import metadata
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(ROOT))

# -- Project ---------------------------------------------------------------------------------

project = "casadi-shock"
author = "The casadi-shock developers"
copyright = "2026, The casadi-shock developers"
try:
    release = metadata.version("casadi-shock")
except metadata.PackageNotFoundError:  # built from a checkout that is not installed
    import tomllib

    release = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
version = release

# -- Extensions ------------------------------------------------------------------------------

extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "numpydoc",
    "sphinxarg.ext",
    "casadi_shock_docs",
]

exclude_patterns = ["_build", "_ext", "measurements", "**.ipynb_checkpoints", "Thumbs.db", ".DS_Store"]
templates_path: list[str] = []

# -- MyST and the notebooks ------------------------------------------------------------------

myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
myst_dmath_double_inline = True

_EXECUTE = os.environ.get("CASADI_SHOCK_DOCS_EXECUTE", "force").strip().lower()
if _EXECUTE in ("off", "0", "no", "false"):
    nb_execution_mode = "off"
elif _EXECUTE == "cache":
    nb_execution_mode = "cache"
else:
    nb_execution_mode = "force"
nb_execution_timeout = 900
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True

# -- API reference -----------------------------------------------------------------------------

autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_default_options = {"exclude-members": "__init__, __new__, __post_init__"}
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks: set[str] = set()
numpydoc_xref_param_type = False
numpydoc_attributes_as_param_list = True

# -- HTML --------------------------------------------------------------------------------------

html_theme = "furo"
html_title = f"casadi-shock {release}"
html_static_path: list[str] = []
html_show_sourcelink = False
