"""Traces as a user has them: a load cell's or an accelerometer's CSV at 400 Hz with a clock of
its own, a pre-snatch part with an offset and noise, and a post-opening part."""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest

import casadi_shock as cs
from casadi_shock import figures
from casadi_shock.analysis.calibration import calibrate
from casadi_shock.cli import main
from casadi_shock.errors import ProblemError
from casadi_shock.problem.measurements import read_trace
from casadi_shock.problem.snatch import snatch_instant
from tests.conftest import G12D_205 as G12D
from tests.conftest import reefed_reference, reference_case
from tests.reference_solver import reference_solve

RATE = 400.0  # Hz
CLOCK = 1.2  # s: the snatch on the recorder's clock
OFFSET = 3.0  # lbf: the load cell's zero


@pytest.fixture(scope="module")
def recording(tmp_path_factory, g12d_problem):
    """The G-12D at 2500 ft as the independent solver has it, recorded on past full inflation:
    (path, reference, problem)."""
    problem = g12d_problem.with_value("deployment.altitude", 2500.0)
    reference = reference_solve(reference_case(problem.parameters()))
    t_f = reference["filling_time"]
    clock = np.arange(0.0, CLOCK + 1.3 * t_f, 1 / RATE)
    t = clock - CLOCK
    after = t >= 0
    force = np.zeros_like(t)
    force[after] = reefed_reference(problem.with_until(float(t[-1])))["force"](t[after])
    noise = np.random.default_rng(3).normal(0.0, 1.0, len(t))
    recorded = force + OFFSET + noise
    weight = problem.load.weight
    path = tmp_path_factory.mktemp("traces") / "drop.csv"
    rows = "".join(f"{c:.6f},{f:.6f},{f / weight:.9f}\n" for c, f in zip(clock, recorded))
    path.write_text("t_s,load_lbf,accel_g\n" + rows)
    return path, reference, problem


def test_the_snatch_instant_and_the_offset_are_found(recording):
    path, reference, _ = recording
    raw = read_trace(path, "t_s", "load_lbf")
    instant, level = snatch_instant(raw.time, raw.force)
    assert -1e-9 <= instant - CLOCK <= 1 / RATE + 1e-9  # within one sample of the true snatch
    assert level == pytest.approx(OFFSET, abs=0.2)  # the load cell's zero
    trace = read_trace(path, "t_s", "load_lbf", origin="snatch")
    assert trace.time[0] == 0.0
    assert np.median(trace.force[:5]) == pytest.approx(reference["history"](0.0)["force"], abs=3.0)


def test_the_samples_an_origin_cuts_off_are_kept_before_the_traces_0(recording):
    """An origin keeps the window's samples ahead of it aside, on the trace's clock and with the
    level taken off as from the rest; a shift back brings them in, a shift on puts more aside."""
    path, _, _ = recording
    raw = read_trace(path, "t_s", "load_lbf")
    trace = read_trace(path, "t_s", "load_lbf", origin="snatch", window=(0.5, 10.0), cfc=60)
    ahead = trace.before
    assert ahead.shape[1] == 3  # time, force, unfiltered force
    assert np.all(ahead[:, 0] < 0) and ahead[0, 0] == pytest.approx(
        0.5 - (trace.time[0] + CLOCK), abs=2 / RATE
    )
    assert len(ahead) + len(trace.time) == np.count_nonzero(raw.time >= 0.5)
    assert np.median(ahead[:, 2]) == pytest.approx(0.0, abs=0.3)  # the zero taken off them too
    count = round(0.1 * RATE)
    back = trace.shifted(-(0.1 + 0.5 / RATE))  # half a sample off the grid
    assert back.time[0] == pytest.approx(0.5 / RATE) and len(back.time) == len(trace.time) + count
    assert back.force[:count] == pytest.approx(ahead[-count:, 1])
    assert back.unfiltered[-1] == trace.unfiltered[-1]
    on = trace.shifted(0.1 - 0.5 / RATE)
    assert len(on.before) == len(ahead) + count
    assert np.all(np.diff(on.before[:, 0]) > 0) and on.before[-1, 0] < 0
    with pytest.raises(ProblemError, match="before its 0 must be finite, at t < 0"):
        cs.Trace(trace.time, trace.force, before=np.array([[0.0, 1.0]]))


