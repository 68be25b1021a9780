"""Sweeps and Monte Carlo: the fast batch path against single solves, failures kept, statistics."""

from __future__ import annotations

import dataclasses
import json
import math
import socket
import statistics

import numpy as np
import pytest

import casadi_shock as cs
from casadi_shock.cli import main
from casadi_shock.physics.stages import Structure
from casadi_shock.solver import batch
from casadi_shock.studies import Distribution, monte_carlo, neighbourly_order, sweep
from casadi_shock.studies import runner as studies
from casadi_shock.studies.table import PERCENTILES, MonteCarlo, Table
from tests.conftest import G12D_205 as G12D
from tests.conftest import PROBLEMS, SI_PROBLEM, batched

RESULTS = ("filling_time", "max_force", "time_of_max_force", "final_velocity", "opening_shock_factor")


@pytest.fixture(scope="module")
def g12d(g12d_problem):
    """The G-12D at 205 ft/s: conftest's ``g12d_problem``, by this module's name for it."""
    return g12d_problem


@pytest.fixture(scope="module")
def grid(g12d):
    return sweep(g12d, {"deployment.velocity": [150.0, 180.0, 205.0, 240.0], "load.weight": [2000.0, 2400.0]})


def test_sweep_is_a_full_grid_with_the_results_of_single_solves(g12d, grid):
    assert len(grid) == 8
    assert list(grid.inputs["deployment.velocity"]) == [
        150.0,
        150.0,
        180.0,
        180.0,
        205.0,
        205.0,
        240.0,
        240.0,
    ]
    for i in range(len(grid)):
        case = g12d.with_values({k: float(v[i]) for k, v in grid.inputs.items()})
        single = cs.solve(case)
        for name in RESULTS:
            assert grid.results[name][i] == pytest.approx(getattr(single, name), rel=1e-7), name
    assert set(grid.status) == {"ok"}
    assert set(grid.solved_by) == {"Newton"} and set(grid.verified_by) == {"DOP853"}


@pytest.mark.parametrize("name", ["g12d-64ft-205fps", "g11a-100ft-5410lb-156fps"])
def test_peaks_follow_the_single_solves_across_near_ties(name):
    """Over these speeds the G-12D's force has two maxima of nearly equal height (the maximiser
    jumps near 175 ft/s), and one G-11A maximum lies at an interval's end, so its refinement goes
    on in the next interval: the batch's vectorised peak search must give what
    :func:`locate_peak` gives case by case."""
    problem = cs.load_problem(PROBLEMS / f"{name}.toml")
    speed = problem.deployment.velocity
    velocities = np.linspace(0.6 * speed, 1.3 * speed, 40)
    table = sweep(problem, {"deployment.velocity": velocities})
    for i, v in enumerate(velocities):
        single = cs.solve(problem.with_value("deployment.velocity", float(v)))
        for result in ("max_force", "time_of_max_force"):
            assert table.results[result][i] == pytest.approx(getattr(single, result), rel=1e-7), (v, result)


def test_altitudes_of_a_batch_take_the_single_cases_densities(g12d):
    """A batch computes its ISA densities in one vectorised call; an altitude outside the
    atmosphere stays a bad input of its own."""
    altitudes = [-30000.0, 0.0, 1234.5, 20000.0]
    table = sweep(g12d, {"deployment.altitude": altitudes})
    assert list(table.status) == ["bad input", "ok", "ok", "ok"]
    assert "outside the standard atmosphere" in table.reason[0]
    for i, altitude in enumerate(altitudes[1:], start=1):
        single = cs.solve(g12d.with_value("deployment.altitude", altitude))
        assert table.results["max_force"][i] == pytest.approx(single.max_force, rel=1e-7)


def test_the_neighbourly_order_keeps_neighbours_together():
    rng = np.random.default_rng(3)
    values = {"a": rng.normal(size=1000), "b": rng.integers(0, 5, 1000).astype(float)}
    order = neighbourly_order(values)
    assert sorted(order) == list(range(1000))
    # chunks of consecutive cases in this order span a small part of the inputs' ranges
    spans = [np.ptp(values["a"][order[i : i + 100]]) for i in range(0, 1000, 100)]
    assert np.median(spans) < np.ptp(values["a"]) / 2
    # one input: the order is the sorted one
    single = {"a": rng.normal(size=500)}
    np.testing.assert_array_equal(neighbourly_order(single), np.argsort(single["a"], kind="stable"))


