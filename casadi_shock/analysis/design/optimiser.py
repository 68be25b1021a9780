"""Design: inputs chosen within bounds to minimise or maximise a result, in one IPOPT problem
(:mod:`.problem`) whose every fill time is a decision variable too.

Each round builds the problem at a verified solve (the start's, then the last design's): its
maxima's intervals, its mesh and its p = b + D v. The design IPOPT finds is solved again by the
ordinary verified solve; while that solve's results differ from the optimiser's (a maximum that
moved to another interval, a mesh the design's solve refined), another round starts there.
"""

from __future__ import annotations

import numpy as np

from casadi_shock.analysis.calibration import rounds
from casadi_shock.analysis.design import checks
from casadi_shock.analysis.design import problem as design_problem
from casadi_shock.analysis.design.result import Design, Multiplier, result_value
from casadi_shock.analysis.fitting.options import ANALYSIS_IPOPT, WINDOW
from casadi_shock.errors import ProblemError, SolverError, did_you_mean, ipopt_failure
from casadi_shock.problem import units as unit_systems
from casadi_shock.problem.catalogue import input_unit
from casadi_shock.problem.files import as_problem
from casadi_shock.solver.single import solution_of
from casadi_shock.solver.solution import stage_key, stage_results

#: The optimiser's results must agree this closely (relative) with the design's verified solve.
AGREEMENT = 1e-6
#: The most rounds (a problem built at a verified solve, solved, verified).
ROUNDS = 5
#: A bounded force maximum's multiplier (of the scaled problem) above this is an active bound's.
ACTIVE = 1e-6
#: Results of every opening; a reefed one's stages add ``<stage>.max_force`` and
#: ``<stage>.filling_time``.
RESULTS = ("max_force", "time_of_max_force", "filling_time", "final_velocity", "descent_speed")


def optimise(
    problem, choose: dict, minimise: str | None = None, maximise: str | None = None, subject_to=None
):
    """Choose inputs within bounds that minimise (or maximise) a result, subject to bounds on
    others, in one IPOPT problem with the opening's collocation equations and every Eq 27 as
    constraints.

    Parameters
    ----------
    problem
        The case, or the path of its problem file; its values of the chosen inputs are the start
        (held inside their bounds).
    choose
        Input key -> (low, high), any key :func:`~casadi_shock.sensitivities` knows.
    minimise, maximise
        One result's name: ``max_force`` (the whole opening's, an epigraph over every
        collocation point and the force's jumps), ``time_of_max_force``, a reefed stage's
        ``<stage>.max_force`` or ``<stage>.filling_time``, ``filling_time``,
        ``final_velocity`` or ``descent_speed`` (the steady descent speed under the open
        canopy), or a chosen input. A force maximum can be minimised only.
    subject_to
        Result name -> (low, high), either side None; a force maximum takes an upper bound only.

    Returns
    -------
    Design
        A local optimum, verified by an ordinary solve.

    Raises
    ------
    ProblemError
        An unknown key or result, empty or inverted bounds, a bound that makes no valid case.
    SolverError
        IPOPT found no design, or a constraint no choice within the bounds meets (with the
        closest value reached).
    """
    problem = as_problem(problem)
    goal, sign = checks.goal_of(minimise, maximise)
    keys, low, high = checks.choices_of(problem, choose)
    limits = checks.limits_of(subject_to)
    start_values = np.array(
        [checks.inside(problem.value(key), lo, hi) for key, lo, hi in zip(keys, low, high)]
    )
    start = checks.solved(problem, keys, start_values, "the start")
    known = [*RESULTS, *_stage_results(start)]
    if goal in keys and goal == rounds.ALTITUDE:
        raise ProblemError(f"optimise: {goal} is chosen through its density: it cannot be the objective")
    for name in [goal, *limits] if goal not in keys else limits:
        if name not in known:
            raise ProblemError(
                f"optimise: unknown result {name!r}{did_you_mean(name, [*known, *keys])}; results:"
                f" {', '.join(known)}, or a chosen input to minimise or maximise"
            )
    if is_maximum(goal) and sign < 0:
        raise ProblemError(f"optimise: {goal} can be minimised or bounded above, not maximised")
    for name, (lo, _) in limits.items():
        if is_maximum(name) and lo is not None:
            raise ProblemError(f"optimise: {name} takes an upper bound only (subject_to {name}=(None, high))")
    checks.check_bounds(problem, keys, low, high, start_values)
    unknowns = rounds.Unknowns(keys, [{key: i for i, key in enumerate(keys)}], low, high, problem.units)
    optima, best, failure = [], None, None
    for x0 in _starts(start_values, low, high):
        try:
            found = _descend(problem, unknowns, x0, goal, sign, limits)
        except SolverError as error:
            optima.append((dict(zip(keys, map(float, x0))), None))
            failure = failure or error
            continue
        optima.append((dict(zip(keys, map(float, x0))), found[1]))
        if best is None or sign * found[1] < sign * best[1]:
            best = found
    if best is None:
        raise failure
    x, value, design, status, found_rounds, multipliers = best
    values = dict(zip(keys, map(float, x)))
    return Design(
        values,
        design,
        (goal, sign > 0, value, _unit(goal, keys, problem.units)),
        multipliers,
        start,
        status,
        found_rounds,
        optima,
        problem.units,
        _objective(goal, keys, start_values, start),
        problem.with_values(values),
    )


