"""Design: the optimum against brute-force searches on the independent solvers (a grid, then a
bounded scalar search), the design's solve against the reference, each active bound's price
against a finite difference of the optimum, and the refusals."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.optimize import brentq, minimize_scalar

import casadi_shock as cs
from casadi_shock.analysis.design import optimise
from casadi_shock.cli import main
from casadi_shock.errors import ProblemError, SolverError
from casadi_shock.problem.atmosphere import isa_density
from casadi_shock.problem.units import metres
from tests.conftest import PROBLEMS, assert_stages_agree, reefed_reference, reference_case
from tests.reference_solver import reference_solve

REEFED = PROBLEMS / "g11a-100ft-4550lb-184fps-reefed.toml"
G12D = PROBLEMS / "g12d-64ft-205fps.toml"


@pytest.fixture(scope="module")
def reefed():
    """The G-11A's reefed example with its cutters at 9 s: every reefed fill of the bounds below
    ends before they fire."""
    return cs.load_problem(REEFED).with_values({"reefing.1.cutter_time": 9.0})


def brute_minimum(f, low: float, high: float, points: int = 9) -> tuple[float, float]:
    """The least of f on [low, high]: a grid, then a bounded scalar search between the best grid
    point's neighbours."""
    grid = np.linspace(low, high, points)
    values = [f(x) for x in grid]
    best = int(np.argmin(values))
    lo, hi = grid[max(best - 1, 0)], grid[min(best + 1, points - 1)]
    found = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-9 * (high - low)})
    return (float(found.x), float(found.fun)) if found.fun < values[best] else (grid[best], values[best])


def assert_design_is_the_references(design, reference: dict) -> None:
    """The design's solve agrees with the staged reference's, stage by stage, to 1e-6 (an
    equalised design's two peaks tie: which is the opening's is not compared)."""
    tie = {**reference, "stage_of_max_force": design.solution.stage_of_max_force}
    assert_stages_agree(design.solution, tie, rel=1e-6)


def reference_force(problem: cs.Problem) -> float:
    return reference_solve(reference_case(problem.parameters()))["max_force"]


def reference_descent(problem: cs.Problem) -> float:
    """The steady descent speed, from the problem's inputs: weight against the drag of the open
    canopy as full inflation leaves it, a(1) S_o, and the load's, at the deployment's density
    (ft, slug, lbf)."""
    density = isa_density(metres(problem.deployment.altitude, "imperial")) / 515.378818
    area = math.pi * problem.parachute.diameter**2 / 4 * sum(problem.inflation.polynomials()[0])
    drag = problem.model.drag_coefficient * area + problem.load.drag_area
    weight = problem.load.weight + problem.parachute.weight + problem.parachute.suspension_weight
    return math.sqrt(2 * weight / (density * drag))


@pytest.mark.slow
def test_equalised_stage_peaks_are_the_brute_force_minimum(reefed):
    """The reefed area ratio that minimises the opening's largest force: the reefed and disreef
    stages' peaks equal, as good as the search on the staged reference, which agrees with the
    design's solve."""
    key = "reefing.1.area_ratio"
    design = optimise(reefed, {key: (0.07, 0.2)}, minimise="max_force")
    _, best = brute_minimum(lambda k: reefed_reference(reefed.with_values({key: k}))["max_force"], 0.07, 0.2)
    assert design.objective[2] <= best * (1 + 1e-7)
    assert design.objective[2] == design.solution.max_force
    assert_design_is_the_references(design, reefed_reference(reefed.with_values(design.values)))
    peaks = [stage.max_force for stage in design.solution.stages if stage.kind == "inflation"]
    assert peaks[0] == pytest.approx(peaks[-1], rel=1e-6)
    assert design.objective[2] < design.start.max_force


