"""Exact derivatives of a solve's results with respect to every input of a problem.

On the square collocation equations g(w, p) = 0 the implicit function theorem gives
dw/dp = -(dg/dw)^-1 dg/dp; the scalar results take a few adjoint rows, F_max by the envelope
theorem at its maximiser (CasADi's ``nlpsol`` sensitivities break down on a square problem with
no objective: CasADi issue 2545). The docs' numerics page (Sensitivities) gives each one.
Inputs are dotted problem-file keys; derivatives are in the problem's units (angles per degree).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from casadi_shock.analysis.sensitivity_result import Sensitivities, is_coefficient
from casadi_shock.errors import ProblemError, did_you_mean
from casadi_shock.memo import built
from casadi_shock.numerics.buffers import evaluate_dense
from casadi_shock.numerics.collocation import speed_scale_gradient, speed_scale_of
from casadi_shock.numerics.implicit import adjoint_rows, dense, implicit_derivatives
from casadi_shock.numerics.interpolation import force_derivatives, locate_times, sample_positions
from casadi_shock.numerics.mapped import mapped
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.numerics.transcription import Transcription, transcription
from casadi_shock.physics import equations
from casadi_shock.physics.parameters import Parameters, tethered_of, vector_size
from casadi_shock.problem import validity
from casadi_shock.problem.keys import input_keys, parameter_derivatives
from casadi_shock.problem.problem import Problem
from casadi_shock.solver.collocated import Collocated
from casadi_shock.solver.history import history_samples
from casadi_shock.solver.single import as_problem, collocate_problem
from casadi_shock.solver.solution import RESULTS, shock_factor, stage_key, stage_results


def sensitivities(
    problem: Problem | str,
    wrt: list[str] | str | None = None,
    collocation: Collocation | None = None,
    coefficients: bool = False,
) -> Sensitivities:
    """Exact derivatives of t_f, F_max, its time, v(1), the opening-shock factor and the force
    history with respect to inputs of a problem (or of the problem file at a path).

    Parameters
    ----------
    wrt
        The inputs by dotted key (``"deployment.velocity"``); None: every physical input and
        constant of the model, and with ``coefficients`` every polynomial coefficient too.
    collocation
        The discretisation to start from (default ``Collocation()``).
    coefficients
        With ``wrt`` None, the polynomials' coefficients (``inflation.area.K``, ...) too.

    Raises
    ------
    ProblemError
        An unknown input name.
    SolverError
        The solve itself failed.
    """
    problem = as_problem(problem)
    validity.check(problem.parameters(), problem.units)
    return sensitivities_of(problem, wrt, collocation, coefficients)


def sensitivities_of(
    problem: Problem,
    wrt: list[str] | str | None = None,
    collocation: Collocation | None = None,
    coefficients: bool = False,
) -> Sensitivities:
    """:func:`sensitivities` of a Problem without the validity warning (a batch's linearisation
    and a calibration's steps ask for them case after case)."""
    known = input_keys(problem)
    if wrt is None:
        wrt = [key for key in known if coefficients or not is_coefficient(key)]
    else:
        wrt = [wrt] if isinstance(wrt, str) else list(wrt)
    if not wrt:
        raise ProblemError("sensitivities: name at least one input (wrt)")
    for key in wrt:
        if key not in known:
            raise ProblemError(
                f"unknown input {key!r}{did_you_mean(str(key), known)} (`casadi-shock keys` lists them)"
            )
    return sensitivities_at(problem, collocate_problem(problem, collocation), wrt)


def sensitivities_at(
    problem: Problem, found: Collocated, wrt: list[str], W: np.ndarray | None = None
) -> Sensitivities:
    """:func:`sensitivities` from the verified solve ``found`` and, where a caller has it, its
    dw/dp ``W`` (:func:`state_derivatives`); without, the scalar results take an adjoint solve and
    an unreefed force history makes W on first access (a reefed opening has no force history)."""
    tr, w, p = found.transcription, found.w, found.p
    inputs, dp = parameter_derivatives(problem, wrt, tr.n_coefficients)
    rows = (lambda C: adjoint_rows(tr, w, p, C)) if W is None else (lambda C: C.T @ W)
    scalars = _parameter_derivatives(found, rows)
    history = None
    if not tr.chained:
        history = HistoryDerivatives(tr.collocation, tr.n_coefficients, p, w, W, tuple(wrt), dp)
    return Sensitivities(
        values=_values(found),
        inputs=dict(zip(wrt, inputs)),
        derivatives={result: dict(zip(wrt, gradient @ dp)) for result, gradient in scalars.items()},
        peak_at_jump=found.peak_stage.held,
        units=problem.units,
        _history=history,
    )


def _values(found: Collocated) -> dict[str, float]:
    """The results by name: the opening's and, for a chained opening, each stage's."""
    stage = found.peak_stage
    factor = shock_factor(found.params, stage.max_force)
    values = {
        "filling_time": found.full_inflation,
        "max_force": stage.max_force,
        "time_of_max_force": stage.time_of_max_force,
        "final_velocity": found.final_velocity,
        "opening_shock_factor": float("nan") if factor is None else factor,
    }
    if found.transcription.chained:
        values.update(stage_results(found.stages))
    return values


def _parameter_derivatives(found: Collocated, rows) -> dict[str, np.ndarray]:
    """d result / dp of every result of :func:`_values`, from ``rows``: C -> C^T dw/dp for the
    results' cotangents C of w (one adjoint solve for all).

    The opening time is the last inflation's origin plus its scale; a peak's time t = origin +
    scale T(s*) moves with s* where interior (ds*/dp = -(dF_s/dp) / F_ss), not where held.
    """
    tr, w, p = found.transcription, found.w, found.p
    timing_w, timing_p = evaluate_dense(_timing_jacobians(tr), w, p)  # row 4 i + r: segment i's r
    scales = tr.timing_at(w, p)[2]
    last, final = 4 * tr.last_inflation, tr.layouts[tr.last_inflation].final_index
    chained = tr.chained
    cotangents = [timing_w[last + 3] + timing_w[last + 2], _unit(len(w), final)]
    peaks = []
    for stage in found.stages:
        if chained and stage.filling_time is not None:
            cotangents.append(_unit(len(w), tr.segments[stage.segment].stage))
        peak = _peak_partials(tr, w, p, stage, scales[stage.segment], timing_w, timing_p)
        cotangents += peak[:3]
        peaks.append(peak)
    found_rows = iter(rows(np.column_stack(cotangents)))
    out = {"filling_time": next(found_rows) + timing_p[last + 3] + timing_p[last + 2]}
    out["final_velocity"] = velocity_derivative(next(found_rows), float(w[final]), p)
    by_stage = {}
    for stage, (_, _, _, F_p, Fs_p, F_ss, t_p, t_s) in zip(found.stages, peaks):
        key = stage_key(stage)
        if chained and stage.filling_time is not None:
            out[f"{key}.filling_time"] = next(found_rows)
        dF = next(found_rows) + F_p
        dFs = next(found_rows) + Fs_p
        ds = np.zeros(len(dF)) if stage.held else -dFs / F_ss
        by_stage[stage.name] = dF, next(found_rows) + t_p + t_s * ds
        if chained:
            out[f"{key}.max_force"], out[f"{key}.time_of_max_force"] = by_stage[stage.name]
    peak = found.peak_stage
    out["max_force"], out["time_of_max_force"] = by_stage[peak.name]
    n = tr.n_coefficients
    drag, d_drag = _steady_drag(n, p[: vector_size(n)])
    d_drag = np.concatenate([d_drag, np.zeros(len(p) - len(d_drag))])
    out["opening_shock_factor"] = out["max_force"] / drag - peak.max_force * d_drag / drag**2
    first = {name: out.pop(name) for name in RESULTS}  # the opening's results, then the stages'
    return {**first, **out}


def _peak_partials(tr, w, p, stage, scale: float, timing_w, timing_p) -> tuple:
    """A stage peak's cotangents of w (of F, dF/ds and its time t at fixed s), then the partial
    derivatives by p of F, dF/ds and t, d2F/ds2 and dt/ds; ``scale`` is its segment's."""
    index, k, layout = stage.segment, stage.interval, tr.layouts[stage.segment]
    Z = layout.nodes(w)[k].T
    head = w[: tr.n_head]
    out = evaluate_dense(force_derivatives(tr)[index][0], stage.s, Z, k, head, p)
    _, _, F_ss, F_Z, F_h, F_p, Fs_Z, Fs_h, Fs_p, T, T_s, T_p, T_h = out
    T = T.item()
    block = layout.block(k)
    cotangents = []
    for d_Z, d_h in ((F_Z, F_h), (Fs_Z, Fs_h)):
        c = np.zeros(len(w))
        c[block] = d_Z.ravel()
        c[: tr.n_head] += d_h.ravel()
        cotangents.append(c)
    row = 4 * index
    c_t = timing_w[row + 3] + T * timing_w[row + 2]
    c_t[: tr.n_head] += scale * T_h.ravel()
    t_p = timing_p[row + 3] + T * timing_p[row + 2] + scale * T_p.ravel()
    partials = (F_p.ravel(), Fs_p.ravel(), F_ss.item(), t_p, scale * T_s.item())
    return (*cotangents, c_t, *partials)


def _unit(size: int, index: int) -> np.ndarray:
    unit = np.zeros(size)
    unit[index] = 1.0
    return unit


@built(16)
def _timing_jacobians(tr: Transcription) -> ca.Function:
    """(w, p) -> the Jacobians of every segment's (T_start, T_end, scale, origin), flattened."""
    w, p = tr.decision, tr.symbols.p
    flat = ca.vec(tr.timing_expression)
    return ca.Function("timing_jacobians", [w, p], [ca.jacobian(flat, w), ca.jacobian(flat, p)])


@dataclass(frozen=True)
class HistoryDerivatives:
    """What the force history's derivatives are computed from, on first access: the
    discretisation, the case, the solution, W = dw/dp (None: made on first access) and the
    inputs' chain dp/d input."""

    collocation: Collocation
    n_coefficients: int
    p: np.ndarray
    w: np.ndarray
    W: np.ndarray | None
    keys: tuple[str, ...]
    dp: np.ndarray

    def computed(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """dF/d input by key on the history grid, and the grid."""
        tr = transcription(self.collocation, self.n_coefficients, tethered_of(self.p))
        W = implicit_derivatives(tr, self.w, self.p) if self.W is None else self.W
        tf = float(self.w[0])
        history_T, history_dF = [], []
        for phase, count in enumerate(history_samples(tr)):
            k, s = sample_positions(tr, phase, count)
            gradients = mapped(force_derivatives(tr)[phase][1], len(s))
            columns = tr.layouts[phase].columns(self.w, k)
            F_Z, F_tf, F_p, T = (v.full() for v in gradients(s, columns, k, tf, self.p))
            history_T.append(T.ravel())
            history_dF.append(_through_states(tr, W, phase, k, F_Z, F_tf, F_p))
        dF = np.concatenate(history_dF) @ self.dp
        return dict(zip(self.keys, dF.T)), np.concatenate(history_T)


def state_derivatives(found: Collocated) -> np.ndarray:
    """dw/dp = -(dg/dw)^-1 dg/dp at the solution: the implicit function theorem."""
    return implicit_derivatives(found.transcription, found.w, found.p)


def velocity_derivative(dz1: np.ndarray, z1: float, p: np.ndarray) -> np.ndarray:
    """dv(1)/dp of v(1) = c z(1), c the states' speed scale, from the scaled velocity z(1) at
    the end and dz(1)/dp."""
    return speed_scale_of(p) * dz1 + z1 * speed_scale_gradient(p)


def force_at_times(
    found: Collocated, times: np.ndarray, W: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The force at real times t (s after snatch, within the opening), dF/dp at fixed t, and
    dF/dt; at fixed t, T = (t - origin) / scale and the local position s move with p."""
    tr, w, p = found.transcription, found.w, found.p
    times = np.asarray(times, dtype=float)
    head, n_head = w[: tr.n_head], tr.n_head
    timing_w, timing_p = (None, None) if not tr.chained else evaluate_dense(_timing_jacobians(tr), w, p)
    _, _, scales, _ = tr.timing_at(w, p)
    force = np.zeros(len(times))
    gradient = np.zeros((len(times), len(p)))
    rate = np.zeros(len(times))
    for index, inside, T, k, s in locate_times(tr, w, p, times):
        k = k.astype(int)
        full = mapped(force_derivatives(tr)[index][0], len(s))
        out = [dense(v) for v in full(s, tr.layouts[index].columns(w, k), k, head, p)]
        F, Fs, F_Z, F_h, F_p, T_s, T_p, T_h = (out[i] for i in (0, 1, 3, 4, 5, 10, 11, 12))
        dF = _through_states(tr, W, index, k, F_Z, F_h, F_p)
        scale = scales[index]
        if timing_w is None:  # T = t / t_f at fixed t
            dT = -np.outer(T / scale, W[0])
        else:  # T = (t - origin) / scale at fixed t
            d_origin = timing_w[4 * index + 3] @ W + timing_p[4 * index + 3]
            d_scale = timing_w[4 * index + 2] @ W + timing_p[4 * index + 2]
            dT = -(d_origin[None, :] + np.outer(T, d_scale)) / scale
        moved = T_p.reshape(len(s), -1) + T_h.reshape(len(s), n_head) @ W[:n_head]  # T at fixed s
        ds = (dT - moved) / T_s.reshape(-1, 1)
        force[inside] = F.ravel()
        gradient[inside] = dF + Fs.reshape(-1, 1) * ds
        rate[inside] = Fs.ravel() / (T_s.ravel() * scale)  # dT/dt = 1 / scale
    return force, gradient, rate


def _through_states(
    tr, W: np.ndarray, phase: int, k, d_Z: np.ndarray, d_head: np.ndarray, d_p: np.ndarray
) -> np.ndarray:
    """Total dp-derivatives, one row per sample, of quantities on interval k[i] of a segment,
    from their partials by the interval's scaled states (``d_Z``), the decision vector's head (the
    fill times, the T_r: ``d_head``) and p (``d_p``), the states and head moving as W = dw/dp."""
    blocks = np.stack([W[tr.layouts[phase].block(int(kk))] for kk in k])  # (samples, |Z|, |p|)
    count = blocks.shape[0]
    return (
        np.einsum("ij,ijk->ik", d_Z.reshape(count, -1), blocks)
        + d_head.reshape(count, -1) @ W[: tr.n_head]
        + d_p.reshape(count, -1)
    )


def _steady_drag(n: int, p: np.ndarray) -> tuple[float, np.ndarray]:
    """0.5 rho v_s^2 C_Dp S_pmax, the denominator of the opening-shock factor, and its gradient."""
    value, gradient = evaluate_dense(_steady_drag_function(n), p)
    return value.item(), gradient.ravel()


@built(64)
def _steady_drag_function(n: int) -> ca.Function:
    P, symbols = Parameters.symbolic(n)
    drag = equations.snatch_steady_drag(P)
    return ca.Function("steady_drag", [symbols], [drag, ca.gradient(drag, symbols)])