def _objective(goal: str, keys: list[str], x: np.ndarray, solution) -> float:
    """The objective's value at inputs x, whose verified solve is ``solution``."""
    return float(x[keys.index(goal)]) if goal in keys else result_value(solution, goal)


def _unit(goal: str, keys: list[str], units: str) -> str:
    """The objective's unit: a chosen input's, or a result's."""
    return input_unit(goal, units) if goal in keys else unit_systems.result_unit(goal, units)


def _starts(given: np.ndarray, low: np.ndarray, high: np.ndarray) -> list[np.ndarray]:
    """Where the search starts: the problem's own values, and the centre of the bounds where it
    lies elsewhere (by a tenth of their width)."""
    centre = (low + high) / 2
    return [given] if np.all(np.abs(centre - given) < 0.1 * (high - low)) else [given, centre]


def _descend(problem, unknowns, x, goal: str, sign: int, limits):
    """Rounds from one start until the optimiser's results and the design's verified solve agree:
    (the inputs, the objective, the design's solution, IPOPT's status, rounds, multipliers)."""
    keys = unknowns.keys
    for found_rounds in range(1, ROUNDS + 1):
        x, status, nlp_values, names, multipliers, free = _round(problem, unknowns, x, goal, sign, limits)
        design = checks.solved(problem, keys, x, "the design")
        if free and _agree(design, names, nlp_values, goal, limits):
            break
    else:
        raise SolverError(
            f"optimise: the optimiser's results and the design's verified solve did not agree in {ROUNDS}"
            " rounds (a force maximum kept moving between intervals)"
        )
    _check_limits(design, limits)
    value = _objective(goal, keys, x, design)
    return x, value, design, status, found_rounds, multipliers


def is_maximum(name: str) -> bool:
    """Is a result a force maximum (the opening's or a stage's), not the time of one?"""
    return name == "max_force" or name.endswith(".max_force")


def _agree(design, names, nlp_values, goal: str, limits) -> bool:
    """Do the design's verified results agree with the optimiser's: each result it holds, and each
    bounded force maximum at or below its bound (the optimiser's is the bound itself)?"""
    for name, value in zip(names, nlp_values):
        if name != goal and name not in limits:  # a maximum kept for its time alone
            continue
        verified = result_value(design, name)
        if is_maximum(name) and name != goal:
            if verified > limits[name][1] * (1 + AGREEMENT):
                return False
        elif abs(verified - value) > AGREEMENT * max(abs(verified), 1e-12):
            return False
    return True


def _stage_results(solution) -> list[str]:
    """The stages' results a design may ask for: each one's fill time and force maximum."""
    return [name for name in stage_results(solution.stages) if not name.endswith(".time_of_max_force")]


def _check_limits(design, limits) -> None:
    _unreachable({name: result_value(design, name) for name in limits}, limits, design.units)


def _unreachable(values: dict[str, float], limits, units: str) -> None:
    """SolverError naming the first limit the values do not meet, and the value reached."""
    for name, (lo, hi) in limits.items():
        value = values[name]
        room = AGREEMENT * max(abs(value), 1e-12)
        if (lo is not None and value < lo - room) or (hi is not None and value > hi + room):
            side, bound = (">=", lo) if lo is not None and value < lo else ("<=", hi)
            unit = unit_systems.result_unit(name, units)
            raise SolverError(
                f"optimise: no choice within the bounds meets {name} {side} {bound:g} {unit}:"
                f" the closest reached is {value:.6g} {unit}"
            )


