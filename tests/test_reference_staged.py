"""Self-tests of the reference solver's reefed stages (``reference_staged``), not of the package.

Each test checks the reference against something computed here from docs/explanation/model.md
("Reefed stages", "A tethered canopy") with its own few lines of geometry: the continuity
equation of every stage re-integrated by quad, the hold's closed form with gravity off, the
tethered fill times in closed form, the heavy-load limit, and the skirt's kink.  The case is
G-11A-like (100 ft, 4550 lb, 184 ft/s) with one reefing line.
"""

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from tests.reference_solver import _Model, _Stage, reference_solve, reference_staged

G = 32.174
# Combination 11, the report's Table III (ascending powers of T).
AREA_11 = [0.0, 0.2971001416, -6.5123855649, 73.2524253316, -377.1619626323, 1048.4266537647,
           -1682.6596027555, 1561.9500310581, -778.5894164219, 161.4535189751]  # fmt: skip
INFLOW_11 = [5.2738316591, -68.0062803176, 398.9198845511, -789.1636783155, -3727.8438477437,
             27891.6563064437, -78666.2022355702, 121237.1222637268, -107103.9511908507,
             50971.3938078692, -10148.8700778727]  # fmt: skip
SIMPLE = dict(area=[0.0, 0.0, 0.42], inflow=[0.5])
COMBINATION_11 = dict(area=AREA_11, inflow=INFLOW_11)


def g11a(**changes) -> dict:
    case = dict(
        load_mass=4550.0 / G,
        suspension_mass=0.0,
        parachute_mass=0.0,
        load_drag_area=0.0,
        diameter=100.0,
        line_length=100.0,
        density=0.002,
        velocity=184.0,
        angle=math.pi / 2,
        gravity=G,
        drag_coefficient=1.786,
        steady_area_ratio=0.42,
        initial_drag_fraction=0.01,
        drag_only_until=0.15,
        **SIMPLE,
    )
    case.update(changes)
    return case


def line(cutter_time=3.0, **changes) -> dict:
    return dict(dict(line_length=50.0, area_ratio=0.10, cutter_time=cutter_time), **changes)


# This file's own reading of the geometry (Eqs 17, 18 and the skirt's frustum) and stage functions.


def poly(coeffs, x):
    return sum(c * x**n for n, c in enumerate(coeffs))


def eq18(case, D_p):
    L_s, D_o = case["line_length"], case["diameter"]
    return L_s * D_p / (L_s + D_o / 2 - 0.665 * D_p)


def skirt_volume(case, D_p, d_s):
    h = math.sqrt((case["diameter"] / 2 - 0.665 * D_p) ** 2 - (D_p - d_s) ** 2 / 4)
    return math.pi / 12 * (0.661 * D_p**3 + h * (D_p**2 + D_p * d_s + d_s**2))


def stage_functions(case, k_lo, k_hi, first):
    """The package's default a_i(T), b_i(T), evaluated directly (no polynomial composition)."""
    a, b, T_0 = case["area"], case["inflow"], case["drag_only_until"]
    if first:
        return (lambda T: k_hi / poly(a, 1.0) * poly(a, T)), (lambda T: poly(b, T))
    a_T0, a_1 = poly(a, T_0), poly(a, 1.0)

    def tau(T):
        return T_0 + (1 - T_0) * T

    return (
        (lambda T: k_lo + (k_hi - k_lo) * (poly(a, tau(T)) - a_T0) / (a_1 - a_T0)),
        (lambda T: poly(b, tau(T))),
    )


def stage_continuity(case, lines, velocity):
    """Per inflation stage: (T_begin, Delta V, integral of (pi d_s^2/4) b v dT, kink T or None).

    ``velocity(i, T)`` is v in stage i at its dimensionless time T.
    """
    D_o, k, T_0 = case["diameter"], case["steady_area_ratio"], case["drag_only_until"]
    ratios = [ln["area_ratio"] for ln in lines]
    out = []
    for i in range(len(lines) + 1):
        last = i == len(lines)
        k_hi = k if last else ratios[i]
        area, inflow = stage_functions(case, ratios[i - 1] if i else None, k_hi, i == 0)
        d_r = math.inf if last else lines[i]["line_length"] / math.pi

        def d_s(T):
            return min(eq18(case, D_o * math.sqrt(area(T))), d_r)

        def volume(ratio):
            D_p = D_o * math.sqrt(ratio)
            return skirt_volume(case, D_p, min(eq18(case, D_p), d_r))

        T_begin = T_0 if i == 0 else 0.0
        start = area(T_0) if i == 0 else ratios[i - 1]
        kinks = []
        if not last:  # Eq 18's d rises through d_r once: bracket it on a grid, solve by brentq
            grid = np.linspace(T_begin, 1, 1001)
            j = next(j for j, T in enumerate(grid) if eq18(case, D_o * math.sqrt(area(T))) >= d_r)
            kinks = [
                brentq(lambda T: eq18(case, D_o * math.sqrt(area(T))) - d_r, grid[j - 1], grid[j], xtol=1e-15)
            ]
        flux, _ = quad(
            lambda T: math.pi / 4 * d_s(T) ** 2 * inflow(T) * velocity(i, T),
            T_begin,
            1.0,
            points=kinks or None,
            epsabs=0.0,
            epsrel=1e-12,
            limit=400,
        )
        out.append((T_begin, volume(k_hi) - volume(start), flux, kinks[0] if kinks else None))
    return out