def test_cases_come_back_in_their_order_after_the_neighbourly_chunking(g12d):
    study = monte_carlo(
        g12d,
        {"deployment.velocity": "uniform(160, 250)", "load.weight": "uniform(1900, 2500)"},
        12,
        seed=5,
        options=batched(chunk=4),  # several chunks, each solved out of the table's order
    )
    table = study.table
    assert not np.array_equal(neighbourly_order(table.inputs), np.arange(12))
    for i in range(12):
        case = g12d.with_values({key: float(column[i]) for key, column in table.inputs.items()})
        assert table.results["max_force"][i] == pytest.approx(cs.solve(case).max_force, rel=1e-7)


@pytest.mark.parametrize("threads", [1, 2], ids=["chunks in turn", "chunks side by side"])
def test_a_progress_bar_counts_the_cases(g12d, capsys, monkeypatch, threads):
    monkeypatch.setattr(studies, "PROGRESS_DELAY", 0.0)  # a real batch shows it after a second
    options = batched(chunk=4, threads=threads)  # it counts chunks, or their results
    sweep(g12d, {"load.weight": np.linspace(2000.0, 2400.0, 10)}, progress=True, options=options)
    assert "10/10" in capsys.readouterr().err
    sweep(g12d, {"load.weight": np.linspace(2000.0, 2400.0, 10)}, progress=False, options=options)
    assert capsys.readouterr().err == ""


def test_the_ipopt_fallback_gives_the_same_results(g12d, grid):
    case = g12d.with_values({"deployment.velocity": 180.0, "load.weight": 2000.0})
    results = batch.solve_many([case], options=batched(accepted=0.0))  # no case passes the fast path
    assert results[0].fallback and results[0].solved_by == "IPOPT"
    assert results[0].max_force == pytest.approx(grid.results["max_force"][2], rel=1e-7)


def test_a_small_batch_is_solved_case_by_case_until_its_fast_path_is_built(g12d):
    options = batched(single_solves_below=3)  # the suite's session makes the default 0
    mesh = cs.Collocation(inflation_intervals=13)  # a fast path no other test builds
    n = g12d.parameters().n_coefficients()
    assert (Structure.unreefed(n), mesh) not in batch._BUILT
    cases = [g12d.with_value("deployment.velocity", v) for v in (190.0, 220.0)]
    single = batch.solve_many(cases, mesh, options=options)
    assert [r.solved_by for r in single] == ["IPOPT (single)"] * 2
    assert [r.max_force for r in single] == [cs.solve(case, mesh).max_force for case in cases]
    assert [r.solved_by for r in batch.solve_many(cases * 2, mesh, options=options)] == ["Newton"] * 4
    fast = batch.solve_many(cases, mesh)  # now built: small batches take it too
    assert [r.solved_by for r in fast] == ["Newton"] * 2
    for r, s in zip(fast, single):
        assert r.max_force == pytest.approx(s.max_force, rel=1e-7)
        assert r.filling_time == pytest.approx(s.filling_time, rel=1e-7)


def test_failed_cases_stay_in_the_table(g12d):
    table = sweep(g12d, {"load.weight": [2200.0, -1.0, 2300.0]})
    assert list(table.status) == ["ok", "bad input", "ok"]
    assert "load.weight must be greater than 0" in table.reason[1]
    assert math.isnan(table.results["max_force"][1])
    failing = sweep(g12d, {"deployment.velocity": [205.0]}, collocation=cs.Collocation(1, 1, 1))
    assert failing.status[0] == "solver failed" and failing.reason[0]
    assert failing.solved_by[0] == "" and table.solved_by[1] == ""


def test_table_outputs(grid, tmp_path):
    path = tmp_path / "sweep.csv"
    grid.write_csv(path)
    lines = path.read_text().splitlines()
    assert lines[0].split(",")[:3] == ["deployment.velocity [ft/s]", "load.weight [lbf]", "filling_time [s]"]
    assert len(lines) == 9
    frame = grid.to_pandas()
    assert frame.shape[0] == 8 and frame["max_force"].iloc[0] == grid.results["max_force"][0]
    rows = grid.rows()
    assert rows[0]["status"] == "ok" and rows[0]["deployment.velocity"] == 150.0


