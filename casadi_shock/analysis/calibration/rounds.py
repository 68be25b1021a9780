"""The rounds of a calibration's one IPOPT problem (:mod:`.problem`), and its numbers.

Every test's parameters are affine in the unknowns' values v, p_j = b_j + D_j v: masses, lengths,
angles and coefficients enter linearly, an altitude as its ICAO density (kg/m^3), turned back
into an altitude at the end (a least-squares estimate is invariant under the change).

A round keeps its start's intervals (the maximum's, the samples'). :func:`estimate` solves every
test again at the estimate with the verified solver and starts another round from there while
the maximum or a sample has left its interval, the verified t_f or F_max differ, or a trace's t_f
or origin stopped at the round's own bound (a quarter of an interval, so the assignment holds).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from casadi_shock.analysis.calibration.options import CalibrationOptions
from casadi_shock.analysis.calibration.problem import EXCURSION, NLP, TestShape, calibration_nlp
from casadi_shock.analysis.fitting import objectives
from casadi_shock.errors import SolverError, ipopt_failure
from casadi_shock.physics.parameters import SCALARS
from casadi_shock.problem import units
from casadi_shock.problem.atmosphere import isa_altitude, isa_density
from casadi_shock.problem.keys import parameter_derivative
from casadi_shock.problem.problem import Problem
from casadi_shock.solver.collocated import Collocated
from casadi_shock.solver.single import collocate_problem

#: The one problem's t_f and F_max must agree this closely with the verified solves'.
AGREEMENT = 1e-6
ALTITUDE = "deployment.altitude"
#: The unknown snatch instant of a test's trace on the trace's clock (s): model time t - origin.
ORIGIN = "origin"


@dataclass(frozen=True)
class Unknowns:
    """The vector of unknowns: each one's key, its index in every test (key -> index), bounds."""

    keys: list[str]
    slots: list[dict[str, int]]
    low: np.ndarray
    high: np.ndarray
    units: str

    def to_values(self, x: np.ndarray) -> np.ndarray:
        """The problem's values (an altitude in the problem's unit) -> the NLP's v (its density)."""
        return np.array([self._value(key, value) for key, value in zip(self.keys, x)])

    def from_values(self, v: np.ndarray) -> np.ndarray:
        metre = units.metres(1.0, self.units)
        return np.array(
            [isa_altitude(value) / metre if key == ALTITUDE else value for key, value in zip(self.keys, v)]
        )

    def _value(self, key: str, value: float) -> float:
        return isa_density(units.metres(value, self.units)) if key == ALTITUDE else float(value)


@dataclass(frozen=True)
class Test:
    """One test at the current estimate: its verified solve, measurements (what, measured, sigma,
    time), dp/dv of each unknown (index -> column), the window around T_0, and its trace's snatch
    on the trace's clock (``shift``; ``origin``: its unknown's index, None where not fitted)."""

    problem: Problem
    found: Collocated
    rows: list[tuple]
    columns: dict[int, np.ndarray]
    window: float
    shift: float = 0.0
    origin: int | None = None

    @classmethod
    def at(
        cls,
        problem: Problem,
        unknowns: Unknowns,
        slot: dict[str, int],
        x: np.ndarray,
        rows: list,
        window: float,
    ) -> Test:
        inputs = {key: index for key, index in slot.items() if key != ORIGIN}
        case = problem.with_values({key: float(x[index]) for key, index in inputs.items()})
        origin = slot.get(ORIGIN)
        shift = 0.0 if origin is None else float(x[origin])
        case, found = traced_solve(case, [t for what, _, _, t in rows if what == "trace"], shift)
        n = found.transcription.n_coefficients
        columns = {}
        for key, index in inputs.items():
            if key == ALTITUDE:  # the NLP's unknown is the density in kg/m^3
                column = np.zeros(found.p.size)
                column[SCALARS.index("density")] = units.density_from_si(1.0, unknowns.units)
            else:
                column = parameter_derivative(case, key, n)[1]
            columns[index] = column
        return cls(case, found, rows, columns, window, shift, origin)

    def trace(self) -> tuple[np.ndarray, np.ndarray, float] | None:
        samples = [(t, m, sigma) for what, m, sigma, t in self.rows if what == "trace"]
        if not samples:
            return None
        times, forces, sigmas = (np.array(c) for c in zip(*samples))
        return times, forces, float(sigmas[0])

    @functools.cached_property
    def timing(self) -> np.ndarray:
        """Every segment's span, scale and origin at the verified solve."""
        return self.found.transcription.timing_at(self.found.w, self.found.p)

    def assignment(self) -> np.ndarray | None:
        """Each trace sample's segment and interval at the verified solve (None: no trace)."""
        trace = self.trace()
        if trace is None:
            return None
        return objectives.assign(self.found.transcription, self.timing, trace[0] - self.shift, self.window)


