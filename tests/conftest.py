"""Shared fixtures: the problem files of ``problems/`` and the report's combinations."""

from __future__ import annotations

from pathlib import Path

import pytest

from casadi_shock import load_problem
from casadi_shock.physics.published import COMBINATIONS

ROOT = Path(__file__).resolve().parent.parent
PROBLEM_FILES = sorted((ROOT / "problems").glob("*.toml"))


def reference_case(params) -> dict:
    """A :class:`~casadi_shock.physics.parameters.Parameters` as the reference solver's plain dict."""
    case = {name: getattr(params, name) for name in params.__dataclass_fields__}
    case["area"] = list(params.area)
    case["inflow"] = list(params.inflow)
    return case


@pytest.fixture(params=PROBLEM_FILES, ids=[path.stem for path in PROBLEM_FILES])
def problem(request):
    return load_problem(request.param)


@pytest.fixture(params=sorted(COMBINATIONS))
def combination(request) -> int:
    return request.param