def test_an_accelerometer_in_g_times_the_weight_is_the_force(recording):
    path, _, problem = recording
    force = read_trace(path, "t_s", "load_lbf", origin=CLOCK, window=(1.0, 2.5))
    weight = problem.load.weight
    accelerometer = read_trace(
        path, "t_s", acceleration="accel_g", weight=weight, origin=CLOCK, window=(1.0, 2.5)
    )
    np.testing.assert_allclose(accelerometer.force, force.force, rtol=1e-6, atol=1e-4)
    assert accelerometer.time[0] >= 0 and accelerometer.time[-1] <= 2.5 - CLOCK + 1e-12


def test_a_calibration_from_a_recorded_trace(recording):
    path, _, problem = recording
    trace = read_trace(path, "t_s", "load_lbf", origin="snatch")
    stride = slice(0, None, 25)  # 16 Hz of the recording is enough to fix the density
    trace = cs.Trace(trace.time[stride], trace.force[stride])
    unmeasured = dataclasses.replace(
        problem.with_value("deployment.altitude", 1000.0), measured=cs.Measured()
    )
    found = calibrate([unmeasured], {"deployment.altitude": (0.0, 6000.0)}, traces=[trace], uncertainty=0.01)
    assert (
        abs(found.values["deployment.altitude"] - 2500.0) <= 3 * found.standard_errors["deployment.altitude"]
    )


@pytest.mark.parametrize(
    "options, words",
    [
        (["--origin", "later"], "give a time in s or 'snatch'"),
        (["--window", "3:1"], "the window must run from an earlier to a later time"),
        (["--window", "1"], "write START:END"),
        (["--force-column", "kN"], "needs the columns"),
        (["--delimiter", ";;"], "the delimiter must be one character"),
        (["--delimiter", ";"], "(is its delimiter another? give it)"),
        (["--encoding", "klingon"], "no text encoding 'klingon'"),
        (["--acceleration-column", "ax,ay"], "give one column, or three axes"),
    ],
)
def test_bad_trace_options_are_one_clear_line(recording, options, words, capsys):
    path, _, _ = recording
    argv = ["fit-area", str(G12D), "--trace", str(path), "--time-column", "t_s", "--force-column", "load_lbf"]
    assert main(argv + options) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and words in err, err


