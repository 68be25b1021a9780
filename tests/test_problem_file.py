"""Problem files: every shipped file loads; each kind of bad input is refused by key."""

from __future__ import annotations

import math
import tomllib

import pytest

from casadi_shock import ProblemError, load_problem
from casadi_shock.physics.published import TABLE_I_CASES
from casadi_shock.problem.files import problem_from_dict
from casadi_shock.problem.units import SLUG_PER_CUBIC_FOOT
from tests.conftest import PROBLEM_FILES

G12D = {
    "name": "G-12D",
    "units": "imperial",
    "parachute": {"diameter": 64.0},
    "load": {"weight": 2200.0},
    "deployment": {"velocity": 205.0, "altitude": 1000.0},
    "inflation": {"combination": 11},
}


def variant(**sections) -> dict:
    """G12D with some sections' keys changed; a value of None deletes the key."""
    data = {key: dict(value) if isinstance(value, dict) else value for key, value in G12D.items()}
    for section, changes in sections.items():
        if not isinstance(changes, dict):
            data[section] = changes
            continue
        target = data.setdefault(section, {})
        for key, value in changes.items():
            if value is None:
                target.pop(key, None)
            else:
                target[key] = value
    return data


def refused(data: dict) -> str:
    with pytest.raises(ProblemError) as info:
        problem_from_dict(data)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_every_table_i_case_has_a_problem_file():
    assert sorted(path.stem for path in PROBLEM_FILES) == sorted(TABLE_I_CASES)


@pytest.mark.parametrize("path", PROBLEM_FILES, ids=[p.stem for p in PROBLEM_FILES])
def test_problem_files_load_with_their_measured_values(path):
    problem = load_problem(path)
    raw = tomllib.loads(path.read_text())
    assert problem.measured.max_force == raw["measured"]["max_force"]
    assert problem.parachute.diameter == raw["parachute"]["diameter"]


def test_defaults_follow_model_md():
    problem = problem_from_dict(G12D)
    params = problem.parameters()
    assert params.line_length == 64.0
    assert params.angle == pytest.approx(math.pi / 2)
    assert (params.drag_coefficient, params.steady_area_ratio) == (1.786, 0.42)
    assert (params.initial_drag_fraction, params.drag_only_until) == (0.01, 0.15)
    assert params.load_mass == pytest.approx(2200.0 / 32.174)
    assert params.parachute_mass == params.suspension_mass == params.load_drag_area == 0.0


def test_isa_density_at_altitude_in_slug_per_cubic_foot():
    # ICAO standard atmosphere: 1.225 kg/m^3 at sea level, 1.1117 kg/m^3 at 1000 m.
    sea_level = problem_from_dict(variant(deployment={"altitude": 0.0})).density()
    assert sea_level * SLUG_PER_CUBIC_FOOT == pytest.approx(1.225, rel=1e-6)
    assert sea_level == pytest.approx(0.0023769, rel=1e-4)
    si = variant(
        units="SI",
        load={"weight": None, "mass": 1000.0},
        deployment={"altitude": 1000.0},
    )
    assert problem_from_dict(si).density() == pytest.approx(1.1117, rel=1e-4)


def test_si_problem_takes_masses():
    data = variant(
        units="SI",
        parachute={"diameter": 19.5, "mass": 50.0},
        load={"weight": None, "mass": 1000.0},
        deployment={"velocity": 62.5, "altitude": None, "density": 1.2},
    )
    params = problem_from_dict(data).parameters()
    assert (params.load_mass, params.parachute_mass, params.gravity) == (1000.0, 50.0, 9.80665)


def test_explicit_polynomial_overrides_the_combination():
    problem = problem_from_dict(variant(inflation={"combination": 11, "area": [0.01, 0.41]}))
    area, inflow = problem.inflation.polynomials()
    assert area == (0.01, 0.41)
    assert inflow[0] == 5.2738316591