@pytest.mark.parametrize(
    "text, moments",
    [
        ("normal(205, 10)", (205.0, 10.0)),
        ("uniform(180, 230)", (205.0, 50 / math.sqrt(12))),
        ("lognormal(0.1, 0.2)", (math.exp(0.1 + 0.02), math.exp(0.12) * math.sqrt(math.expm1(0.04)))),
        ("truncnormal(0, 1, -1, 2)", None),
    ],
)
def test_distributions_sample_their_moments(text, moments):
    d = Distribution.parse(text)
    draws = d.sample(np.random.default_rng(5), 200_000)
    mean, sd = d.moments()
    assert draws.mean() == pytest.approx(mean, abs=0.01 * sd)
    assert draws.std() == pytest.approx(sd, rel=0.01)
    if moments:
        assert (mean, sd) == pytest.approx(moments, rel=1e-12)
    if d.kind == "truncnormal":
        assert draws.min() >= -1 and draws.max() <= 2


@pytest.mark.parametrize(
    "text", ["normal(205)", "gauss(1, 2)", "normal(205, -1)", "uniform(3, 1)", "normal(a, b)"]
)
def test_bad_distributions_are_refused(text):
    with pytest.raises(cs.ProblemError):
        Distribution.parse(text)


def test_monte_carlo_statistics_and_the_first_order_estimate(g12d):
    spec = {"deployment.velocity": "normal(205, 5)", "load.weight": "truncnormal(2200, 50, 2100, 2300)"}
    study = monte_carlo(g12d, spec, samples=400, seed=11)
    again = monte_carlo(g12d, spec, samples=400, seed=11, linearised=False)
    np.testing.assert_array_equal(study.table.results["max_force"], again.table.results["max_force"])
    summary = study.summary()
    assert summary["solved"] == 400
    forces = study.table.results["max_force"]
    entry = summary["max_force"]
    assert entry["mean"] == pytest.approx(forces.mean(), rel=1e-12)
    low, high = entry["p90"]["interval"]
    assert low <= entry["p90"]["value"] <= high
    # A small dispersion: the sampled moments are close to the linearised ones.
    assert entry["linearised"]["mean"] == pytest.approx(entry["mean"], rel=0.01)
    assert entry["linearised"]["std"] == pytest.approx(entry["std"], rel=0.15)


def _study_of(values: np.ndarray) -> MonteCarlo:
    """A Monte Carlo study whose solved cases' F_max are ``values``."""
    n = len(values)
    table = Table(
        inputs={"deployment.velocity": np.arange(n, dtype=float)},
        results={"max_force": values, "filling_time": values},
        status=np.array(["ok"] * n),
        reason=np.array([""] * n),
        solved_by=np.array(["Newton"] * n),
        verified_by=np.array(["DOP853"] * n),
    )
    return MonteCarlo(table, {"deployment.velocity": Distribution.parse("normal(0, 1)")}, seed=0)


def test_percentile_intervals_cover_the_true_percentile_whatever_the_samples():
    # distribution-free: over repeated samples of a known distribution, each 95% interval covers
    # its percentile's true value at least 95% of the time (a side with too few samples beyond
    # it has no bound); the normal approximation clipped to the sample once covered 61-64%
    rng = np.random.default_rng(1)
    repeats = 400
    for n in (10, 100, 1000):
        covered = dict.fromkeys(PERCENTILES, 0)
        for _ in range(repeats):
            summary = _study_of(rng.standard_normal(n)).summary()["max_force"]
            for q in PERCENTILES:
                entry = summary[f"p{q:g}"]
                low, high = (
                    math.inf * sign if v is None else v for v, sign in zip(entry["interval"], (-1, 1))
                )
                truth = statistics.NormalDist().inv_cdf(q / 100)
                covered[q] += low <= truth <= high
                if None not in entry["interval"]:  # (a one-sided one may lie past the sample's estimate)
                    assert low <= entry["value"] <= high
        for q, count in covered.items():
            assert count / repeats >= 0.95 - 3 * math.sqrt(0.95 * 0.05 / repeats), (n, q)
    few = _study_of(np.arange(1.0, 11.0)).describe()  # 10 samples: nothing lies beyond p99
    assert "p99" in few and "none (too few samples)]" in few