def traced_solve(case: Problem, times: list[float], shift: float) -> tuple[Problem, Collocated]:
    """A test solved and verified: where it has a trace whose last sample (at ``times``' latest,
    on the trace's clock; snatch at ``shift``) lies past full inflation, run on to that sample,
    the open canopy's phase after the opening compared with the samples there."""
    found = collocate_problem(case)
    if times and max(times) - shift > found.full_inflation:
        case = case.with_until(max(times) - shift)
        found = collocate_problem(case, opening=found)
    return case, found


@dataclass
class _Round:
    """One round's problem, its numbers, and what is checked against the verified solves."""

    nlp: NLP
    parameters: np.ndarray
    x0: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    assignments: list
    own: np.ndarray  # the round's own bounds (-inf, inf where it has none)

    def solve(self) -> np.ndarray:
        n_g = self.nlp.solver.size1_out("g")
        found = self.nlp.solver(
            x0=self.x0, p=self.parameters, lbx=self.lbx, ubx=self.ubx, lbg=np.zeros(n_g), ubg=np.zeros(n_g)
        )
        return np.asarray(found["x"]).ravel()


def estimate(
    problems: list[Problem],
    unknowns: Unknowns,
    start: np.ndarray,
    rows: list[list],
    options: CalibrationOptions,
):
    """The unknowns (the problem's values) that minimise the weighted residuals, IPOPT's total
    iterations and its last status. :class:`Unsettled` where no round settles."""
    x, iterations, status, last, solution = start, 0, "", None, None
    for _ in range(options.rounds + 1):
        tests = [
            Test.at(p, unknowns, slot, x, r, options.window)
            for p, slot, r in zip(problems, unknowns.slots, rows)
        ]
        if last is not None and _settled(last, solution, tests):
            return x, iterations, status
        last = _round(tests, unknowns, x, options)
        solution = last.solve()
        stats = last.nlp.solver.stats()
        iterations += int(stats["iter_count"])
        status = stats["return_status"]
        if status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
            raise SolverError(f"the estimate did not converge: {ipopt_failure(stats)}")
        low, high = unknowns_low(unknowns), unknowns_high(unknowns)
        x = np.clip(
            unknowns.from_values(low + (high - low) * solution[: len(low)]), unknowns.low, unknowns.high
        )
    raise Unsettled(
        f"the estimate did not settle in {options.rounds} rounds (the force's maximum or the"
        " trace's samples kept leaving their collocation intervals)"
    )


class Unsettled(SolverError):
    """The rounds' estimates kept moving the maximum or the samples to other intervals."""


def unknowns_low(unknowns: Unknowns) -> np.ndarray:
    """The NLP's lower bounds of v (an altitude's upper bound gives its density's lower one)."""
    return np.minimum(unknowns.to_values(unknowns.low), unknowns.to_values(unknowns.high))


def unknowns_high(unknowns: Unknowns) -> np.ndarray:
    return np.maximum(unknowns.to_values(unknowns.low), unknowns.to_values(unknowns.high))


