"""An opening as a chain of stages and their segments (docs/explanation/model.md: reefed stages,
after full inflation).

Every inflation stage has its own T_i = (t - t_start,i) / t_f,i and continuity equation. A reefed
stage is cut at T_r, where its skirt (Eq 18) reaches the line's circle d_r = L_r / pi, into a free
and a taut segment (the integrands have a kink there).

The staged parameter vector is the unreefed one (:class:`Parameters`) followed, per reefing line,
by L_r, k_r, t_c and the padded area and inflow coefficients of the stage that ends at that line
(zeros where its defaults are used), and last, where the open canopy's phase follows the last
inflation, the time from snatch at which it ends. Which stage functions are given, whether the
canopy is tethered and whether the open phase follows is its :class:`Structure`: each structure
has its own Functions.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from casadi_shock.memo import built
from casadi_shock.physics import equations
from casadi_shock.physics.parameters import Parameters, vector_size
from casadi_shock.physics.phases import OUTPUTS, Phase, phases

#: A reefing line's scalars, in vector order; its area and inflow coefficients follow them.
LINE_SCALARS = ("line_length", "area_ratio", "cutter_time")
#: Segment kinds: the drag-only period, a reefed inflation before and after its skirt meets the
#: line, the reefed hold, the last inflation (the unreefed opening's, or the disreef stage's), and
#: the open canopy after it.
KINDS = ("drag_only", "free", "taut", "hold", "inflation", "open")


@dataclass(frozen=True)
class Structure:
    """What makes two staged cases need different Functions.

    Attributes
    ----------
    n_coefficients
        Length of every padded polynomial.
    given
        Per reefing line: (area given, inflow given) for the stage that ends at it.
    final_given
        The last stage's functions are the unreefed vector's own polynomials (no combination).
    tethered
        A canopy held in a stream of constant speed.
    taut_at_start
        Per reefing line: the skirt is on the line from the start of its stage's inflation (Eq 18's
        d >= d_r there), so the free segment has no length.
    after
        The open canopy's phase follows the last inflation, up to the time the vector ends with.
    """

    n_coefficients: int
    given: tuple[tuple[bool, bool], ...]
    final_given: bool = False
    tethered: bool = False
    taut_at_start: tuple[bool, ...] = ()
    after: bool = False

    @classmethod
    def unreefed(cls, n_coefficients: int, tethered: bool = False, after: bool = False) -> Structure:
        """The structure of an unreefed opening: the drag-only period and one inflation, and the
        open canopy's phase ``after`` it."""
        return cls(int(n_coefficients), (), final_given=True, tethered=bool(tethered), after=bool(after))

    @property
    def chained(self) -> bool:
        """More than the report's two phases: reefing lines, or the phase after full inflation."""
        return bool(self.given) or self.after

    def taut_from_start(self, line: int) -> bool:
        return bool(self.taut_at_start[line]) if self.taut_at_start else False

    @property
    def n_lines(self) -> int:
        return len(self.given)

    @property
    def line_size(self) -> int:
        return len(LINE_SCALARS) + 2 * self.n_coefficients

    @property
    def size(self) -> int:
        """The length of the staged parameter vector."""
        return vector_size(self.n_coefficients) + self.n_lines * self.line_size + int(self.after)

    @property
    def until_index(self) -> int:
        """Where the open phase's end (s from snatch) lies in the staged vector."""
        if not self.after:
            raise ValueError("this opening has no phase after full inflation")
        return self.size - 1

    def line_index(self, line: int, name: str, k: int = 0) -> int:
        """Where a line's scalar (``LINE_SCALARS``) or coefficient k of its "area" or "inflow"
        lies in the staged vector (lines from 0)."""
        start = vector_size(self.n_coefficients) + line * self.line_size
        if name in LINE_SCALARS:
            return start + LINE_SCALARS.index(name)
        return start + len(LINE_SCALARS) + (0 if name == "area" else self.n_coefficients) + k


@dataclass(frozen=True)
class Line:
    """One reefing line's numbers (floats, or symbols of the staged vector)."""

    line_length: Any
    area_ratio: Any
    cutter_time: Any
    area: Any = None  # the coefficients of the stage that ends at this line, None: defaults
    inflow: Any = None

    @property
    def diameter(self) -> Any:
        """d_r = L_r / pi."""
        return equations.reefed_diameter(self.line_length)


def staged_vector(
    params: Parameters, lines: tuple[Line, ...], n_coefficients: int, until: float | None = None
) -> np.ndarray:
    """The staged parameter vector: the unreefed one, then each line's numbers, then ``until``
    (s from snatch) where the open phase follows."""
    out = [params.vector(n_coefficients)]
    for line in lines:
        out.append([float(getattr(line, name)) for name in LINE_SCALARS])
        for coefficients in (line.area, line.inflow):
            padded = np.zeros(n_coefficients)
            if coefficients is not None:
                padded[: len(coefficients)] = coefficients
            out.append(padded)
    if until is not None:
        out.append([float(until)])
    return np.concatenate(out)