@pytest.mark.parametrize(
    "data, words",
    [
        (variant(parachute={"diamter": 64.0}), "unknown key parachute.diamter"),
        (variant(colour="red"), "unknown key 'colour'"),
        (variant(parachute={"diameter": None}), "missing key parachute.diameter"),
        (variant(load={"weight": None}), "missing key load.weight"),
        (variant(deployment={"velocity": None}), "missing key deployment.velocity"),
        ({k: v for k, v in G12D.items() if k != "inflation"}, "missing section [inflation]"),
        (variant(parachute={"diameter": "64 ft"}), "parachute.diameter must be a number"),
        (variant(parachute={"diameter": True}), "parachute.diameter must be a number"),
        (variant(load="heavy"), "load must be a table"),
        (
            variant(inflation={"combination": None, "area": 0.4, "inflow": [1.0]}),
            "inflation.area must be a list",
        ),
        (variant(parachute={"diameter": math.inf}), "parachute.diameter must be finite"),
        (variant(deployment={"velocity": math.nan}), "deployment.velocity must be finite"),
        (variant(parachute={"diameter": 0.0}), "parachute.diameter must be greater than 0"),
        (variant(parachute={"diameter": -64.0}), "parachute.diameter must be greater than 0"),
        (variant(load={"weight": -1.0}), "load.weight must be greater than 0"),
        (variant(deployment={"velocity": 0.0}), "deployment.velocity must be greater than 0"),
        (variant(deployment={"altitude": None, "density": 0.0}), "deployment.density must be greater than 0"),
        (variant(deployment={"density": 0.002}), "exactly one of altitude and density"),
        (variant(deployment={"altitude": None}), "exactly one of altitude and density"),
        (variant(deployment={"altitude": 1e6}), "deployment.altitude is outside the standard atmosphere"),
        (variant(deployment={"angle": 200.0}), "deployment.angle must be at most 180"),
        (variant(parachute={"weight": -5.0}), "parachute.weight must be at least 0"),
        (variant(units="metric"), "units must be 'imperial' or 'SI'"),
        (variant(units="SI"), "load.weight: weights are given in imperial problems, and this one is SI"),
        (variant(load={"mass": 1000.0}), "load.mass: masses are given in SI problems"),
        (variant(inflation={"combination": 2}), "inflation.combination must be one of [1, 4, 5, 6, 11]"),
        (variant(inflation={"combination": None, "area": [0.01, 0.41]}), "both area and inflow"),
        (variant(inflation={"area": [0.3, -0.5]}), "inflation.area: a(T) = S_p/S_o must be positive"),
        (variant(inflation={"inflow": [-1.0]}), "inflation.inflow: the inflow integral of Eq 27"),
        (variant(inflation={"area": [0.5]}), "a(T_0) must be below model.steady_area_ratio"),
        (variant(parachute={"line_length": 10.0}), "parachute.line_length: the canopy shape of Eqs 17-18"),
        (variant(model={"drag_coefficient": 0.0}), "model.drag_coefficient must be greater than 0"),
        (variant(model={"steady_area_ratio": 1.5}), "model.steady_area_ratio must be at most 1"),
        (variant(model={"drag_only_until": 1.0}), "model.drag_only_until must be less than 1"),
        (variant(model={"initial_drag_fraction": -0.01}), "model.initial_drag_fraction must be at least 0"),
        (variant(measured={"max_force": -1.0}), "measured.max_force must be greater than 0"),
        (variant(name=7), "name must be a string"),
        (variant(units=["SI"]), "units must be 'imperial' or 'SI'"),  # once a TypeError
        (variant(inflation={"combination": [11]}), "inflation.combination must be one of"),
        (variant(deployment={"velocity": 10**400}), "deployment.velocity must be finite"),  # TOML's big int
    ],
)
def test_bad_input_is_refused_naming_the_key(data, words):
    assert words in refused(data)


def test_unreadable_and_malformed_files_name_the_file(tmp_path):
    with pytest.raises(ProblemError, match="cannot read the problem file"):
        load_problem(tmp_path / "absent.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[parachute\ndiameter = 64")
    with pytest.raises(ProblemError, match="broken.toml: not valid TOML"):
        load_problem(broken)
    wrong = tmp_path / "wrong.toml"
    wrong.write_text('[parachute]\ndiameter = "big"\n')
    with pytest.raises(ProblemError, match="wrong.toml: "):
        load_problem(wrong)


def test_a_parameter_vector_is_made_once_and_handed_out_as_a_copy():
    params = problem_from_dict(G12D).parameters()
    n = params.n_coefficients()
    vector = params.vector()
    vector[:] = -1.0  # the caller's own copy
    assert params.vector()[0] == params.load_mass and params.vector(n)[0] == params.load_mass
    longer = params.vector(n + 2)
    assert len(longer) == len(params.vector()) + 4 and list(longer[-2:]) == [0.0, 0.0]
    assert len(params.vector()) == len(vector)
