"""Everything public is safe from several threads at once: the answers are the serial ones."""

import dataclasses
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import casadi_shock as cs
from tests.conftest import batched, run_on_force

SPEEDS = (150.0, 190.0, 220.0, 250.0)


@pytest.fixture(scope="module")
def g12d(g12d_problem):
    """The G-12D at 205 ft/s: conftest's ``g12d_problem``, by this module's name for it."""
    return g12d_problem


def _in_threads(task, inputs, repeats: int) -> list:
    with ThreadPoolExecutor(max_workers=len(inputs)) as pool:
        return list(pool.map(lambda value: [task(value) for _ in range(repeats)], inputs))


def test_four_threads_solve_as_one_does(g12d):
    cases = [g12d.with_value("deployment.velocity", v) for v in SPEEDS]
    serial = [cs.solve(case) for case in cases]
    threaded = _in_threads(cs.solve, cases, 40)
    for alone, together in zip(serial, threaded):
        for solution in together:
            assert solution.filling_time == alone.filling_time
            assert solution.max_force == alone.max_force
            assert solution.solver.iterations == alone.solver.iterations
            np.testing.assert_array_equal(solution.history.force, alone.history.force)


def test_sensitivities_and_extraction_from_several_threads(g12d, c9_problem):
    cases = [g12d.with_value("deployment.velocity", v) for v in SPEEDS]
    wrt = ["deployment.velocity", "load.weight", "model.drag_coefficient"]
    serial = [cs.sensitivities(case, wrt=wrt).derivatives for case in cases]
    threaded = _in_threads(lambda case: cs.sensitivities(case, wrt=wrt).derivatives, cases, 3)
    assert all(found == alone for alone, together in zip(serial, threaded) for found in together)
    test44 = c9_problem
    times = (0.9, 0.93, 0.96, 1.0)
    alone = [cs.extract_inflow(test44, t).inflow.coefficients for t in times]
    together = _in_threads(lambda t: cs.extract_inflow(test44, t).inflow.coefficients, times, 2)
    assert all(found == expected for expected, runs in zip(alone, together) for found in runs)


def test_batches_from_several_threads(g12d):
    vary = {"deployment.velocity": np.linspace(150, 260, 24)}
    serial = cs.sweep(g12d, vary, progress=False).results["max_force"]
    runs = _in_threads(lambda _: cs.sweep(g12d, vary, progress=False).results["max_force"], [0, 1, 2], 2)
    for together in runs:
        for found in together:
            np.testing.assert_array_equal(found, serial)


def test_reefed_batches_from_several_threads(reefed_problem):
    """The reefed fast path (Newton from the anchor, every case verified by CVODES) from two
    threads at once gives the serial table, stage by stage."""
    vary = {"reefing.1.cutter_time": np.linspace(5.0, 8.0, 6)}

    def table(_):
        return cs.sweep(reefed_problem, vary, progress=False).results

    serial = table(None)
    for runs in _in_threads(table, [0, 1], 2):
        for found in runs:
            assert found.keys() == serial.keys()
            for name, column in serial.items():
                np.testing.assert_array_equal(found[name], column)


def test_chunks_solved_side_by_side_give_the_table_of_one_at_a_time(g12d, monkeypatch):
    """The local runner solves chunks on several threads (each with one-thread mapped calls):
    the same table, to the last bit, as one chunk after another on one thread."""
    from casadi_shock.studies import runner

    vary = {"deployment.velocity": np.linspace(150, 260, 8), "load.weight": np.linspace(1800, 2600, 5)}
    # 40 cases: five chunks, each with its own anchor
    alone = cs.sweep(g12d, vary, progress=False, options=batched(chunk=8, threads=1))
    seen = set()
    solve_chunk = runner._solve_chunk

    def spying(*args, **kwargs):
        seen.add(threading.current_thread().name)
        return solve_chunk(*args, **kwargs)

    monkeypatch.setattr(runner, "_solve_chunk", spying)
    together = cs.sweep(g12d, vary, progress=False, options=batched(chunk=8, threads=3))
    assert len(seen) > 1 and all(name.startswith("casadi-shock") for name in seen)
    assert set(together.solved_by) == {"Newton"}
    for name in ("filling_time", "max_force", "time_of_max_force"):
        np.testing.assert_array_equal(together.results[name], alone.results[name])
    np.testing.assert_array_equal(together.verified_by, alone.verified_by)