@pytest.mark.slow
def test_a_design_on_its_bound_and_the_bounds_price(reefed):
    """Two reefing inputs: the line length ends on its low bound, as the search on the staged
    reference finds, and its price is the finite difference of the optimum in that bound."""
    choose = {"reefing.1.line_length": (45.0, 70.0), "reefing.1.area_ratio": (0.07, 0.2)}
    design = optimise(reefed, choose, minimise="max_force")
    assert design.values["reefing.1.line_length"] == pytest.approx(45.0, abs=1e-6)

    def best_at(length: float) -> float:
        def force(k: float) -> float:
            return reefed_reference(
                reefed.with_values({"reefing.1.line_length": length, "reefing.1.area_ratio": k})
            )["max_force"]

        return brute_minimum(force, 0.07, 0.2)[1]

    assert design.objective[2] <= best_at(45.0) * (1 + 1e-7)
    assert best_at(45.0) < best_at(50.0)
    assert_design_is_the_references(design, reefed_reference(reefed.with_values(design.values)))
    step = 0.05
    optima = [
        optimise(
            reefed, {**choose, "reefing.1.line_length": (45.0 + h, 70.0)}, minimise="max_force"
        ).objective[2]
        for h in (-step, step)
    ]
    price = design.multipliers["reefing.1.line_length.low"]
    assert price.unit == "lbf/ft"
    assert price.value == pytest.approx((optima[1] - optima[0]) / (2 * step), rel=2e-3)


@pytest.mark.slow
def test_the_smallest_canopy_that_meets_a_descent_rate():
    """An unreefed sizing: the least diameter whose steady descent meets a limit, with the peak
    force bounded too, against a bounded search on the reference's descent speed and F_max; the
    limit's price is dD/d(limit) by finite differences."""
    problem = cs.load_problem(G12D)
    limit = 25.0
    force_limit = 1.05 * reference_force(problem)
    subject_to = {"descent_speed": (None, limit), "max_force": (None, force_limit)}
    design = optimise(
        problem, {"parachute.diameter": (40.0, 90.0)}, minimise="parachute.diameter", subject_to=subject_to
    )

    def descent(D):
        return reference_descent(problem.with_values({"parachute.diameter": D})) - limit

    smallest = brentq(descent, 40.0, 90.0, xtol=1e-12)
    assert reference_force(problem.with_values({"parachute.diameter": smallest})) <= force_limit
    assert design.values["parachute.diameter"] == pytest.approx(smallest, rel=1e-6)
    assert design.solution.descent_speed == pytest.approx(limit, rel=1e-6)
    reference = reference_solve(reference_case(problem.with_values(design.values).parameters()))
    assert design.solution.max_force == pytest.approx(reference["max_force"], rel=1e-6)
    assert design.solution.filling_time == pytest.approx(reference["filling_time"], rel=1e-6)
    h = 0.01
    optima = [
        optimise(
            problem,
            {"parachute.diameter": (40.0, 90.0)},
            minimise="parachute.diameter",
            subject_to={**subject_to, "descent_speed": (None, limit + d)},
        ).objective[2]
        for d in (-h, h)
    ]
    price = design.multipliers["descent_speed.high"]
    assert price.value == pytest.approx((optima[1] - optima[0]) / (2 * h), rel=1e-4)
    assert price.unit == "ft/(ft/s)"