def test_a_study_takes_a_problem_file_as_solve_does(g12d, g12d_path):
    path = g12d_path
    by_path = sweep(path, {"deployment.velocity": [190.0, 200.0]}, progress=False)
    by_problem = sweep(g12d, {"deployment.velocity": [190.0, 200.0]}, progress=False)
    assert by_path.results["filling_time"].tolist() == by_problem.results["filling_time"].tolist()
    with pytest.raises(TypeError, match="expected a Problem or the path of a problem file, got NoneType"):
        monte_carlo(None, {"load.weight": "normal(2200, 10)"}, samples=10, seed=1)


def test_unknown_keys_are_refused_before_any_solve(g12d):
    with pytest.raises(cs.ProblemError, match="unknown input 'deployment.speed'"):
        monte_carlo(g12d, {"deployment.speed": "normal(1, 1)"}, samples=10, seed=1)
    with pytest.raises(cs.ProblemError, match="units = 'imperial' gives weights"):  # not 10 bad cases
        monte_carlo(g12d, {"load.mass": "normal(1000, 10)"}, samples=10, seed=1)
    with pytest.raises(cs.ProblemError, match="units = 'SI' gives masses$"):
        sweep(SI_PROBLEM, {"load.weight": [1.0, 2.0]})


@pytest.mark.parametrize(
    "call, words",
    [
        (lambda p: sweep(p, {"deployment.velocity": [np.nan, 205.0]}), "must be finite numbers, got nan"),
        (lambda p: sweep(p, {"deployment.velocity": [np.inf]}), "must be finite numbers, got inf"),
        (lambda p: sweep(p, {"deployment.velocity": ["fast"]}), "the values must be numbers"),
        (lambda p: sweep(p, {"deployment.velocity": range(4000), "load.weight": range(4000)}), "more than"),
        (lambda p: studies.run(p, {}), "name at least one input"),
        (
            lambda p: studies.run(p, {"load.weight": [1.0], "deployment.velocity": [1.0, 2.0]}),
            "of one length",
        ),
        (lambda p: monte_carlo(p, {"load.weight": "normal(2200, 10)"}, samples=5, seed=-1), "seed must be"),
        (lambda p: monte_carlo(p, {"load.weight": "normal(2200, 10)"}, samples=5, seed=None), "seed must be"),
        (lambda p: monte_carlo(p, {"load.weight": "uniform(-1e308, 1e308)"}, samples=5, seed=1), "overflow"),
    ],
)
def test_bad_batches_are_one_clear_line(g12d, call, words):
    with pytest.raises(cs.ProblemError, match=words):
        call(g12d)


@pytest.mark.parametrize(
    "values",
    [
        {"deployment.velocity": [150.0, -5.0, 205.0, 240.0], "load.weight": [2000.0, 2400.0, 0.0, 2200.0]},
        {"deployment.angle": [30.0, 190.0, 90.0], "deployment.altitude": [2000.0, 0.0, 1e6]},
        {"deployment.velocity": [150.0, 240.0, 205.0], "inflation.area.2": [-6.5, -6.0, 60.0]},
        {"deployment.velocity": [150.0, 240.0], "load.mass": [60.0, 70.0]},  # the other units' word
    ],
    ids=["columns", "columns, refused", "columns, a coefficient", "a Problem per case"],
)
def test_a_batch_of_changed_inputs_solves_as_its_problems_do(g12d, values):
    """A batch of one problem's cases with inputs changed (columns of parameter vectors, or a
    Problem per case where a key needs one) gives, field for field, the results of the Problems
    with_values makes solved as a batch; a refused case has with_values' reason."""
    values = {key: np.array(column) for key, column in values.items()}
    count = len(next(iter(values.values())))
    expected = []
    for case in range(count):
        try:
            expected.append(g12d.with_values({key: float(column[case]) for key, column in values.items()}))
        except cs.ProblemError as error:
            expected.append(batch.CaseResult(status="bad input", reason=str(error)))
    valid = [case for case in expected if isinstance(case, cs.Problem)]
    solved = iter(batch.solve_many(valid))
    expected = [next(solved) if isinstance(case, cs.Problem) else case for case in expected]
    found = batch.solve_varied(g12d, values)
    assert [r.status for r in found] == [r.status for r in expected]
    for got, wanted in zip(found, expected):
        np.testing.assert_equal(dataclasses.astuple(got), dataclasses.astuple(wanted))