@dataclass(frozen=True)
class Symbols:
    """The staged vector's symbols, as the unreefed Parameters, the lines and the open phase's end."""

    P: Parameters
    lines: tuple[Line, ...]
    p: ca.SX
    until: Any = None


def symbols(structure: Structure) -> Symbols:
    n = structure.n_coefficients
    p = ca.SX.sym("p", structure.size)
    P = Parameters.of_column(p, n)
    lines = []
    for i in range(structure.n_lines):
        at = functools.partial(structure.line_index, i)
        lines.append(
            Line(
                *(p[at(name)] for name in LINE_SCALARS),
                area=p[at("area") : at("area") + n],
                inflow=p[at("inflow") : at("inflow") + n],
            )
        )
    return Symbols(P, tuple(lines), p, p[structure.until_index] if structure.after else None)


def stage_area(structure: Structure, S: Symbols, stage: int, T: Any) -> Any:
    """a_i(T) of stage ``stage`` (0 the first, n_lines the disreef): given, or the package's default."""
    P, lines, last = S.P, S.lines, structure.n_lines
    if stage == last:
        if structure.final_given:
            return equations.area_ratio(P, T)
        return equations.later_stage_area(P, lines[-1].area_ratio, P.steady_area_ratio, T)
    if structure.given[stage][0]:
        return equations.polynomial(lines[stage].area, T)
    if stage == 0:
        return equations.first_stage_area(P, lines[0].area_ratio, T)
    return equations.later_stage_area(P, lines[stage - 1].area_ratio, lines[stage].area_ratio, T)


def stage_inflow(structure: Structure, S: Symbols, stage: int, T: Any) -> Any:
    """b_i(T) of a stage: given, or the package's default (b for the first, b(tau) after a cut)."""
    P, last = S.P, structure.n_lines
    if stage == last:
        if structure.final_given:
            return equations.inflow_ratio(P, T)
        return equations.later_stage_inflow(P, T)
    if structure.given[stage][1]:
        return equations.polynomial(S.lines[stage].inflow, T)
    if stage == 0:
        return equations.inflow_ratio(P, T)
    return equations.later_stage_inflow(P, T)


def start_area(structure: Structure, S: Symbols, stage: int) -> Any:
    """The area ratio at the start of a stage's inflation: a_1(T_0) for the first, the previous
    line's k_r after a cut."""
    if stage == 0:
        return stage_area(structure, S, 0, S.P.drag_only_until)
    return S.lines[stage - 1].area_ratio


def volume_to_fill(structure: Structure, S: Symbols, stage: int) -> Any:
    """The left side of a stage's continuity equation (docs/explanation/model.md, reefed stages)."""
    if not structure.n_lines:
        return equations.volume_to_fill(S.P)
    if stage == structure.n_lines:
        return equations.disreef_volume_to_fill(S.P, S.lines[-1].area_ratio)
    line = S.lines[stage]
    return equations.reefed_volume_to_fill(
        S.P, start_area(structure, S, stage), line.area_ratio, line.diameter
    )


def inflation_start(structure: Structure, S: Symbols, stage: int) -> Any:
    """Where a stage's inflation begins in its own T: T_0 for the first, 0 after a cut."""
    return S.P.drag_only_until if stage == 0 else 0.0


def segment_span(segment: Phase, drag_only_until: Any, kinks: Any) -> tuple[Any, Any]:
    """A segment's span in its stage's T (numbers or symbols), ``kinks`` the stages' T_r."""
    start = drag_only_until if segment.stage == 0 else 0.0
    if segment.kind == "drag_only":
        return 0.0, drag_only_until
    if segment.kind == "free":
        return start, kinks[segment.stage]
    if segment.kind == "taut":
        return kinks[segment.stage], 1.0
    if segment.kind in ("hold", "open"):
        return 0.0, 1.0
    return start, 1.0


def segment_kinds(n_lines: int, after: bool = False) -> tuple[tuple[str, int], ...]:
    """The segments of an opening with ``n_lines`` reefing lines (and the open phase ``after``
    its last inflation), in time order."""
    out: list[tuple[str, int]] = [("drag_only", 0)]
    for stage in range(n_lines):
        out += [("free", stage), ("taut", stage), ("hold", stage)]
    out.append(("inflation", n_lines))
    if after:
        out.append(("open", n_lines))
    return tuple(out)