def test_an_error_in_one_chunk_drops_the_chunks_not_begun(g12d, monkeypatch):
    """A chunk that raises (or Ctrl-C) ends the batch: the chunks queued behind it are not
    solved first (``Executor.map``'s results cancel the futures not yet begun)."""
    from casadi_shock.studies import runner

    solve_chunk, begun = runner._solve_chunk, []

    def failing(chunk, *args, **kwargs):
        begun.append(chunk)
        if len(begun) == 2:
            raise KeyboardInterrupt
        return solve_chunk(chunk, *args, **kwargs)

    monkeypatch.setattr(runner, "_solve_chunk", failing)
    with pytest.raises(KeyboardInterrupt):
        vary = {"deployment.velocity": np.linspace(150, 260, 60)}
        cs.sweep(g12d, vary, progress=False, options=batched(chunk=1, threads=2))
    assert len(begun) < 30


@pytest.mark.slow
def test_a_dask_worker_with_several_threads_falls_back_to_ipopt_safely(g12d, monkeypatch):
    distributed = pytest.importorskip("distributed")
    options = batched(accepted=0.0, chunk=2)  # every case goes to IPOPT, in the worker's threads
    vary = {"deployment.velocity": np.linspace(150, 260, 12)}
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=4, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        table = cs.sweep(g12d, vary, client=client, progress=False, options=options)
    assert set(table.solved_by) == {"IPOPT"}
    serial = [
        cs.solve(g12d.with_value("deployment.velocity", v)).max_force for v in vary["deployment.velocity"]
    ]
    np.testing.assert_array_equal(table.results["max_force"], serial)


@pytest.mark.slow
def test_area_fits_from_several_threads(g12d):
    """Each thread builds its fit's NLPs (one at a time) and solves them: the serial answers."""
    collocation = cs.Collocation(drag_only_intervals=1, inflation_intervals=6, degree=6)
    solution = cs.solve(g12d, collocation)
    time = np.linspace(0.0, 1.1 * solution.filling_time, 80)
    clean = run_on_force(g12d, time, collocation)
    rng = np.random.default_rng(4)
    traces = [cs.Trace(time, clean + rng.normal(0.0, 40.0, time.size)) for _ in range(2)]

    def fit(trace):
        found = cs.fit_area(g12d, trace, degree=3, collocation=collocation)
        return found.filling_time, found.area

    serial = [fit(trace) for trace in traces]
    threaded = _in_threads(fit, traces, repeats=1)
    for (tf, area), [(tf_thread, area_thread)] in zip(serial, threaded):
        assert tf_thread == pytest.approx(tf, rel=1e-10)
        np.testing.assert_allclose(area_thread, area, rtol=1e-8, atol=1e-10)


@pytest.mark.slow
def test_calibrations_from_several_threads(g12d):
    """Each thread builds its own one IPOPT problem of a calibration: the serial estimates."""
    cases = []
    for altitude in (3000.0, 5000.0):
        truth = cs.solve(g12d.with_value("deployment.altitude", altitude))
        measured = cs.Measured(max_force=truth.max_force, filling_time=truth.filling_time)
        cases.append(dataclasses.replace(g12d, measured=measured))

    def calibrate(problem):
        return cs.calibrate(problem, {"deployment.altitude": (0.0, 8000.0)}).values["deployment.altitude"]

    serial = [calibrate(problem) for problem in cases]
    threaded = _in_threads(calibrate, cases, repeats=2)
    for value, values in zip(serial, threaded):
        assert values == pytest.approx([value, value], rel=1e-10)


@pytest.mark.slow
def test_designs_from_several_threads(g12d, reefed_problem):
    """Designs of an unreefed and a reefed opening, each in three threads at once: the serial one."""

    def sized(limit):
        choose = {"parachute.diameter": (40.0, 90.0)}
        subject_to = {"descent_speed": (None, limit)}
        return cs.optimise(g12d, choose, minimise="parachute.diameter", subject_to=subject_to).values

    reefed = reefed_problem.with_values({"reefing.1.cutter_time": 9.0})

    def equalised(high):
        return cs.optimise(reefed, {"reefing.1.area_ratio": (0.07, high)}, minimise="max_force").values

    for task, inputs in ((sized, (24.0, 25.0, 26.0)), (equalised, (0.19, 0.2, 0.21))):
        serial = [task(value) for value in inputs]
        assert [runs[0] for runs in _in_threads(task, inputs, 1)] == serial


def test_per_thread_builders_are_built_once_per_thread_and_keep_the_recent_ones():
    from casadi_shock import memo

    calls = []

    @memo.per_thread(3)
    def build(key):
        calls.append(key)
        return object()

    first = [build(k) for k in (1, 2, 3)]
    assert [build(k) for k in (1, 2, 3)] == first and calls == [1, 2, 3]  # remembered
    other = _in_threads(build, [1], 2)[0]  # another thread builds its own
    assert other[0] is other[1] and other[0] is not first[0] and calls == [1, 2, 3, 1]
    build(1)  # 1 is now the most recent: 4 pushes out 2, the least recently used
    build(4)
    assert build(1) is first[0] and build(3) is first[2] and calls == [1, 2, 3, 1, 4]
    build(2)
    assert calls == [1, 2, 3, 1, 4, 2]