@pytest.mark.parametrize("values", [{}, {"deployment.velocity": [150.0, 240.0], "load.weight": [2000.0]}])
def test_a_batch_needs_columns_of_one_length(g12d, values):
    with pytest.raises(cs.ProblemError, match="columns? of values of one length"):
        batch.solve_varied(g12d, values)


def test_a_case_beyond_the_numbers_fails_alone(g12d):
    # a snatch speed of 1e300 ft/s once stopped the whole batch (a ValueError from the rescue's
    # march) or ground for minutes in it; its magnitudes are now refused before any solve
    table = sweep(g12d, {"deployment.velocity": [205.0, 1e300]})
    assert list(table.status) == ["ok", "bad input"] and "dynamic pressure" in table.reason[1]
    assert table.results["max_force"][0] == pytest.approx(cs.solve(g12d).max_force, rel=1e-7)


def test_a_large_batch_with_bad_tails_takes_the_fast_path(g12d):
    # the batch, not each chunk's valid cases, decides whether it is small
    mesh = cs.Collocation(inflation_intervals=11)  # a fast path no other test builds
    table = sweep(
        g12d,
        {"deployment.velocity": np.linspace(190.0, 220.0, 8), "load.weight": [-10.0, 2200.0]},
        collocation=mesh,
        options=batched(single_solves_below=8, chunk=8),
    )
    assert (table.status == "bad input").sum() == 8
    assert set(table.solved_by[table.status == "ok"]) == {"Newton"}


def test_sweep_and_monte_carlo_commands(capsys, tmp_path):
    assert main(["sweep", str(G12D), "--vary", "deployment.velocity=180:240:3", "--json", "--quiet"]) == 0
    rows = json.loads(capsys.readouterr().out)["cases"]
    assert [row["deployment.velocity"] for row in rows] == [180.0, 210.0, 240.0]
    assert {"filling_time", "max_force", "status"} <= set(rows[0])
    plot = tmp_path / "mc.png"
    argv = [
        "monte-carlo",
        str(G12D),
        "--samples",
        "50",
        "--seed",
        "2",
        "--vary",
        "deployment.velocity=normal(205,5)",
    ]
    assert main([*argv, "--plot", str(plot), "--csv", str(tmp_path / "mc.csv")]) == 0
    assert "p99" in capsys.readouterr().out
    assert plot.read_bytes()[:4] == b"\x89PNG"
    assert main(["sweep", str(G12D), "--vary", "deployment.velocity=180:240"]) == 2


@pytest.mark.slow
def test_a_dask_cluster_gives_the_local_results(g12d, grid, capsys, monkeypatch):
    distributed = pytest.importorskip("distributed")
    vary = {"deployment.velocity": [150.0, 180.0, 205.0, 240.0], "load.weight": [2000.0, 2400.0]}
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        # a worker's own threads solve chunks side by side: its mapped calls take one each
        assert client.submit(batch.threads, pure=False).result() == 1
        # the fast path, as in this process (the suite's batches are small)
        remote = sweep(g12d, vary, client=client, options=batched(single_solves_below=0))
        # by the scheduler's address, in chunks that a progress bar counts
        monkeypatch.setattr(studies, "PROGRESS_DELAY", 0.0)
        sweep(
            g12d,
            {"load.weight": [2000.0, 2100.0, 2200.0, 2300.0]},
            client=cluster.scheduler_address,
            progress=True,
            options=batched(chunk=3),
        )
        assert "4/4" in capsys.readouterr().err
        # and from the command line
        status = main(
            ["sweep", str(G12D), "--vary", "deployment.velocity=150:240:4", "--json"]
            + ["--scheduler", cluster.scheduler_address]
        )
        assert status == 0
        rows = json.loads(capsys.readouterr().out)["cases"]
    for name in RESULTS:
        np.testing.assert_allclose(remote.results[name], grid.results[name], rtol=1e-12)
    single = cs.solve(g12d.with_value("deployment.velocity", 180.0))
    assert rows[1]["max_force"] == pytest.approx(single.max_force, rel=1e-7)