@pytest.mark.slow
def test_the_fastest_deployment_the_risers_take():
    """The highest snatch speed whose F_max meets a limit: the epigraph of the force over every
    collocation point and the maximum between them, against a root search on the reference, and
    the limit's price against finite differences."""
    problem = cs.load_problem(G12D)
    limit = reference_force(problem.with_values({"deployment.velocity": 220.0}))
    choose = {"deployment.velocity": (150.0, 260.0)}
    design = optimise(
        problem, choose, maximise="deployment.velocity", subject_to={"max_force": (None, limit)}
    )

    def excess(v):
        return reference_force(problem.with_values({"deployment.velocity": v})) - limit

    fastest = brentq(excess, 150.0, 260.0, xtol=1e-12)
    assert design.values["deployment.velocity"] == pytest.approx(fastest, rel=1e-6)
    assert design.solution.max_force == pytest.approx(limit, rel=1e-6)
    h = 2.0
    optima = [
        optimise(
            problem, choose, maximise="deployment.velocity", subject_to={"max_force": (None, limit + d)}
        ).objective[2]
        for d in (-h, h)
    ]
    price = design.multipliers["max_force.high"]
    assert price.value == pytest.approx((optima[1] - optima[0]) / (2 * h), rel=1e-4)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (
            dict(choose={"parachute.diametr": (40.0, 90.0)}, minimise="max_force"),
            "unknown input 'parachute.diametr'; did you mean parachute.diameter",
        ),
        (
            dict(choose={"parachute.diameter": (90.0, 40.0)}, minimise="max_force"),
            "bounds must be two numbers, low < high",
        ),
        (
            dict(choose={"parachute.diameter": (40.0, 40.0)}, minimise="max_force"),
            "bounds must be two numbers, low < high",
        ),
        (dict(choose={}, minimise="max_force"), "choose at least one input"),
        (
            dict(choose={"parachute.diameter": (40.0, 90.0)}, minimise="max_forc"),
            "unknown result 'max_forc'; did you mean max_force",
        ),
        (dict(choose={"parachute.diameter": (40.0, 90.0)}), "give one result to minimise or to maximise"),
        (
            dict(choose={"parachute.diameter": (40.0, 90.0)}, maximise="max_force"),
            "can be minimised or bounded above, not maximised",
        ),
        (
            dict(
                choose={"parachute.diameter": (40.0, 90.0)},
                minimise="filling_time",
                subject_to={"max_force": (1.0, None)},
            ),
            "takes an upper bound only",
        ),
        (
            dict(
                choose={"parachute.diameter": (40.0, 90.0)},
                minimise="filling_time",
                subject_to={"descent_speed": (30.0, 20.0)},
            ),
            "limits are inverted",
        ),
        (
            dict(choose={"parachute.diameter": (-5.0, 90.0)}, minimise="max_force"),
            "parachute.diameter's bound -5 makes no valid case",
        ),
    ],
)
def test_bad_designs_are_one_clear_line(call, message):
    with pytest.raises(ProblemError) as caught:
        optimise(cs.load_problem(G12D), **call)
    text = str(caught.value)
    assert message in text and "\n" not in text


def test_a_reefed_bound_that_makes_no_valid_case(reefed):
    with pytest.raises(
        ProblemError, match="reefing.1.line_length's bound 95 makes no valid case.*never taut"
    ):
        optimise(reefed, {"reefing.1.line_length": (45.0, 95.0)}, minimise="max_force")


def test_a_limit_no_choice_meets_says_the_closest_reached():
    problem = cs.load_problem(G12D)
    with pytest.raises(SolverError) as caught:
        optimise(
            problem,
            {"parachute.diameter": (40.0, 90.0)},
            minimise="max_force",
            subject_to={"descent_speed": (None, 5.0)},
        )
    text = str(caught.value)
    assert "no choice within the bounds meets descent_speed <= 5 ft/s: the closest reached is" in text
    closest = float(text.rsplit("is ", 1)[1].split()[0])
    assert closest == pytest.approx(
        reference_descent(problem.with_values({"parachute.diameter": 90.0})), rel=1e-4
    )


def test_optimise_from_the_command_line(tmp_path, capsys):
    """The command's design, as JSON with units, written as a problem file that solve reproduces."""
    written = tmp_path / "sized.toml"
    argv = ["optimise", str(G12D), "--choose", "parachute.diameter=40:90", "--minimise", "parachute.diameter"]
    argv += ["--subject-to", "descent_speed=:25", "--json", "--write-problem", str(written)]
    assert main(argv) == 0
    document = json.loads(capsys.readouterr().out)
    diameter = document["values"]["parachute.diameter"]
    assert diameter["unit"] == "ft"
    assert document["multipliers"]["descent_speed.high"]["unit"] == "ft/(ft/s)"
    assert cs.solve(written).descent_speed == pytest.approx(25.0, rel=1e-6)
    assert cs.load_problem(written).parachute.diameter == diameter["value"]
    assert (
        main(["optimise", str(G12D), "--choose", "parachute.diameter=40-90", "--minimise", "max_force"]) == 2
    )
    assert "write KEY=LOW:HIGH" in capsys.readouterr().err