@pytest.fixture(scope="module")
def simple():
    case, lines = g11a(), [line()]
    return case, lines, reference_staged(case, lines)


@pytest.fixture(scope="module")
def combination_11():
    case, lines = g11a(**COMBINATION_11), [line(cutter_time=5.0)]
    return case, lines, reference_staged(case, lines)


@pytest.fixture(scope="module")
def two_lines():
    case, lines = g11a(), [line(), dict(line_length=100.0, area_ratio=0.25, cutter_time=4.0)]
    return case, lines, reference_staged(case, lines)


def inflation_stages(result):
    return [stage for stage in result["stages"] if stage["kind"] == "inflation"]


def test_frustum_volume_with_eq18_skirt_is_eq17():
    model = _Model(g11a())
    stage = _Stage(model, model.area, model.inflow)
    for ratio in (0.01, 0.1, 0.3, 0.42):
        D_p = 100.0 * math.sqrt(ratio)
        assert stage.frustum_volume(D_p, model.inlet_diameter(D_p)) == pytest.approx(
            model.volume(D_p), rel=1e-13
        )


@pytest.mark.parametrize("fixture", ["simple", "combination_11", "two_lines"])
def test_each_stage_satisfies_its_continuity_equation(fixture, request):
    case, lines, result = request.getfixturevalue(fixture)
    stages = inflation_stages(result)
    assert [stage["kind"] for stage in result["stages"]] == ["inflation", "hold"] * len(lines) + ["inflation"]
    for ln, hold, after in zip(lines, result["stages"][1::2], result["stages"][2::2]):
        assert hold["end"] == after["start"] == ln["cutter_time"]
        v_hold, v_after = (result["velocity"](t) for t in (np.nextafter(hold["end"], 0.0), hold["end"]))
        assert v_hold == pytest.approx(v_after, rel=1e-12)  # v continuous at the cut

    def velocity(i, T):
        return result["velocity"](stages[i]["start"] + stages[i]["filling_time"] * T)

    expected = stage_continuity(case, lines, velocity)
    for stage, (_, delta_V, flux, _) in zip(stages, expected):
        assert stage["filling_time"] * flux == pytest.approx(delta_V, rel=1e-10)
    kinks = [
        stage["start"] + stage["filling_time"] * T_kink for stage, (*_, T_kink) in zip(stages, expected[:-1])
    ]
    np.testing.assert_allclose(result["reefed_kinks"], kinks, rtol=1e-11)
    assert result["final_velocity"] == pytest.approx(result["velocity"](stages[-1]["end"]), rel=1e-12)


@pytest.mark.parametrize("fixture", ["simple", "combination_11"])
def test_kink_is_where_eq18_meets_the_line(fixture, request):
    case, lines, result = request.getfixturevalue(fixture)
    first = result["stages"][0]
    (t_kink,) = result["reefed_kinks"]
    T_kink = t_kink / first["filling_time"]
    assert case["drag_only_until"] < T_kink < 1.0
    area, _ = stage_functions(case, None, lines[0]["area_ratio"], first=True)
    assert eq18(case, 100.0 * math.sqrt(area(T_kink))) == pytest.approx(
        lines[0]["line_length"] / math.pi, rel=1e-12
    )


@pytest.mark.parametrize("fixture", ["simple", "combination_11"])
def test_stage_maxima_bound_the_sampled_force(fixture, request):
    _, _, result = request.getfixturevalue(fixture)
    for stage in result["stages"]:
        t = np.linspace(stage["start"], stage["end"], 2001)[1:-1]
        assert np.max(result["force"](t)) <= stage["max_force"] * (1 + 1e-12)
        assert stage["start"] <= stage["time_of_max_force"] <= stage["end"]
    best = max(stage["max_force"] for stage in result["stages"])
    assert result["max_force"] == best
    assert result["stages"][result["stage_of_max_force"]]["max_force"] == best