def _round(problem, unknowns, x, goal, sign, limits):
    """One round: the problem built at the verified solve of x, solved; returns the design's
    inputs, IPOPT's status, the optimiser's values of the results it holds and their names, the
    active bounds' multipliers, and whether every maximum's position ended in its own interval."""
    m = len(unknowns.keys)
    test = rounds.Test.at(problem, unknowns, unknowns.slots[0], x, [], WINDOW)
    found, tr = test.found, test.found.transcription
    v0 = unknowns.to_values(x)
    low_v, high_v = rounds.unknowns_low(unknowns), rounds.unknowns_high(unknowns)
    width = high_v - low_v
    columns, q = _affine(found.p, test.columns, v0)
    maxima = _maxima(found, goal, limits)
    results = tuple(name for name in limits if not is_maximum(name))
    heads = {f"{stage_key(s)}.filling_time": tr.segments[s.segments[-1]].stage for s in found.stages}
    chosen = goal in unknowns.keys
    objective = unknowns.keys.index(goal) if chosen else goal
    nlp = design_problem.design_nlp(
        tr, columns, maxima, results, heads, objective, ANALYSIS_IPOPT.nlpsol(mu_init=1e-4, acceptable_iter=0)
    )
    force_scale = found.peak_stage.max_force
    start_value = x[objective] if chosen else result_value(solution_of(found, problem.units), goal)
    scale = sign / max(abs(start_value), 1e-12)
    pi = np.concatenate([low_v, width, q, [force_scale, scale]])
    s0 = [maximum.s for maximum in maxima if maximum.s is not None]
    z0 = [_stage(found, maximum.name).max_force / force_scale for maximum in maxima]
    x0 = np.concatenate([(v0 - low_v) / width, found.w, z0, s0])
    lbx, ubx = design_problem.bounds_of(tr, m, found.w, len(maxima), len(s0))
    for index, maximum in enumerate(maxima):
        if maximum.name != goal and maximum.name in limits:  # the force at or below its bound
            lbx[m + tr.n_variables + index] = ubx[m + tr.n_variables + index] = (
                limits[maximum.name][1] / force_scale
            )
        x0[m + tr.n_variables + index] = min(x0[m + tr.n_variables + index], ubx[m + tr.n_variables + index])
    lbg, ubg = _constraint_bounds(nlp.kinds, results, limits)
    found_x = nlp.solver(x0=x0, p=pi, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    stats = nlp.solver.stats()
    xs = np.asarray(found_x["x"]).ravel()
    if not stats["success"]:
        if stats["return_status"] == "Infeasible_Problem_Detected" and limits:
            _unreachable(dict(zip(nlp.names, np.asarray(nlp.results(xs, pi)).ravel())), limits, problem.units)
        raise SolverError(f"optimise: the design did not converge: {ipopt_failure(stats)}")
    values = np.clip(unknowns.from_values(low_v + width * xs[:m]), unknowns.low, unknowns.high)
    nlp_values = np.asarray(nlp.results(xs, pi)).ravel()
    prices = Prices(problem.units, _unit(goal, unknowns.keys, problem.units), scale)
    lam_x, lam_g = np.asarray(found_x["lam_x"]).ravel(), np.asarray(found_x["lam_g"]).ravel()
    multipliers = prices.of_inputs(unknowns, xs[:m], lam_x[:m], width)
    for index, maximum in enumerate(maxima):
        row = m + tr.n_variables + index
        if maximum.name != goal and maximum.name in limits and abs(lam_x[row]) > ACTIVE:
            multipliers[f"{maximum.name}.high"] = prices.of(lam_x[row] / force_scale, maximum.name)
    for r, name in enumerate(results):
        at, value = np.flatnonzero(nlp.kinds == design_problem.RESULT + r)[0], nlp_values[r]
        for side, limit in zip(("low", "high"), limits[name]):
            if limit is not None and abs(value - limit) <= AGREEMENT * max(abs(limit), 1e-12):
                multipliers[f"{name}.{side}"] = prices.of(lam_g[at], name)
    first = m + tr.n_variables + len(maxima)  # where the maxima's positions start
    positions = xs[first:]
    # a maximum outside its interval is on the neighbour's polynomial extrapolated: its value
    # agrees, its derivatives (the prices) do not, and at the edge of its reach it stopped the
    # search; go on from the verified solve, where the maximum is in its own interval
    held = bool(np.any((positions < -1e-9) | (positions > 1 + 1e-9)))
    status = stats["return_status"] + (" (a force maximum outside its interval)" if held else "")
    return values, status, nlp_values, nlp.names, multipliers, not held


def _affine(p: np.ndarray, derivatives: dict[int, np.ndarray], v0: np.ndarray):
    """The case's p = b + D v at the inputs' values v0 (``derivatives``: D's column of each), as
    ``case_function`` takes it: every input moving every row of p (D dense), and b then D."""
    D = np.column_stack([derivatives[i] for i in range(len(v0))])
    columns = tuple((i, tuple(range(len(p)))) for i in range(len(v0)))
    return columns, np.concatenate([p - D @ v0, *D.T])


class Prices:
    """d objective / d bound from IPOPT's multipliers: CasADi's lam is d f / d (constraint) with
    the sign that makes grad f + lam = 0, so a bound's price is -lam over the objective's scale."""

    def __init__(self, units: str, goal_unit: str, scale: float) -> None:
        self.units, self.goal_unit, self.scale = units, goal_unit, scale

    def of(self, lam: float, bounded: str, unit: str | None = None) -> Multiplier:
        unit = unit or unit_systems.result_unit(bounded, self.units)
        return Multiplier(-lam / self.scale, unit_systems.per(self.goal_unit, unit))

    def of_inputs(self, unknowns, u: np.ndarray, lam: np.ndarray, width: np.ndarray) -> dict[str, Multiplier]:
        """The active bounds of the chosen inputs (u at 0 or 1), each in the input's unit (an
        altitude through the density's derivative at its bound)."""
        out = {}
        for i, key in enumerate(unknowns.keys):
            for side, at in ((0.0, u[i] <= 1e-6), (1.0, u[i] >= 1 - 1e-6)):
                if not at:
                    continue
                v = rounds.unknowns_low(unknowns)[i] + width[i] * side
                bound = float(unknowns.from_values(_with(unknowns, i, v))[i])
                name = "low" if abs(bound - unknowns.low[i]) <= abs(bound - unknowns.high[i]) else "high"
                step = 1e-6 * max(abs(bound), 1.0)
                ahead = unknowns.to_values(_with(unknowns, i, bound + step, values=False))[i]
                slope = (ahead - v) / step
                price = self.of(lam[i] / width[i], key, input_unit(key, self.units))
                out[f"{key}.{name}"] = Multiplier(price.value * slope, price.unit)
        return out


def _with(unknowns, i: int, value: float, values: bool = True) -> np.ndarray:
    """The unknowns' lows (as values, or as the problem's inputs) with entry i set to ``value``."""
    out = rounds.unknowns_low(unknowns).copy() if values else unknowns.low.astype(float).copy()
    out[i] = value
    return out


def _stage(found, name: str):
    """The verified solve's stage of a force maximum's name (the opening's: the largest)."""
    if name == "max_force":
        return found.peak_stage
    return next(stage for stage in found.stages if stage_key(stage) == name.partition(".")[0])


def _maxima(found, goal: str, limits) -> tuple:
    """The force maxima the design asks for, where the verified solve has them."""
    asked = [goal, *limits]
    if "time_of_max_force" in asked:  # the time of the opening's maximum: its position's
        asked.append("max_force")
    names = [name for name in dict.fromkeys(asked) if is_maximum(name)]
    out = []
    for name in names:
        stage = _stage(found, name)
        segments = tuple(range(len(found.transcription.segments))) if name == "max_force" else stage.segments
        s = None if stage.held else float(stage.s)
        out.append(design_problem.Maximum(name, segments, stage.segment, stage.interval, s, float(stage.s)))
    return tuple(out)


def _constraint_bounds(kinds: np.ndarray, results: tuple[str, ...], limits) -> tuple[np.ndarray, np.ndarray]:
    lbg = np.where(kinds == design_problem.EQUAL, 0.0, -np.inf)
    ubg = np.zeros(kinds.size)
    for r, name in enumerate(results):
        lo, hi = limits[name]
        row = kinds == design_problem.RESULT + r
        lbg[row] = -np.inf if lo is None else lo
        ubg[row] = np.inf if hi is None else hi
    return lbg, ubg