@pytest.mark.slow
def test_a_stages_peak_bounded_while_another_stages_is_minimised(reefed):
    """Stage results by their sensitivities names: the disreef peak minimised with the reefed
    stage's bounded, which ends on that bound, where a root search on the staged reference puts
    it."""
    key = "reefing.1.area_ratio"
    limit = 9500.0
    design = optimise(
        reefed,
        {key: (0.07, 0.2)},
        minimise="disreef.max_force",
        subject_to={"reefed_1.max_force": (None, limit)},
    )

    def excess(k):
        return reefed_reference(reefed.with_values({key: k}))["stages"][0]["max_force"] - limit

    assert design.values[key] == pytest.approx(brentq(excess, 0.07, 0.2, xtol=1e-12), rel=1e-6)
    assert design.solution.stages[0].max_force == pytest.approx(limit, rel=1e-6)
    assert design.objective[2] == design.solution.stages[-1].max_force
    assert design.multipliers["reefed_1.max_force.high"].unit == "1"


def test_the_opening_time_minimised_ends_on_a_bound():
    """filling_time minimised over the diameter: the smallest canopy fills soonest, and the design's
    t_f is the reference's there."""
    problem = cs.load_problem(G12D)
    design = optimise(problem, {"parachute.diameter": (60.0, 70.0)}, minimise="filling_time")
    assert design.values["parachute.diameter"] == pytest.approx(60.0, abs=1e-6)
    reference = reference_solve(reference_case(problem.with_values(design.values).parameters()))
    assert design.objective[2] == pytest.approx(reference["filling_time"], rel=1e-6)
    assert design.objective[3] == "s"
    assert design.multipliers["parachute.diameter.low"].unit == "s/ft"


def test_the_latest_peak_and_its_price():
    """time_of_max_force maximised over the diameter: on its high bound, the reference's time of
    F_max there, its price the reference's derivative of that time by the diameter."""
    problem = cs.load_problem(G12D)
    design = optimise(problem, {"parachute.diameter": (55.0, 75.0)}, maximise="time_of_max_force")
    assert design.values["parachute.diameter"] == pytest.approx(75.0, abs=1e-6)

    def peak_time(D):
        case = problem.with_values({"parachute.diameter": D})
        return reference_solve(reference_case(case.parameters()))["time_of_max_force"]

    assert design.objective[2] == pytest.approx(peak_time(75.0), rel=1e-6)
    h = 0.01
    price = design.multipliers["parachute.diameter.high"]
    assert price.value == pytest.approx((peak_time(75.0 + h) - peak_time(75.0 - h)) / (2 * h), rel=1e-4)
    assert price.unit == "s/ft"


def test_the_slowest_end_of_the_opening_within_a_peak_limit():
    """final_velocity minimised over the snatch speed with F_max bounded: the slowest snatch, the
    reference's v(1) there; the force limit inactive, so no price for it."""
    problem = cs.load_problem(G12D)
    subject_to = {"max_force": (None, 1.2 * reference_force(problem))}
    design = optimise(
        problem, {"deployment.velocity": (180.0, 230.0)}, minimise="final_velocity", subject_to=subject_to
    )
    assert design.values["deployment.velocity"] == pytest.approx(180.0, abs=1e-6)
    reference = reference_solve(reference_case(problem.with_values(design.values).parameters()))
    assert design.objective[2] == pytest.approx(reference["final_velocity"], rel=1e-6)
    assert set(design.multipliers) == {"deployment.velocity.low"}