def test_hold_follows_the_closed_form_without_gravity():
    case, lines = g11a(gravity=0.0), [line(cutter_time=4.0)]
    result = reference_staged(case, lines)
    hold = result["stages"][1]
    rho, k_r, D_o = case["density"], lines[0]["area_ratio"], case["diameter"]
    V_max = skirt_volume(case, D_o * math.sqrt(0.42), eq18(case, D_o * math.sqrt(0.42)))
    m_i = rho * V_max * (k_r / 0.42) ** 1.5
    m_T = case["load_mass"] + m_i * (1 + 0.375 * k_r / 0.42)
    cds = case["drag_coefficient"] * math.pi * D_o**2 / 4 * k_r
    t0, v0 = hold["start"], result["velocity"](hold["start"])
    t = np.linspace(t0, hold["end"], 7)[1:]
    v = v0 / (1 + rho * v0 * cds * (t - t0) / (2 * m_T))
    np.testing.assert_allclose(result["velocity"](t), v, rtol=1e-10)
    np.testing.assert_allclose(
        result["force"](t[:-1]), case["load_mass"] * rho * v[:-1] ** 2 * cds / (2 * m_T), rtol=1e-10
    )
    assert hold["max_force"] == pytest.approx(case["load_mass"] * rho * v0**2 * cds / (2 * m_T), rel=1e-10)


@pytest.mark.parametrize("functions", [SIMPLE, COMBINATION_11], ids=["simple", "combination_11"])
def test_tethered_fill_times_are_the_closed_form(functions):
    case, lines = g11a(tethered=True, **functions), [line(cutter_time=3.0)]
    result = reference_staged(case, lines)
    expected = stage_continuity(case, lines, lambda i, T: case["velocity"])
    for stage, (_, delta_V, flux, _) in zip(inflation_stages(result), expected):
        assert stage["filling_time"] == pytest.approx(delta_V / flux, rel=1e-10)
    hold = result["stages"][1]
    drag = 0.5 * case["density"] * 184.0**2 * case["drag_coefficient"] * math.pi * 100.0**2 / 4 * 0.10
    assert hold["max_force"] == pytest.approx(drag, rel=1e-13)
    assert result["final_velocity"] == case["velocity"]


def test_heavy_load_tends_to_the_tethered_canopy():
    heavy = g11a(load_mass=1e10, gravity=0.0)
    free = reference_staged(heavy, [line()])
    tethered = reference_staged(dict(heavy, tethered=True), [line()])
    for a, b in zip(free["stages"], tethered["stages"]):
        assert a["end"] == pytest.approx(b["end"], rel=1e-6)
        assert a["max_force"] == pytest.approx(b["max_force"], rel=1e-6)
    assert free["stage_of_max_force"] == tethered["stage_of_max_force"] == 2


def test_explicit_polynomials_equal_to_the_defaults_change_nothing(simple):
    case, lines, default = simple
    k_r, k, T_0 = 0.10, 0.42, 0.15
    # a(tau) for a(T) = 0.42 T^2, rescaled from k_r to k, expanded in powers of T.
    scale = (k - k_r) / (1 - T_0**2)
    final = [k_r, scale * 2 * T_0 * (1 - T_0), scale * (1 - T_0) ** 2]
    explicit = reference_staged(
        dict(case, final_area=final, final_inflow=[0.5]), [dict(lines[0], area=[0.0, 0.0, k_r], inflow=[0.5])]
    )
    for a, b in zip(explicit["stages"], default["stages"]):
        for key in ("end", "max_force", "time_of_max_force"):
            assert a[key] == pytest.approx(b[key], rel=1e-11)


def test_a_hold_of_zero_length_is_an_instant(simple):
    case, lines, default = simple
    t_f1 = default["stages"][0]["end"]
    result = reference_staged(case, [dict(lines[0], cutter_time=t_f1)])
    hold, after = result["stages"][1:]
    assert hold["start"] == hold["end"] == hold["time_of_max_force"] == after["start"] == t_f1
    # The default hold's largest force is at its start, the same state as this instant's.
    assert default["stages"][1]["time_of_max_force"] == t_f1
    assert hold["max_force"] == pytest.approx(default["stages"][1]["max_force"], rel=1e-12)
    right = result["force"](t_f1)  # the later stage's value: the disreef's mass-rate term is on
    assert right == pytest.approx(result["force"](t_f1 * (1 + 1e-12)), rel=1e-9)
    assert right > hold["max_force"]


def test_without_lines_it_is_reference_solve():
    case = g11a()
    staged, plain = reference_staged(case, []), reference_solve(case)
    (stage,) = staged["stages"]
    assert stage["filling_time"] == pytest.approx(plain["filling_time"], rel=1e-13)
    assert staged["max_force"] == pytest.approx(plain["max_force"], rel=1e-13)
    assert staged["time_of_max_force"] == pytest.approx(plain["time_of_max_force"], rel=1e-13)
    assert staged["final_velocity"] == pytest.approx(plain["final_velocity"], rel=1e-13)


@pytest.mark.parametrize(
    "changes, message",
    [
        (dict(cutter_time=1.0), "cutters fire"),
        (dict(line_length=30.0 * math.pi), "never taut"),
        (dict(area_ratio=0.40, line_length=30.0 * math.pi), "imaginary h"),
    ],
    ids=["early cutters", "slack line", "imaginary h"],
)
def test_bad_input(changes, message):
    with pytest.raises(ValueError, match=message):
        reference_staged(g11a(), [line(**changes)])
