"""The collocation polynomials between the nodes: states, outputs and the force's derivatives
at any local position s of an interval, and the grids the histories are sampled on."""

from __future__ import annotations

import casadi as ca
import numpy as np

from casadi_shock.memo import built
from casadi_shock.numerics.collocation import state_scale
from casadi_shock.numerics.compiled import compiled_together
from casadi_shock.numerics.mapped import mapped
from casadi_shock.numerics.mesh import PhaseLayout
from casadi_shock.numerics.transcription import Transcription
from casadi_shock.physics.phases import OUTPUTS


def on_interval(tr: Transcription, layout: PhaseLayout) -> tuple[list, ca.SX, ca.SX, ca.SX]:
    """Symbols of a segment's interval polynomial: inputs (s, Z, k, head, p), T(s), x(s) unscaled and
    the outputs there; ``head`` is w's first ``tr.n_head`` entries (unreefed: t_f alone)."""
    P, p = tr.symbols.P, tr.symbols.p
    phase = layout.phase
    s, k, head = ca.SX.sym("s"), ca.SX.sym("k"), ca.SX.sym("head", tr.n_head)
    Z = ca.SX.sym("Z", phase.n_states, len(tr.basis.tau))
    T_start, T_end, scale, _ = tr.spans(head)[tr.layouts.index(layout)]
    T = layout.position(T_start, T_end, k, s)
    L = tr.basis.lagrange(s)
    x = sum(L[j] * Z[:, j] for j in range(len(L))) * state_scale(P, phase)
    return [s, Z, k, head, p], T, x, phase.outputs(T, x, scale, p)


@built(16)
def interpolants(tr: Transcription) -> tuple[ca.Function, ...]:
    """Per segment, inside interval k at local position s in [0, 1]: (s, Z, k, head, p) -> (T,
    x, outputs), with Z the interval's scaled states."""
    out = []
    for layout in tr.layouts:
        inputs, T, x, outputs = on_interval(tr, layout)
        out.append(ca.Function(f"interpolant_{layout.phase.name}", inputs, ca.cse([T, x, outputs])))
    return tuple(out)


@built(16)
def force_derivatives(tr: Transcription) -> tuple[tuple[ca.Function, ca.Function], ...]:
    """Per segment: (s, Z, k, head, p) -> Eq 28's force on interval k and its derivatives, and the
    same to F_Z, F_tf, F_p and T only (F_tf: by the head).

    The first's outputs: F, F_s, F_ss, F_Z, F_tf, F_p, Fs_Z, Fs_tf, Fs_p, T, T_s, T_p, T_tf (partial
    derivatives; Z the interval's scaled states, point by point)."""
    out = []
    for layout in tr.layouts:
        names = (f"force_derivatives_{layout.phase.name}", f"force_gradients_{layout.phase.name}")
        out.append(
            compiled_together(names, lambda layout=layout: _force_derivatives(tr, layout), *tr.identity)
        )
    return tuple(out)


def _force_derivatives(tr: Transcription, layout: PhaseLayout) -> tuple[ca.Function, ca.Function]:
    inputs, T, _, outputs = on_interval(tr, layout)
    s, Z, _, tf, p = inputs
    F = outputs[0]
    Fs = ca.jacobian(F, s)
    z = ca.vec(Z)
    outputs = [F, Fs, ca.jacobian(Fs, s)]
    outputs += [ca.jacobian(F, z), ca.jacobian(F, tf), ca.jacobian(F, p)]
    outputs += [ca.jacobian(Fs, z), ca.jacobian(Fs, tf), ca.jacobian(Fs, p)]
    outputs += [T, ca.jacobian(T, s), ca.jacobian(T, p), ca.jacobian(T, tf)]
    name = layout.phase.name
    full = ca.Function(f"force_derivatives_{name}", inputs, outputs)
    gradients = ca.Function(f"force_gradients_{name}", inputs, [outputs[i] for i in (3, 4, 5, 9)])
    return full, gradients


def sample_positions(tr: Transcription, phase: int, per_interval: int) -> tuple[np.ndarray, np.ndarray]:
    """Interval k and local position s of an even grid of ``per_interval`` steps per interval,
    ending with the phase's end."""
    n = tr.layouts[phase].intervals
    local = np.linspace(0.0, 1.0, per_interval + 1)
    k = np.append(np.repeat(np.arange(n), per_interval), n - 1)
    s = np.append(np.tile(local[:-1], n), 1.0)
    return k, s