def test_an_unreachable_scheduler_is_one_clear_line(capsys, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr(studies, "SCHEDULER_TIMEOUT", 0.5)
    status = main(
        ["sweep", str(G12D), "--vary", "load.weight=2000:2400:2", "--scheduler", "tcp://127.0.0.1:9"]
    )
    assert status == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot reach the Dask scheduler" in err[0]


def test_a_scheduler_that_takes_the_connection_and_never_answers_is_one_clear_line(capsys, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr(studies, "SCHEDULER_TIMEOUT", 0.5)
    monkeypatch.setattr(studies, "SCHEDULER_GRACE", 0.5)
    with socket.socket() as silent:  # listens, and the system takes connections: never a word
        silent.bind(("127.0.0.1", 0))
        silent.listen(4)
        address = "tcp://127.0.0.1:{}".format(silent.getsockname()[1])
        status = main(["sweep", str(G12D), "--vary", "load.weight=2000:2400:2", "--scheduler", address])
    assert status == 2
    assert capsys.readouterr().err == (
        f"casadi-shock: error: cannot reach the Dask scheduler at {address!r}: no answer in 0.5 s\n"
    )


def test_bad_batch_commands_are_one_clear_line(capsys):
    for argv, words in (
        (["sweep", str(G12D), "--vary", "deployment.velocity=150:260:1"], "one value (COUNT 1)"),
        (["sweep", str(G12D), "--vary", "deployment.velocity=nan:nan:2"], "must be finite numbers"),
        (["sweep", str(G12D), "--vary", "load.weight=1:2:2", "--vary", "load.weight=3:4:2"], "given twice"),
        (
            [
                "monte-carlo",
                str(G12D),
                "--samples",
                "5",
                "--seed",
                "-1",
                "--vary",
                "load.weight=normal(2200,9)",
            ],
            "seed",
        ),
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and words in err, err


@pytest.mark.parametrize(
    "field, value",
    [("chunk", 0), ("chunk", 2.5), ("single_solves_below", -1), ("accepted", -1e-8), ("threads", 0)],
)
def test_a_bad_batch_option_is_one_line_naming_it(field, value):
    with pytest.raises(cs.ProblemError, match=f"batch {field} must be") as raised:
        cs.BatchOptions(**{field: value})
    assert "\n" not in str(raised.value)


def test_a_sweeps_options_reach_its_solves(g12d):
    """A verification tolerance no solution meets fails every case of the sweep given it, and a
    batch's accepted residual of 0 sends every case to IPOPT."""
    strict = cs.SolveOptions(
        verification=cs.VerificationOptions(tolerance=1e-15),
        refinement=cs.RefinementOptions(refinements=1),
    )
    vary = {"deployment.velocity": [180.0, 200.0, 220.0]}
    failed = sweep(g12d, vary, options=strict)
    assert set(failed.status) == {"solver failed"} and all("verification" in r for r in failed.reason)
    table = sweep(g12d, vary, options=batched(accepted=0.0))
    assert set(table.solved_by) == {"IPOPT"}
    for speed, force in zip(vary["deployment.velocity"], table.results["max_force"]):
        assert force == pytest.approx(
            cs.solve(g12d.with_value("deployment.velocity", speed)).max_force, rel=1e-9
        )
    with pytest.raises(TypeError, match="options: expected SolveOptions"):
        sweep(g12d, {"deployment.velocity": [180.0]}, options=cs.BatchOptions())


def test_an_anchor_solved_on_a_refined_mesh_does_not_linearise_the_batch():
    """A light load thrown upward whose solve refines the mesh: with no case accepted by the fast
    path, its anchor is solved by IPOPT on a finer mesh than the batch's, which cannot serve as
    the batch's linearisation; every case is then solved alone, as a single solve is."""
    base = cs.Problem(
        parachute=cs.Parachute(
            diameter=3.785944, line_length=7.361, weight=0.097014, suspension_weight=0.069516
        ),
        load=cs.Load(weight=0.179652, drag_area=11.915353),
        deployment=cs.Deployment(velocity=157.333780, angle=6.100605, density=0.000710946),
        inflation=cs.Inflation(combination=4),
    )
    assert cs.solve(base).solver.refinements >= 1
    cases = [base.with_value("deployment.velocity", v) for v in (155.0, 157.3, 160.0)]
    results = batch.solve_many(cases, options=batched(accepted=0.0))
    assert [r.solved_by for r in results] == ["IPOPT"] * 3
    assert [r.max_force for r in results] == [cs.solve(case).max_force for case in cases]
