"""Exact derivatives of a reefed opening's results, every stage's among them.

As for an unreefed opening (:mod:`casadi_shock.analysis.sensitivity`), the implicit function
theorem on the square staged equations gives dw/dp, and every result is a function of (w, p)
at its maximiser s*: each stage's fill time is a component of w; the opening time is the last
cut plus the disreef fill time; a stage's force maximum moves as F at fixed s* (the envelope
theorem), its time as s* does where the maximum is interior (ds*/dp = -(dF_s/dp) / F_ss) and
not at all where it is held at an end of its segment (the jumps at T_0, at an inflation's end
and at a cut).

Results are named as in :data:`~casadi_shock.solver.solution.RESULTS`, and per stage as
``<stage>.filling_time``, ``<stage>.max_force`` and ``<stage>.time_of_max_force`` with the
stage's name ("reefed_1", "hold_1", "disreef").
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from casadi_shock.analysis.sensitivity import _steady_drag as unreefed_steady_drag
from casadi_shock.analysis.sensitivity import velocity_derivative
from casadi_shock.memo import built
from casadi_shock.numerics.buffers import evaluate_dense
from casadi_shock.numerics.collocation import speed_scale
from casadi_shock.numerics.implicit import adjoint_rows
from casadi_shock.numerics.transcription import Transcription
from casadi_shock.physics.parameters import vector_size
from casadi_shock.solver.single import Collocated, StagePeak
from casadi_shock.solver.solution import RESULTS, shock_factor, stage_key, stage_results


def staged_values(found: Collocated) -> dict[str, float]:
    """The results of a staged solution, by name."""
    peak = found.peak_stage
    factor = shock_factor(found.params, peak.max_force)
    values = {
        "filling_time": found.stages[-1].end,
        "max_force": peak.max_force,
        "time_of_max_force": peak.time_of_max_force,
        "final_velocity": found.final_velocity,
        "opening_shock_factor": float("nan") if factor is None else factor,
    }
    values.update(stage_results(found.stages))
    return values


def staged_parameter_derivatives(found: Collocated) -> dict[str, np.ndarray]:
    """d result / dp (the staged parameter vector) for every result of :func:`staged_values`.

    Every result's derivative is c^T dw/dp + (its partial by p) for a cotangent c of w; the rows
    c^T dw/dp of all of them come from one adjoint solve (one transposed solve per cotangent,
    where dw/dp took one per parameter).
    """
    tr, w, p = found.transcription, found.w, found.p
    timing_w, timing_p = evaluate_dense(_timing_jacobians(tr), w, p)
    last = len(tr.segments) - 1
    final = tr.layouts[-1].final_index
    partials = {
        stage.name: evaluate_dense(_peak_function(tr, stage.segment, stage.interval), stage.s, w, p)
        for stage in found.stages
    }
    # the cotangents, in the order their rows are taken below
    cotangents = [timing_w[last * 4 + 3], timing_w[last * 4 + 2], _unit(len(w), final)]
    for stage in found.stages:
        if stage.filling_time is not None:
            cotangents.append(_unit(len(w), tr.segments[stage.segment].stage))
        F_w, _, Fs_w, _, _, t_w, _, _ = partials[stage.name]
        cotangents += [F_w.ravel(), Fs_w.ravel(), t_w.ravel()]
    rows = iter(adjoint_rows(tr, w, p, np.column_stack(cotangents)))

    # horzcat of 4-rows: column-major
    out = {"filling_time": next(rows) + timing_p[last * 4 + 3] + next(rows) + timing_p[last * 4 + 2]}
    out["final_velocity"] = velocity_derivative(next(rows), float(w[final]), p)
    peaks = {}
    for stage in found.stages:
        key = stage_key(stage)
        if stage.filling_time is not None:
            out[f"{key}.filling_time"] = next(rows)
        dF, dt = _peak_derivatives(partials[stage.name], rows, stage)
        out[f"{key}.max_force"], out[f"{key}.time_of_max_force"] = dF, dt
        peaks[stage.name] = (dF, dt)
    dF, dt = peaks[found.peak_stage.name]
    out["max_force"], out["time_of_max_force"] = dF, dt
    drag, d_drag = _steady_drag(tr, p)
    out["opening_shock_factor"] = dF / drag - found.peak_stage.max_force * d_drag / drag**2
    first = {name: out.pop(name) for name in RESULTS}  # the opening's results, then the stages'
    return {**first, **out}


def _unit(size: int, index: int) -> np.ndarray:
    unit = np.zeros(size)
    unit[index] = 1.0
    return unit


def _peak_derivatives(partials: list, rows, stage: StagePeak) -> tuple[np.ndarray, np.ndarray]:
    """A stage peak's dF/dp and dt/dp from its partial derivatives and the next three rows of
    ``rows`` (those of F, dF/ds and the time by w, times dw/dp)."""
    _, F_p, _, Fs_p, F_ss, _, t_p, t_s = partials
    dF = next(rows) + F_p.ravel()
    dFs = next(rows) + Fs_p.ravel()
    ds = np.zeros(len(dF)) if stage.held else -dFs / F_ss.item()
    dt = next(rows) + t_p.ravel() + t_s.item() * ds
    return dF, dt


@built(64)
def _peak_function(tr: Transcription, segment: int, interval: int) -> ca.Function:
    """(s, w, p) -> the partial derivatives of F and dF/ds at s on an interval, of the real time
    of s, and d2F/ds2: what the envelope theorem and ds*/dp need."""
    w, p = tr.decision, tr.symbols.p
    s = ca.SX.sym("s")
    layout = tr.layouts[segment]
    nx = layout.phase.n_states
    points = layout.n_points
    start = layout.offset + interval * points * nx
    Z = ca.reshape(w[start : start + points * nx], nx, points)
    Z = ca.vertcat(Z[0, :] * speed_scale(tr.symbols.P), Z[1:, :])
    T_start, T_end, scale, origin = (tr.timing_expression[row, segment] for row in range(4))
    T, _, outputs, dF, d2F = tr.interval_function(segment)(s, Z, interval, T_start, T_end, scale, p)
    force = outputs[0]
    time = origin + scale * T
    return ca.Function(
        "peak_partials",
        [s, w, p],
        [
            ca.jacobian(force, w),
            ca.jacobian(force, p),
            ca.jacobian(dF, w),
            ca.jacobian(dF, p),
            d2F,
            ca.jacobian(time, w),
            ca.jacobian(time, p),
            ca.jacobian(time, s),
        ],
    )


@built(16)
def _timing_jacobians(tr: Transcription) -> ca.Function:
    w, p = tr.decision, tr.symbols.p
    flat = ca.vec(tr.timing_expression)
    return ca.Function("timing_jacobians", [w, p], [ca.jacobian(flat, w), ca.jacobian(flat, p)])


def _steady_drag(tr: Transcription, p: np.ndarray) -> tuple[float, np.ndarray]:
    """0.5 rho v_s^2 C_Dp S_pmax and its gradient in the staged vector."""
    n = tr.structure.n_coefficients
    value, gradient = unreefed_steady_drag(n, p[: vector_size(n)])
    full = np.zeros(len(p))
    full[: vector_size(n)] = gradient
    return value, full