def test_a_shared_builder_builds_once_for_all_threads_one_thread_at_a_time():
    import threading
    import time

    from casadi_shock import memo

    inside, most, calls = [0], [0], []
    lock = threading.Lock()

    @memo.built(8)
    def build(key):
        with lock:
            inside[0] += 1
            most[0] = max(most[0], inside[0])
        time.sleep(0.01)
        calls.append(key)
        with lock:
            inside[0] -= 1
        return object()

    @memo.built(8)
    def other(key):  # another builder, which builds in turn: it takes the same lock again
        return build(key + 10)

    results = [r[0] for r in _in_threads(lambda k: (build(k % 3), other(k % 3)), list(range(12)), 1)]
    assert most[0] == 1  # never two builds at once, across builders
    assert sorted(calls) == [0, 1, 2, 10, 11, 12]  # each built once, for every thread
    for k, (mine, theirs) in enumerate(results):
        assert mine is results[k % 3][0] and theirs is build(k % 3 + 10)
    build.cache.clear()
    assert len(build.cache) == 0


def test_the_lru_forgets_the_least_recently_used():
    from casadi_shock.memo import LRU

    cache = LRU(2)
    cache.put("a", 1)
    cache.put("b", 2)
    assert cache.get("a") == 1  # a is now the most recent
    cache.put("c", 3)
    assert cache.get("b", None) is None and cache.get("a") == 1 and cache.get("c") == 3
    assert len(cache) == 2


def test_each_thread_evaluates_a_function_through_its_own_kept_buffer(monkeypatch):
    """A Function's buffer is made once per thread and reused; threads at once get their own
    inputs' outputs, and a thread keeps only the BUFFERS most recently used."""
    import casadi as ca

    from casadi_shock.numerics import buffers

    monkeypatch.setattr(buffers, "BUFFERS", 2)
    x = ca.SX.sym("x", 3)
    functions = [ca.Function(f"f{k}", [x], [ca.sin(x) * (k + 1), ca.sum1(x)]) for k in range(3)]
    f = functions[0]
    made = []
    real = ca.Function.buffer
    monkeypatch.setattr(ca.Function, "buffer", lambda self: made.append(self.name()) or real(self))

    def evaluate(value):
        inputs = np.array([value, 2 * value, 3 * value])
        first, total = buffers.evaluate(f, inputs)
        np.testing.assert_array_equal(first, np.sin(inputs))
        assert total[0] == 6 * value
        return first

    for value in (0.1, 0.2):
        evaluate(value)
    assert made == ["f0"]  # made once, then reused
    together = threading.Barrier(4)  # four threads at once, each its own buffer

    def at_once(value):
        together.wait(timeout=60)
        return [evaluate(value) for _ in range(25)]

    with ThreadPoolExecutor(max_workers=4) as pool:
        list(pool.map(at_once, [0.3, 0.4, 0.5, 0.6]))
    assert made.count("f0") == 5
    for g in functions[1:]:  # two more push f0 out of this thread's two
        buffers.evaluate(g, np.zeros(3))
    evaluate(0.7)
    assert made.count("f0") == 6


FIRST_SOLVES_IN_THREADS = """
import json, sys
from concurrent.futures import ThreadPoolExecutor
import casadi_shock as cs
problems = [cs.load_problem(path) for path in sys.argv[1:]]
problems = (problems + [problem.with_until(20.0) for problem in problems]) * 2  # and past full inflation
def solve(problem):
    s = cs.solve(problem)
    return [s.filling_time, s.max_force, s.time_of_max_force] + [st.max_force for st in s.stages]
with ThreadPoolExecutor(max_workers=4) as pool:  # the process's first builds, four at once
    threaded = list(pool.map(solve, problems))
print(json.dumps({"threaded": threaded, "serial": [solve(p) for p in problems]}))
"""


@pytest.mark.slow
@pytest.mark.parametrize("run", range(3))
def test_first_reefed_and_unreefed_solves_from_four_threads_of_a_fresh_process(run):
    """Each process builds its transcriptions, solvers and checks from four threads at once, for
    the openings and for the same run on past full inflation."""
    import json
    import subprocess
    import sys

    from tests.conftest import REEFED_FILES, ROOT

    paths = [str(REEFED_FILES[0]), str(ROOT / "problems" / "g12d-64ft-205fps.toml")]
    done = subprocess.run(
        [sys.executable, "-c", FIRST_SOLVES_IN_THREADS, *paths], capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-2000:]
    found = json.loads(done.stdout)
    assert found["threaded"] == found["serial"]
