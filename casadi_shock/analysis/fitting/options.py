"""What a caller may tune of a fit (:class:`FitOptions`), as a frozen dataclass checked once
where it is made, and the checks the calibration's options share with it."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import TypeVar

from casadi_shock.errors import ProblemError
from casadi_shock.numerics.mesh import Collocation
from casadi_shock.solver.options import IpoptOptions

#: Half-width in T of the window around T_0 whose samples a fit or a calibration leaves out:
#: there the model's and the trace's jumps only meet at the optimum.
WINDOW = 0.02
#: A fitted origin (the snatch on the trace's clock) lies from the start's drag-only period plus
#: ORIGIN_SAMPLES samples before the trace's 0 (a snatch whose force is within the record's noise
#: shows where the canopy starts to fill) to ORIGIN_SAMPLES samples or ORIGIN_AFTER of the start's
#: t_f, whichever is longer, after it (a snatch found early in the noise): beyond, samples would
#: leave the misfit, or the model's start meet none.
ORIGIN_SAMPLES = 3
ORIGIN_AFTER = 0.02
#: A fitted area may wiggle more than the report's: the fit's default mesh is twice as fine.
FIT_COLLOCATION = Collocation(inflation_intervals=24)
#: IPOPT for the fits and the calibrations: no wall-time limit, 500 iterations.
ANALYSIS_IPOPT = IpoptOptions(tolerance=1e-10, max_iterations=500, max_wall_time=math.inf)
#: The largest unscaled constraint violation IPOPT accepts at a fit's or a calibration's optimum:
#: IPOPT's own default (its tolerance, ANALYSIS_IPOPT's, bounds the scaled violation already).
CONSTRAINT_TOLERANCE = 1e-4

Options = TypeVar("Options")


def check_kind(owner: str, name: str, value: object, kind: type) -> None:
    """Refuse a field that is not a ``kind``."""
    if not isinstance(value, kind):
        article = "an" if kind.__name__[0] in "AEIOU" else "a"
        raise ProblemError(f"{owner} {name} must be {article} {kind.__name__}, got {value!r}")


def check_whole(owner: str, name: str, value: object) -> int:
    """A positive whole number (numpy's too) as an int; ProblemError otherwise."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ProblemError(f"{owner} {name} must be a positive integer, got {value!r}")
    return int(value)


def check_positive(owner: str, name: str, value: object, most: float) -> float:
    """A positive number of at most ``most``, as a float; ProblemError otherwise."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0 < value <= most:
        raise ProblemError(f"{owner} {name} must be a positive number of at most {most:g}, got {value!r}")
    return float(value)


def check_window(owner: str, value: object) -> float:
    """A window's half-width in T, from 0 to less than 0.5, as a float; ProblemError otherwise."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0 <= value < 0.5:
        raise ProblemError(f"{owner} window must be a half-width in T from 0 to less than 0.5, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class FitOptions:
    """What a caller may tune of :func:`~casadi_shock.fit_area`.

    Attributes
    ----------
    ipopt
        IPOPT's stopping rules and printing for the fit's problems (the guide and the misfit).
    constraint_tolerance
        IPOPT's ``constr_viol_tol`` (not ``ipopt``'s tolerance): the largest unscaled violation
        of the collocation equations and the area's bounds it accepts.
    collocation
        The starting solve's mesh; refined where it fails its verification, the fit then uses
        the mesh that verified.
    regularisation
        Weight of the integral of a''(T)^2 over [T_0, 1], for high degrees (0: none).
    window
        Half-width in T of the window around T_0 left out of the fit.
    most_samples
        The most samples the misfit compares (a longer trace is averaged in runs).
    rounds
        The most misfit solves, each after assigning the samples to intervals at the last t_f.
    after_inflation
        Compare the samples past full inflation too, with the open canopy's phase run on to the
        trace's last sample; False: leave them out (the fit then ends at full inflation).
    fit_origin
        Fit where the snatch lies on the trace's clock too, near its 0 (ORIGIN_SAMPLES), for a
        trace whose origin was found from the record.
    """

    ipopt: IpoptOptions = ANALYSIS_IPOPT
    constraint_tolerance: float = CONSTRAINT_TOLERANCE
    collocation: Collocation = FIT_COLLOCATION
    regularisation: float = 0.0
    window: float = WINDOW
    most_samples: int = 400
    rounds: int = 5
    after_inflation: bool = True
    fit_origin: bool = False

    def __post_init__(self) -> None:
        check_kind("fit", "ipopt", self.ipopt, IpoptOptions)
        tolerance = check_positive("fit", "constraint_tolerance", self.constraint_tolerance, 1.0)
        object.__setattr__(self, "constraint_tolerance", tolerance)
        check_kind("fit", "collocation", self.collocation, Collocation)
        weight = self.regularisation
        if isinstance(weight, bool) or not isinstance(weight, numbers.Real) or not 0 <= weight < math.inf:
            raise ProblemError(f"fit regularisation must be a number >= 0, got {weight!r}")
        object.__setattr__(self, "regularisation", float(weight))
        object.__setattr__(self, "window", check_window("fit", self.window))
        object.__setattr__(self, "most_samples", check_whole("fit", "most_samples", self.most_samples))
        object.__setattr__(self, "rounds", check_whole("fit", "rounds", self.rounds))
        check_kind("fit", "after_inflation", self.after_inflation, bool)
        check_kind("fit", "fit_origin", self.fit_origin, bool)


def options_of(kind: type[Options], options: Options | None, caller: str, **given: object) -> Options:
    """A call's options: ``options`` (a ``kind``), or a ``kind`` of the keywords ``given`` that
    are not None; TypeError where both are given."""
    given = {name: value for name, value in given.items() if value is not None}
    if options is None:
        return kind(**given)
    if not isinstance(options, kind):
        raise TypeError(f"{caller}: options must be a {kind.__name__}, got {type(options).__name__}")
    if given:
        names = ", ".join(f"{name}=" for name in given)
        raise TypeError(f"{caller}: {names} and options= are both given; give the {kind.__name__} alone")
    return options
