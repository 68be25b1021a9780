"""Exact derivatives of a solve's results with respect to every input of a problem.

The collocation equations g(w, p) = 0 are square in the decision vector w (states and t_f), so
the implicit function theorem gives dw/dp = -(dg/dw)^-1 dg/dp at the solution; the scalar
results take a few adjoint rows of it, F_max by the envelope theorem at its maximiser. CasADi's
own parametric sensitivities of an ``nlpsol`` solution do not serve: they break down on a square
problem with no objective (CasADi issue 2545). docs/explanation/numerics.md ("Sensitivities")
gives each result's derivative.

Inputs are named by their dotted problem-file keys, and derivatives are in the problem's units
(per degree for angles, per lbf of weight, per ft of altitude, ...).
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
from casadi_shock.numerics.interpolation import force_derivatives, locate, sample_positions
from casadi_shock.numerics.mapped import mapped
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.numerics.peaks import held
from casadi_shock.numerics.transcription import transcription
from casadi_shock.physics import equations
from casadi_shock.physics.parameters import Parameters, tethered_of
from casadi_shock.problem import validity
from casadi_shock.problem.keys import input_keys, parameter_derivatives
from casadi_shock.problem.problem import Problem
from casadi_shock.solver.history import history_samples
from casadi_shock.solver.single import Collocated, as_problem, collocate, collocate_problem
from casadi_shock.solver.solution import RESULTS, shock_factor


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
    if problem.reefing:
        return _staged(problem, wrt, collocation)
    found = collocate(problem.parameters(), collocation)
    return sensitivities_at(problem, found, wrt)


def sensitivities_at(
    problem: Problem, found: Collocated, wrt: list[str], W: np.ndarray | None = None
) -> Sensitivities:
    """:func:`sensitivities` of an unreefed problem from its verified solve ``found``, and its
    dw/dp ``W`` (:func:`state_derivatives`) where a caller has it: without, the scalar results'
    derivatives come from an adjoint solve (:func:`~casadi_shock.numerics.implicit.adjoint_rows`)
    and the force history's make W on first access."""
    n = found.transcription.n_coefficients
    inputs, dp = parameter_derivatives(problem, wrt, n)
    tr, w, p = found.transcription, found.w, found.p
    rows = (lambda C: adjoint_rows(tr, w, p, C)) if W is None else (lambda C: C.T @ W)
    scalars = _parameter_derivatives(found, rows)
    derivatives = {result: dict(zip(wrt, scalars[result] @ dp)) for result in RESULTS}
    return Sensitivities(
        values=_values(found),
        inputs=dict(zip(wrt, inputs)),
        derivatives=derivatives,
        peak_at_jump=_held(found),
        units=problem.units,
        _history=HistoryDerivatives(tr.collocation, tr.n_coefficients, p, w, W, tuple(wrt), dp),
    )


def _staged(problem: Problem, wrt: list[str], collocation) -> Sensitivities:
    """The sensitivities of a reefed opening: every result, each stage's too; the force history's
    derivatives are not computed for a staged opening (``force_history`` is empty)."""
    from casadi_shock.analysis.staged_sensitivity import staged_parameter_derivatives, staged_values

    found = collocate_problem(problem, collocation)
    inputs, dp = parameter_derivatives(problem, wrt, found.transcription.n_coefficients)
    gradients = staged_parameter_derivatives(found)
    return Sensitivities(
        values=staged_values(found),
        inputs=dict(zip(wrt, inputs)),
        derivatives={result: dict(zip(wrt, gradient @ dp)) for result, gradient in gradients.items()},
        peak_at_jump=found.peak_stage.held,
        units=problem.units,
    )


def _values(found: Collocated) -> dict[str, float]:
    w = found.w
    factor = shock_factor(found.params, found.peak.force)
    return {
        "filling_time": float(w[0]),
        "max_force": found.peak.force,
        "time_of_max_force": float(w[0]) * found.peak.T,
        "final_velocity": found.final_velocity,
        "opening_shock_factor": float("nan") if factor is None else factor,
    }


def _held(found: Collocated) -> bool:
    """Is the maximiser held at an end of the opening's phases (s* cannot move)?"""
    peak = found.peak
    return held(found.transcription, peak.phase, peak.interval, peak.s)