def _round(tests: list[Test], unknowns: Unknowns, x: np.ndarray, options: CalibrationOptions) -> _Round:
    """The problem of a round started at the verified solves ``tests`` of the estimate x, solved
    with the options' IPOPT settings."""
    low, high = unknowns_low(unknowns), unknowns_high(unknowns)
    v0 = unknowns.to_values(x)
    u0 = (v0 - low) / (high - low)
    shapes, parameters, assignments = [], [low, high - low, u0], []
    x0, lbx, ubx = [u0], [np.zeros(len(u0))], [np.ones(len(u0))]
    positions, offset = [], len(u0)
    own = np.full((2, len(u0) + sum(t.found.transcription.n_variables for t in tests)), np.inf)
    own[0] = -np.inf  # the round's own bounds (a trace's t_f and origin), beside the problem's
    for test in tests:
        found = test.found
        tr = found.transcription
        columns = tuple((i, tuple(int(r) for r in np.flatnonzero(c))) for i, c in test.columns.items())
        measures = tuple(what for what, *_ in test.rows if what != "trace")
        peak = None
        if "max_force" in measures:
            held_at = found.peak.s if found.peak_stage.held else None
            peak = (found.peak.phase, found.peak.interval, held_at)
            if held_at is None:
                positions.append(found.peak.s)
        assignment = test.assignment()
        assignments.append(assignment)
        slots = None if assignment is None else objectives.slots_for(tr, assignment)
        shape = TestShape(tr.structure, tr.collocation, columns, measures, peak, slots, test.origin)
        shapes.append(shape)
        base = found.p - sum(column * v0[i] for i, column in test.columns.items())
        parameters += [base, *(test.columns[i][list(rows)] for i, rows in columns)]
        parameters += [[m, sigma] for what, m, sigma, _ in test.rows if what != "trace"]
        if slots is not None:
            times, forces, sigma = test.trace()
            data = objectives.misfit_data(
                tr, slots, test.timing, times, forces, assignment, sigma, test.shift
            )
            parameters.append(data)
        x0.append(found.w)
        upper = np.full(tr.n_variables, np.inf)
        lower = -upper
        lower[: tr.n_stages] = 1e-3 * found.w[: tr.n_stages]
        if slots is not None:
            # A round moves the samples by about EXCURSION of an interval at most: each fill time
            # by that share of its stage's intervals, the origin by as much of the first t_f.
            share = EXCURSION / max(layout.intervals for layout in tr.layouts if layout.phase.fills)
            fills = found.w[: tr.n_stages]
            lower[: tr.n_stages], upper[: tr.n_stages] = fills * (1 - share), fills * (1 + share)
            own[:, offset : offset + tr.n_stages] = lower[: tr.n_stages], upper[: tr.n_stages]
            if test.origin is not None:
                reach = share * found.w[0] / (high[test.origin] - low[test.origin])
                for side, edge in ((0, u0[test.origin] - reach), (1, u0[test.origin] + reach)):
                    if 0 < edge < 1:
                        (lbx if side == 0 else ubx)[0][test.origin] = own[side, test.origin] = edge
        lbx.append(lower)
        ubx.append(upper)
        offset += tr.n_variables
    x0.append(np.array(positions))
    lbx.append(np.full(len(positions), -EXCURSION))
    ubx.append(np.full(len(positions), 1 + EXCURSION))
    return _Round(
        calibration_nlp(len(u0), tuple(shapes), options.ipopt, options.constraint_tolerance),
        np.concatenate([np.ravel(part) for part in parameters]),
        np.concatenate(x0),
        np.concatenate(lbx),
        np.concatenate(ubx),
        assignments,
        own,
    )


def _settled(last: _Round, solution: np.ndarray, tests: list[Test]) -> bool:
    """Do the verified solves at the estimate give the one problem's t_f and F_max, with the
    maximum and every sample still (about) in the interval each was assigned to, and no t_f or
    origin stopped at the round's own bound?"""
    values = np.asarray(last.nlp.measures(solution, last.parameters))
    reached = solution[: last.own.shape[1]]
    room = 1e-6 * np.maximum(np.abs(reached), 1e-12)
    if np.any(reached - last.own[0] < room) or np.any(last.own[1] - reached < room):
        return False  # stopped at a round's own bound: go on from there
    for j, test in enumerate(tests):
        tf, force, s = values[:, j]
        found = test.found
        if abs(tf / found.full_inflation - 1) > AGREEMENT:
            return False
        moved = not -EXCURSION < s < 1 + EXCURSION
        if np.isfinite(force) and (abs(force / found.peak.force - 1) > AGREEMENT or moved):
            return False
        assignment = last.assignments[j]
        if assignment is not None:
            times = test.trace()[0] - test.shift
            now = test.assignment()
            if not np.array_equal(now[:, 0] >= 0, assignment[:, 0] >= 0):
                return False
            if objectives.excursion(found.transcription, test.timing, times, assignment) >= EXCURSION:
                return False
    return True