@built(64)
def segments(structure: Structure) -> tuple[Phase, ...]:
    """Every segment's Functions, in time order: the unreefed phases where the chain is theirs."""
    if not structure.chained:
        return phases(structure.n_coefficients, structure.tethered)
    S = symbols(structure)
    kinds = segment_kinds(structure.n_lines, structure.after)
    return tuple(_segment(structure, S, kind, stage) for kind, stage in kinds)


def _segment(structure: Structure, S: Symbols, kind: str, stage: int) -> Phase:
    P, p = S.P, S.p
    T, scale = ca.SX.sym("T"), ca.SX.sym("scale")
    base = vector_size(structure.n_coefficients)
    if kind == "drag_only" or (kind == "inflation" and not structure.n_lines):
        # the report's own phases, on the head of the vector
        phase = phases(structure.n_coefficients, structure.tethered)[kind == "inflation"]
        x = ca.SX.sym("x", phase.n_states)
        rates = phase.rates(T, x, scale, p[:base])
        outputs = phase.outputs(T, x, scale, p[:base])
        return _built(kind, stage, T, x, scale, p, rates, outputs)
    if kind == "hold":
        line = S.lines[stage]
        a, added_mass_rate, skirt = line.area_ratio, 0.0, line.diameter
        x = ca.SX.sym("x", 2)
    elif kind == "open":  # the last inflation's state at T = 1 kept, its air no longer growing
        a, added_mass_rate = stage_area(structure, S, stage, 1.0), 0.0
        skirt = equations.inlet_diameter(P, equations.projected_diameter(P, a))
        x = ca.SX.sym("x", 2)
    else:
        a = stage_area(structure, S, stage, T)
        added_mass_rate = ca.jacobian(equations.included_mass(P, a) + equations.apparent_mass(P, a), T)
        Dp = equations.projected_diameter(P, a)
        skirt = S.lines[stage].diameter if kind == "taut" else equations.inlet_diameter(P, Dp)
        x = ca.SX.sym("x", 3)
    v, theta = x[0], x[1]
    dv_dt, dtheta_dt = equations.inflation_rates(P, v, theta, a, added_mass_rate, scale)
    force = equations.opening_force(P, theta, dv_dt)
    motion = [scale * dv_dt, scale * dtheta_dt]
    if structure.tethered:
        motion = [0, 0]
        drag_area = equations.inflation_drag_area(P, a)
        force = equations.tethered_force(P, v, drag_area, added_mass_rate, scale)
    if x.shape[0] == 3:
        flow = equations.inflow_through(skirt, stage_inflow(structure, S, stage, T), v)
        motion.append(scale * flow / volume_to_fill(structure, S, stage))
    Dp = equations.projected_diameter(P, a)
    outputs = ca.vertcat(
        force,
        equations.included_mass(P, a),
        equations.apparent_mass(P, a),
        equations.skirt_volume(P, Dp, skirt),
        skirt,
    )
    return _built(kind, stage, T, x, scale, p, ca.vertcat(*motion), outputs)


def _built(kind, stage, T, x, scale, p, rates, outputs) -> Phase:
    args = [T, x, scale, p]
    return Phase(
        name=f"{kind}_{stage}",
        span=None,
        kind=kind,
        stage=stage,
        n_states=x.shape[0],
        rates=ca.Function(f"rates_{kind}_{stage}", args, [rates]),
        outputs=ca.Function(f"outputs_{kind}_{stage}", args, [outputs]),
    )


@built(64)
def stage_geometry(structure: Structure) -> ca.Function:
    """(T, p) -> per reefed stage: Eq 18's inlet diameter along a_i minus d_r, and the frustum
    margin with the skirt on the line; then per stage (the disreef last): a_i, b_i, Eq 18's inlet
    area, the continuity volume and the inflation's start in T. For the checks and the guess."""
    S = symbols(structure)
    T = ca.SX.sym("T")
    out = []
    for stage in range(structure.n_lines):
        a = stage_area(structure, S, stage, T)
        Dp = equations.projected_diameter(S.P, a)
        line = S.lines[stage]
        out += [
            equations.inlet_diameter(S.P, Dp) - line.diameter,
            equations.frustum_margin(S.P, Dp, line.diameter),
        ]
    for stage in range(structure.n_lines + 1):
        a = stage_area(structure, S, stage, T)
        Dp = equations.projected_diameter(S.P, a)
        out += [
            a,
            stage_inflow(structure, S, stage, T),
            equations.inflow_through(equations.inlet_diameter(S.P, Dp), 1.0, 1.0),
            volume_to_fill(structure, S, stage),
            inflation_start(structure, S, stage),
        ]
    return ca.Function("stage_geometry", [T, S.p], [ca.vertcat(*out)])


__all__ = ["OUTPUTS", "Structure", "Line", "segments", "staged_vector", "symbols"]