def _parameter_derivatives(found: Collocated, rows) -> dict[str, np.ndarray]:
    """d result / dp for the scalar results, from ``rows``: C -> C^T dw/dp for columns C.

    Each result is a scalar of w (and p) at the solution: t_f, F_max and dF/ds at the peak's
    interval, and v(1); their cotangents are the columns of C.
    """
    tr, w, p, peak = found.transcription, found.w, found.p, found.peak
    tf = float(w[0])

    Z = tr.layouts[peak.phase].nodes(w)[peak.interval].T
    full = force_derivatives(tr)[peak.phase][0]
    out = evaluate_dense(full, peak.s, Z, peak.interval, tf, p)
    _, _, Fss, F_Z, F_tf, F_p, Fs_Z, Fs_tf, Fs_p, T, T_s, T_p = out
    final = tr.layouts[1].final_index
    C = np.zeros((len(w), 4))  # t_f, F_max, dF/ds at the peak, z(1)
    block = tr.layouts[peak.phase].block(peak.interval)
    C[0, 0], C[final, 3] = 1.0, 1.0
    for column, d_Z, d_tf in ((1, F_Z, F_tf), (2, Fs_Z, Fs_tf)):
        C[block, column] = d_Z.ravel()
        C[0, column] += d_tf.item()
    dtf, dFmax, dFs, dz1 = rows(C)
    dFmax, dFs = dFmax + F_p.ravel(), dFs + Fs_p.ravel()
    Fss, T_peak, T_s, T_p = Fss.item(), T.item(), T_s.item(), T_p.ravel()
    ds = np.zeros_like(dFs) if _held(found) else -dFs / Fss
    dT_peak = T_p + T_s * ds

    drag, d_drag = _steady_drag(tr.n_coefficients, p)
    dX = dFmax / drag - peak.force * d_drag / drag**2
    return {
        "filling_time": dtf,
        "max_force": dFmax,
        "time_of_max_force": dtf * T_peak + tf * dT_peak,
        "final_velocity": velocity_derivative(dz1, float(tr.layouts[1].final(w)[0]), p),
        "opening_shock_factor": dX,
    }


@dataclass(frozen=True)
class HistoryDerivatives:
    """What the force history's derivatives are computed from, on first access: the
    discretisation, the case, the solution, W = dw/dp (None: made on first access) and the
    inputs' chain dp/d input."""

    collocation: Collocation
    n_coefficients: int
    p: np.ndarray
    w: np.ndarray
    W: np.ndarray | None  # None: made here, on first access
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
    """The force at real times t in [0, t_f], its derivatives dF/dp at fixed t, and dF/dt.

    At fixed t, T = t / t_f moves with t_f, and so does the local position s on the interval.
    """
    tr, w, p = found.transcription, found.w, found.p
    tf, dtf = float(w[0]), W[0]
    T = np.asarray(times, dtype=float) / tf
    force = np.zeros(len(T))
    gradient = np.zeros((len(T), len(p)))
    rate = np.zeros(len(T))
    for phase, (inside, k, s) in enumerate(locate(tr, p, T)):
        if not inside.any():
            continue
        k = k.astype(int)
        full = mapped(force_derivatives(tr)[phase][0], len(s))
        out = [dense(v) for v in full(s, tr.layouts[phase].columns(w, k), k, tf, p)]
        F, Fs, F_Z, F_tf, F_p, T_s, T_p = (out[i] for i in (0, 1, 3, 4, 5, 10, 11))
        dF = _through_states(tr, W, phase, k, F_Z, F_tf, F_p)
        dT = -np.outer(T[inside] / tf, dtf)  # T = t / t_f at fixed t
        ds = (dT - T_p.reshape(len(s), -1)) / T_s.reshape(-1, 1)
        force[inside] = F.ravel()
        gradient[inside] = dF + Fs.reshape(-1, 1) * ds
        rate[inside] = Fs.ravel() / (T_s.ravel() * tf)  # dT/dt = 1 / t_f
    return force, gradient, rate


def _through_states(
    tr, W: np.ndarray, phase: int, k, d_Z: np.ndarray, d_tf: np.ndarray, d_p: np.ndarray
) -> np.ndarray:
    """Total dp-derivatives, one row per sample, of quantities on interval k[i] of a phase.

    ``d_Z``, ``d_tf`` and ``d_p`` are their partial derivatives by the interval's scaled states,
    by t_f and by p (one sample after another); the states and t_f move with p as W = dw/dp.
    """
    blocks = np.stack([W[tr.layouts[phase].block(int(kk))] for kk in k])  # (samples, |Z|, |p|)
    count = blocks.shape[0]
    return (
        np.einsum("ij,ijk->ik", d_Z.reshape(count, -1), blocks)
        + d_tf.reshape(count, 1) * W[0]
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