def recorded(rate: float, before: float, after: float, noise: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The G-12D's force by the reference solver, sampled at ``rate`` from ``before`` s ahead of
    snatch to ``after`` s past full inflation, with the load cell's OFFSET and noise."""
    problem = cs.load_problem(G12D)
    reference = reference_solve(reference_case(problem.parameters()))
    t_f = reference["filling_time"]
    clock = np.arange(0.0, before + t_f + after, 1 / rate)
    T = np.clip((clock - before) / t_f, 0.0, 1.0)
    force = np.where(clock >= before, reference["history"](T)["force"], 0.0)
    return clock, force + OFFSET + np.random.default_rng(5).normal(0.0, noise, len(clock))


@pytest.mark.parametrize("rate, before, after", [(400.0, 0.1, 10.0), (20000.0, 0.05, 5.0), (50.0, 0.3, 1.0)])
def test_the_snatch_is_found_after_a_short_quiet_part_in_a_long_recording(rate, before, after):
    # the level before snatch once came from the first 5% of the samples, inside the opening
    # where the quiet part was shorter than that
    clock, force = recorded(rate, before, after)
    instant, level = snatch_instant(clock, force)
    assert -1e-9 <= instant - before <= 1 / rate + 1e-9
    assert level == pytest.approx(OFFSET, abs=0.5)


@pytest.mark.parametrize(
    "before, words", [(0.1, "drifts over the 22 samples before the snatch"), (0.0, "drifts over the")]
)
def test_a_trace_without_its_quiet_part_has_no_snatch_to_find(before, words):
    clock, force = recorded(50.0 if before else 400.0, before, 1.0)  # 5 samples before, or none
    with pytest.raises(ProblemError, match=words):
        snatch_instant(clock, force)


@pytest.mark.parametrize("rate", [20.0, 200.0])
def test_the_snatch_is_found_after_a_level_change_before_it(rate):
    # an accelerometer on a load carried at 1 g, then falling free at 0.35 g (its drag) for 0.5 s:
    # the level at the start once put the snatch where the force passed 1 g, 0.1 s late
    clock, force = recorded(rate, 1.5, 1.0, noise=0.0)
    weight = 2200.0
    g = (force - OFFSET) / weight
    g = np.where(clock < 1.0, 1.0, np.where(clock < 1.5, 0.35, g))
    g += np.random.default_rng(4).normal(0.0, 0.01, len(clock))
    instant, level = snatch_instant(clock, g)
    assert -1e-9 <= instant - 1.5 <= 1 / rate + 1e-9
    assert level == pytest.approx(0.35, abs=0.01)


def test_the_snatch_is_found_through_filtered_noise_and_a_dropout():
    # a load cell sampled faster than its filter: noise averaged over 5 samples has small steps
    # from sample to sample (the noise from those alone once put the snatch in the noise); and
    # one sample 300 lbf low before snatch is a dropout, not a step
    clock, force = recorded(1000.0, 0.5, 1.0, noise=0.0)
    filtered = np.convolve(
        np.random.default_rng(3).normal(0.0, 160.0, len(clock) + 4), np.ones(5) / 5, "valid"
    )
    instant, _ = snatch_instant(clock, force + filtered)
    # 12 ms early at most: the averaged noise's excursions of 2 deviations over ~12 samples look
    # like a rise of that size (the price of finding rises of one deviation in white noise)
    assert instant == pytest.approx(0.5, abs=1.5e-2)
    clock, force = recorded(1000.0, 0.5, 1.0)
    force[200] -= 300.0
    instant, level = snatch_instant(clock, force)
    assert instant == pytest.approx(0.5, abs=1e-3) and level == pytest.approx(OFFSET, abs=0.5)


def test_traces_a_spreadsheet_writes_and_traces_that_are_no_force(tmp_path):
    rows = "".join(f"{0.01 * i},{100.0 * i}\n" for i in range(20))
    excel = tmp_path / "excel.csv"
    excel.write_bytes(("\ufefftime,force\r\n" + rows.replace("\n", "\r\n")).encode("utf-8"))
    assert read_trace(excel).force[2] == 200.0  # the byte-order mark is not part of the header
    twice = tmp_path / "twice.csv"
    twice.write_text("time,force,force\n" + "".join(f"{0.01 * i},{i},{2 * i}\n" for i in range(20)))
    with pytest.raises(ProblemError, match="2 columns named 'force'"):
        read_trace(twice)
    plain = tmp_path / "plain.csv"
    plain.write_text("time,force\n" + rows)
    with pytest.raises(
        ProblemError, match=r"the window 5 to 6 s keeps 0 samples \(the file's clock runs 0 to 0.19 s\)"
    ):
        read_trace(plain, window=(5.0, 6.0))
    with pytest.raises(ProblemError, match="the origin 10 s keeps 0 samples"):
        read_trace(plain, origin=10.0)
    with pytest.raises(ProblemError, match="is the sign flipped"):
        cs.Trace(np.linspace(0.0, 1.0, 20), -np.linspace(0.0, 7000.0, 20))
    with pytest.raises(ProblemError, match="the force is 0 everywhere"):
        cs.Trace(np.linspace(0.0, 1.0, 20), np.zeros(20))
    for scale in (1e-300, 1e200):  # a fit of them overflowed (OverflowError) or divided by 0
        words = re.escape(f"its peak force {7000 * scale:.3g} is beyond what double")
        with pytest.raises(ProblemError, match=words):
            cs.Trace(np.linspace(0.0, 1.0, 20), scale * np.linspace(0.0, 7000.0, 20))


def test_records_as_instruments_give_them(tmp_path):
    """A semicolon file in Latin-1 with a units row, an accelerometer in m/s^2 and one on three
    axes: each read as the same force."""
    time = np.linspace(0.0, 1.0, 41)
    force = 2000.0 * np.sin(np.pi * time) + 10.0
    weight = 2200.0
    g = 9.80665
    plain = tmp_path / "plain.csv"
    plain.write_text("time,force\n" + "".join(f"{t:.6f},{f:.9f}\n" for t, f in zip(time, force)))
    expected = read_trace(plain)
    semicolons = tmp_path / "semicolons.csv"
    text = "time;force;note\ns;lbf;°\n" + "".join(f"{t:.6f};{f:.9f};é\n" for t, f in zip(time, force))
    semicolons.write_bytes(text.encode("latin-1"))
    with pytest.raises(ProblemError, match="is not utf-8-sig text .* name its encoding"):
        read_trace(semicolons)
    for delimiter in (None, ";"):  # sniffed, or named
        found = read_trace(semicolons, encoding="latin-1", delimiter=delimiter)
        np.testing.assert_array_equal(found.force, expected.force)
    with pytest.raises(ProblemError, match=r"its header: 'time;force;note'\) \(is its delimiter another"):
        read_trace(semicolons, encoding="latin-1", delimiter=",")
    metric = tmp_path / "metric.csv"
    rows = "".join(f"{1e3 * t:.3f},{f / weight * g:.12f}\n" for t, f in zip(time, force))
    metric.write_text("t,a\n[ms],[m/s^2]\n" + rows)
    found = read_trace(metric, "t", acceleration="a", weight=weight)  # the units row's ms and m/s^2
    np.testing.assert_allclose(found.time, expected.time, atol=1e-12)
    np.testing.assert_allclose(found.force, expected.force, rtol=1e-9)
    as_g = read_trace(metric, "t", acceleration="a", acceleration_unit="g", weight=weight)
    np.testing.assert_allclose(as_g.force, expected.force * g, rtol=1e-9)
    axes = tmp_path / "axes.csv"  # the specific force's magnitude: 0.6, 0.8 and 0 of it on x, y, z
    rows = "".join(
        f"{t:.6f},{0.6 * f / weight:.12f},{0.8 * f / weight:.12f},0\n" for t, f in zip(time, force)
    )
    axes.write_text("time,ax,ay,az\n" + rows)
    found = read_trace(axes, acceleration=("ax", "ay", "az"), weight=weight)
    np.testing.assert_allclose(found.force, expected.force, rtol=1e-9)
    with pytest.raises(ProblemError, match="the time column 'time' is in 'min'; give it in s or ms"):
        bad = tmp_path / "minutes.csv"
        bad.write_text("time,force\nmin,lbf\n" + "".join(f"{t},{f}\n" for t, f in zip(time, force)))
        read_trace(bad)
    with pytest.raises(ProblemError, match="the delimiter must be one character"):
        read_trace(plain, delimiter=";;")
    with pytest.raises(ProblemError, match="no text encoding 'klingon'"):
        read_trace(plain, encoding="klingon")


def test_an_accelerometers_level_before_snatch_is_the_loads_drag_not_an_offset(recording):
    """A load cell's level before snatch is its zero, taken off; an accelerometer's is the load's
    drag in free fall, which it keeps."""
    path, _, problem = recording
    weight = problem.load.weight
    cell = read_trace(path, "t_s", "load_lbf", origin="snatch")
    accelerometer = read_trace(path, "t_s", acceleration="accel_g", weight=weight, origin="snatch")
    np.testing.assert_array_equal(accelerometer.time, cell.time)
    np.testing.assert_allclose(accelerometer.force - cell.force, OFFSET, atol=0.2)  # the zero kept


def test_each_trace_of_a_calibration_takes_its_own_window_and_origin(recording, tmp_path, capsys):
    """Two recordings of the drop, the second on a clock 0.5 s later: each with its own origin,
    both give back the altitude; a window of its own that keeps nothing is its own one line."""
    path, _, problem = recording
    later = tmp_path / "later.csv"
    header, *rows = path.read_text().splitlines()
    shifted = [f"{float(row.split(',')[0]) + 0.5:.6f},{row.split(',', 1)[1]}" for row in rows]
    later.write_text("\n".join([header, *shifted]) + "\n")
    unmeasured = tmp_path / "unmeasured.toml"
    cs.write_problem(dataclasses.replace(problem, measured=cs.Measured()), unmeasured)
    argv = ["calibrate", str(unmeasured), str(unmeasured), "--unknown", "deployment.altitude=0:6000"]
    argv += ["--trace", f"1={path}", "--trace", f"2={later}", "--time-column", "t_s", "--force-column"]
    argv += ["load_lbf", "--origin", str(CLOCK), "--uncertainty", "0.01", "--json"]
    assert main([*argv, "--trace-origin", f"2={CLOCK + 0.5}", "--trace-window", f"2={CLOCK + 0.5}:10"]) == 0
    found = json.loads(capsys.readouterr().out)
    assert found["values"]["deployment.altitude"] == pytest.approx(2500.0, rel=0.01)
    assert main([*argv, "--trace-window", "2=50:60"]) == 2
    err = capsys.readouterr().err
    assert "later.csv: trace: the window 50 to 60 s keeps 0 samples" in err and err.count("\n") == 1
    assert main([*argv, "--trace-window", "3=0:1"]) == 2
    assert "N a test given a --trace ([1, 2])" in capsys.readouterr().err
    assert main([*argv, "--trace-origin", "1=later", "--trace-origin", "1=2"]) == 2
    assert "--trace-origin 1 is given twice" in capsys.readouterr().err


def j211(values: np.ndarray, step: float, cfc: float) -> np.ndarray:
    """SAE J211-1's CFC filter as the standard writes it: its difference equation, forward then
    backward."""
    wd = 2 * np.pi * cfc * 2.0775
    wa = np.sin(wd * step / 2) / np.cos(wd * step / 2)
    norm = 1 + np.sqrt(2) * wa + wa**2
    a0 = wa**2 / norm
    a = (a0, 2 * a0, a0)
    b1, b2 = -2 * (wa**2 - 1) / norm, (-1 + np.sqrt(2) * wa - wa**2) / norm

    def once(x):
        y = np.array(x, dtype=float)
        for t in range(2, len(x)):
            y[t] = a[0] * x[t] + a[1] * x[t - 1] + a[2] * x[t - 2] + b1 * y[t - 1] + b2 * y[t - 2]
        return y

    return once(once(values)[::-1])[::-1]


def test_a_cfc_filter_is_sae_j211s(tmp_path):
    rate, cfc = 10000.0, 60.0
    time = np.arange(0.0, 2.0, 1 / rate)
    slow, fast = np.sin(2 * np.pi * 10 * time), 0.5 * np.sin(2 * np.pi * 1000 * time)
    force = 1000.0 + 500.0 * slow + 500.0 * fast
    record = tmp_path / "fast.csv"
    record.write_text("time,force\n" + "".join(f"{t:.6f},{f:.12f}\n" for t, f in zip(time, force)))
    found = read_trace(record, cfc=cfc)
    inner = slice(2000, -2000)  # past the ends' transients (the standard's and scipy's start differ)
    expected = j211(np.interp(found.time, time, force), 1 / rate, cfc)
    np.testing.assert_allclose(found.force[inner], expected[inner], atol=1e-6 * 500.0)
    # 10 Hz passes, 1 kHz is gone (the class's 4 poles past 125 Hz)
    np.testing.assert_allclose(found.force[inner], (1000.0 + 500.0 * slow)[inner], atol=0.5)
    slow_record = tmp_path / "slow.csv"
    slow_record.write_text("time,force\n" + "".join(f"{0.05 * i},{i}\n" for i in range(40)))
    with pytest.raises(
        ProblemError, match="CFC 60 filters at 124.7 Hz, above half the sampling rate of 20 Hz"
    ):
        read_trace(slow_record, cfc=60)
    with pytest.raises(ProblemError, match="positive number of Hz"):
        read_trace(record, cfc=-1)
    uneven = tmp_path / "uneven.csv"
    uneven.write_text("time,force\n" + "".join(f"{0.001 * i**1.1},{i}\n" for i in range(40)))
    with pytest.raises(ProblemError, match="needs equally spaced samples"):
        read_trace(uneven, cfc=60)


def test_a_trace_with_no_snatch(tmp_path):
    path = tmp_path / "flat.csv"
    path.write_text("time,force\n" + "".join(f"{0.01 * i},{1.0}\n" for i in range(100)))
    with pytest.raises(ProblemError, match="no snatch found"):
        read_trace(path, origin="snatch")
    with pytest.raises(ProblemError, match="needs the load's weight"):
        read_trace(path, acceleration="force")


def test_a_snatch_instant_fitted_with_the_altitude(recording, capsys):
    # the trace's clock put 10 ms after the true snatch: the fit finds the snatch at -0.01 s on it
    path, _, problem = recording
    shift = 0.01
    trace = read_trace(path, "t_s", "load_lbf", origin=CLOCK + shift, window=(CLOCK + shift, 10.0))
    stride = slice(0, None, 5)  # 80 Hz
    trace = cs.Trace(trace.time[stride], trace.force[stride] - OFFSET)
    unmeasured = dataclasses.replace(
        problem.with_value("deployment.altitude", 1000.0), measured=cs.Measured()
    )
    unknowns = {"deployment.altitude": (0.0, 6000.0)}
    found = {
        method: calibrate(
            [unmeasured], unknowns, traces=[trace], uncertainty=0.01, origin=(-0.05, 0.05), method=method
        )
        for method in ("ipopt", "least-squares")
    }
    one = found["ipopt"]
    assert abs(one.values["origin[1]"] + shift) <= 3 * one.standard_errors["origin[1]"]
    assert one.standard_errors["origin[1]"] < 1 / RATE  # sharper than one sample of the recording
    assert abs(one.values["deployment.altitude"] - 2500.0) <= 3 * one.standard_errors["deployment.altitude"]
    for name, value in one.values.items():  # the least-squares search finds the same minimum
        assert found["least-squares"].values[name] == pytest.approx(value, rel=1e-5, abs=1e-7)
    # calibrate --plot's figure: the trace's samples and the calibrated solve's force at them
    (axis,) = figures.calibration_plot(one).axes
    samples, solved = axis.get_lines()
    kept = [(label, a, b) for label, a, b, _ in one.residuals if label.startswith("trace 1 at")]
    assert len(samples.get_xdata()) == len(kept) == len(solved.get_ydata())
    np.testing.assert_allclose(sorted(solved.get_ydata()), sorted(b for _, _, b in kept))