def sample(tr: Transcription, w: np.ndarray, p: np.ndarray, per_interval: tuple[int, ...]) -> list[dict]:
    """The collocation polynomials on an even grid of each interval, a dict per segment: ``T``,
    ``x`` (unscaled) and ``outputs`` (rows of ``phases.OUTPUTS``)."""
    out = []
    for index, (layout, count) in enumerate(zip(tr.layouts, per_interval)):
        k, s = sample_positions(tr, index, count)
        function = mapped(interpolants(tr)[index], len(s))
        T, x, outputs = function(s, layout.columns(w, k), k, w[: tr.n_head], p)
        out.append({"T": np.asarray(T).ravel(), "x": np.asarray(x), "outputs": np.asarray(outputs)})
    return out


def evaluate(tr: Transcription, w: np.ndarray, p: np.ndarray, T: np.ndarray) -> dict:
    """States and outputs on the collocation polynomials of an unreefed opening at times T in
    [0, 1] (T_0 is the inflation's: the force just after the jump), and the filled share Q."""
    timing = tr.timing_at(w, p).copy()
    timing[2:] = [[1.0], [0.0]]  # on the clock of T itself
    found = _evaluate_on(tr, w, p, timing, T)
    return {"T": found["T"], "x": found["x"][:2], "outputs": found["outputs"], "filled_share": found["x"][2]}


def locate_times(
    tr: Transcription, w: np.ndarray, p: np.ndarray, time: np.ndarray
) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """For real times after snatch, per segment that holds some: (segment, which of them, their T,
    interval k, local s); a boundary's time is the next segment's (the force just after a jump)."""
    return locate_on(tr, tr.timing_at(w, p), time)


def locate_on(
    tr: Transcription, timing: np.ndarray, time: np.ndarray
) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """:func:`locate_times` on a solution's :attr:`~Transcription.timing` (its numbers)."""
    T_start, T_end, scale, origin = timing
    starts, ends = origin + scale * T_start, origin + scale * T_end
    time = np.asarray(time, dtype=float)
    if np.any(~np.isfinite(time)) or np.any((time < 0) | (time > ends[-1] * (1 + 1e-12))):
        raise ValueError(f"times must lie in [0, {ends[-1]:.6g}] s, the opening's span")
    time = np.minimum(time, ends[-1])  # the end, to rounding, is the end
    # the last segment of positive length that starts at or before each time
    candidates = np.flatnonzero(ends > starts)
    at = candidates[np.searchsorted(starts[candidates], time, side="right") - 1]
    out = []
    for index in np.unique(at).tolist():
        inside = at == index
        layout = tr.layouts[index]
        T = (time[inside] - origin[index]) / scale[index]
        k = layout.interval_of((T - T_start[index]) / (T_end[index] - T_start[index]))
        out.append((index, inside, T, k, layout.local(T, T_start[index], T_end[index], k)))
    return out


def evaluate_times(tr: Transcription, w: np.ndarray, p: np.ndarray, time: np.ndarray) -> dict:
    """States and outputs on the collocation polynomials of any opening at real times
    (:func:`locate_times`), with each time's segment and its T there (its stage's own)."""
    return _evaluate_on(tr, w, p, tr.timing_at(w, p), time)


def _evaluate_on(tr: Transcription, w: np.ndarray, p: np.ndarray, timing: np.ndarray, time) -> dict:
    time = np.asarray(time, dtype=float)
    n_states = max(layout.phase.n_states for layout in tr.layouts)
    x = np.zeros((n_states, len(time)))
    outputs = np.zeros((len(OUTPUTS), len(time)))
    T, at = np.zeros(len(time)), np.zeros(len(time), dtype=int)
    for index, inside, T_in, k, s in locate_on(tr, timing, time):
        layout = tr.layouts[index]
        function = mapped(interpolants(tr)[index], len(s))
        _, xs, out = function(s, layout.columns(w, k.astype(int)), k, w[: tr.n_head], p)
        x[: layout.phase.n_states, inside] = np.asarray(xs)
        outputs[:, inside] = np.asarray(out)
        T[inside], at[inside] = T_in, index
    return {"T": T, "x": x, "outputs": outputs, "segment": at}
