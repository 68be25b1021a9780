"""The problem files installed with the package, one per test case of the report and worked
examples: the wheel's ``casadi_shock/problems/``, or a source checkout's ``problems/``."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from casadi_shock.errors import ProblemError, did_you_mean
from casadi_shock.problem.files import load_problem


def examples_folder() -> Path:
    """The folder of the installed problem files."""
    installed = Path(str(resources.files("casadi_shock") / "problems"))
    for folder in (installed, Path(__file__).resolve().parents[2] / "problems"):
        if folder.is_dir() and any(folder.glob("*.toml")):
            return folder
    raise ProblemError(f"the package's problem files are missing (looked in {installed})")


def example_names() -> list[str]:
    """The installed problem files' names (their file names without ``.toml``), sorted."""
    return sorted(path.stem for path in examples_folder().glob("*.toml"))


def example_path(name: str) -> Path:
    """The path of an installed problem file, by its name (``"g12d-64ft-205fps"``, with or
    without ``.toml``); ProblemError naming the closest names for an unknown one."""
    if not isinstance(name, str):
        raise TypeError(f"an example is named by a string, got {type(name).__name__}")
    stem = name.removesuffix(".toml")
    names = example_names()
    if stem not in names:
        hint = did_you_mean(stem, names) or "; `casadi-shock examples` lists them"
        raise ProblemError(f"no example problem named {name!r}{hint}")
    return examples_folder() / f"{stem}.toml"


def load_example(name: str):
    """The installed problem file of that name, read and checked (a
    :class:`~casadi_shock.problem.problem.Problem`)."""
    return load_problem(example_path(name))
