"""Every public name of the package is what it says it is: the modules it names are modules,
and each other name is the function or class of that name (``casadi_shock.compare`` is the
comparison function, not the module it lives in)."""

from __future__ import annotations

import inspect

import pytest

import casadi_shock


@pytest.mark.parametrize("name", casadi_shock.__all__)
def test_a_public_name_is_the_object_of_that_name(name):
    value = getattr(casadi_shock, name)
    if name in casadi_shock._MODULES:
        assert inspect.ismodule(value)
    else:
        assert not inspect.ismodule(value) and value.__name__ == name


def test_compare_compares(g12d_problem):
    assert isinstance(casadi_shock.compare(g12d_problem), casadi_shock.Comparison)
