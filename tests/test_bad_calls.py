"""Bad arguments to the Python API: each call is refused before any solve, by a ProblemError
for a bad value or a TypeError for a wrong kind of thing, whose message names what is wrong
(never an AttributeError or a NaN from deep inside)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import casadi_shock as cs
from tests.conftest import G12D_205

PROBLEM = cs.load_problem(G12D_205)
PARAMETERS = PROBLEM.parameters()
TRACE = cs.Trace(np.linspace(0.0, 5.0, 51), np.linspace(0.0, 5000.0, 51))


def _sections(**changed):
    given = {name: getattr(PROBLEM, name) for name in ("parachute", "load", "deployment", "inflation")}
    return cs.Problem(**{**given, **changed})


def _parameters(**changed):
    return cs.solve_parameters(dataclasses.replace(PARAMETERS, **changed))


CALLS = {
    "a section that is not one": (
        lambda: _sections(parachute=None),
        TypeError,
        "parachute: expected a Parachute",
    ),
    "a load given as text": (lambda: _sections(load="heavy"), TypeError, "load: expected a Load, got str"),
    "a mesh that is not one": (
        lambda: cs.solve(PROBLEM, collocation="fine"),
        TypeError,
        "collocation: expected a Collocation, got str",
    ),
    "a sweep's key that is not text": (
        lambda: cs.sweep(PROBLEM, {5: [1.0]}, progress=False),
        cs.ProblemError,
        "named by a dotted key such as 'deployment.velocity', got 5",
    ),
    "a sweep over true and false": (
        lambda: cs.sweep(PROBLEM, {"deployment.velocity": [True, 200.0]}, progress=False),
        cs.ProblemError,
        "deployment.velocity: the values must be numbers, not true or false",
    ),
    "a sweep over a table": (
        lambda: cs.sweep(PROBLEM, {"deployment.velocity": np.full((2, 2), 200.0)}, progress=False),
        cs.ProblemError,
        "one list of numbers, got an array of shape \\(2, 2\\)",
    ),
    "writing no problem": (
        lambda: cs.write_problem(None, "unused.toml"),
        TypeError,
        "expected a Problem, got NoneType",
    ),
    "no trace": (lambda: cs.read_trace(None), TypeError, "the trace: expected the path of a CSV file"),
    "solving no parameters": (
        lambda: cs.solve_parameters(None),
        TypeError,
        "expected Parameters, got NoneType",
    ),
    "a negative speed": (
        lambda: _parameters(velocity=-5.0),
        cs.ProblemError,
        "parameters.velocity must be greater",
    ),
    "a NaN speed": (
        lambda: _parameters(velocity=math.nan),
        cs.ProblemError,
        "parameters.velocity must be finite",
    ),
    "no area coefficients": (
        lambda: _parameters(area=()),
        cs.ProblemError,
        "parameters.area must have at least",
    ),
    "a diameter as text": (
        lambda: _parameters(diameter="64"),
        cs.ProblemError,
        "parameters.diameter must be a number",
    ),
    "half tethered": (
        lambda: _parameters(tethered=0.5),
        cs.ProblemError,
        "parameters.tethered must be 0 or 1",
    ),
    "an angle in degrees": (
        lambda: _parameters(angle=90.0),
        cs.ProblemError,
        "parameters.angle must be at most 3.14",
    ),
    "unknown units": (
        lambda: cs.solve_parameters(PARAMETERS, units="metric"),
        cs.ProblemError,
        "units must be 'imperial' or 'SI', got 'metric'",
    ),
    "a lognormal that overflows": (
        lambda: cs.Distribution.parse("lognormal(0, 100)"),
        cs.ProblemError,
        "its mean or spread overflows a float",
    ),
    "a uniform too wide for a float": (
        lambda: cs.Distribution.parse("uniform(-1e308, 1e308)"),
        cs.ProblemError,
        "its mean or spread overflows a float",
    ),
    "a polynomial through a NaN": (
        lambda: cs.fit_polynomial([0.0, 0.5, 1.0], [0.0, math.nan, 1.0], 1),
        cs.ProblemError,
        "a NaN or infinity is among them",
    ),
    "a polynomial through lists of two lengths": (
        lambda: cs.fit_polynomial([0.0, 0.5, 1.0], [0.0, 1.0], 1),
        cs.ProblemError,
        "two lists of one length",
    ),
    "a fit's window of NaN": (
        lambda: cs.fit_area(PROBLEM, TRACE, window=math.nan),
        cs.ProblemError,
        "window must be a half-width in T",
    ),
}


@pytest.mark.parametrize("name", CALLS)
def test_a_bad_call_is_refused_by_what_is_wrong(name):
    call, kind, words = CALLS[name]
    with pytest.raises(kind, match=words):
        call()


def test_a_mesh_takes_numpys_integers_as_whole_numbers():
    mesh = cs.Collocation(inflation_intervals=np.int64(12), degree=np.int32(7))
    assert mesh == cs.Collocation() and type(mesh.degree) is int
    with pytest.raises(cs.ProblemError, match="degree must be a positive integer, got True"):
        cs.Collocation(degree=True)


def test_compiling_one_problem_file_is_not_compiling_its_letters(monkeypatch, g12d_path):
    from casadi_shock.analysis import compiling

    given = []

    def first(problem):
        given.append(problem)
        raise cs.ProblemError("stop before the solve")

    monkeypatch.setattr(compiling.compiled, "check_compilable", lambda: None)
    monkeypatch.setattr(compiling, "as_problem", first)
    with pytest.raises(cs.ProblemError, match="stop before the solve"):
        cs.compile_solvers(str(g12d_path))
    assert given == [str(g12d_path)]


def test_histories_at_times_outside_the_opening_are_bad_input():
    solution = cs.solve(PROBLEM)
    with pytest.raises(cs.ProblemError, match="T must be a one-dimensional array of times in \\[0, 1\\]"):
        solution.history_at([0.5, 1.5])
