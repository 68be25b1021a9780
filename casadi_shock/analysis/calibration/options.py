"""What a caller may tune of a calibration (:class:`CalibrationOptions`), as a frozen dataclass
checked once where it is made."""

from __future__ import annotations

import numbers
from dataclasses import dataclass

from casadi_shock.analysis.fitting.options import (
    ANALYSIS_IPOPT,
    CONSTRAINT_TOLERANCE,
    WINDOW,
    check_kind,
    check_positive,
    check_whole,
    check_window,
)
from casadi_shock.errors import ProblemError
from casadi_shock.solver.options import IpoptOptions

METHODS = ("ipopt", "least-squares")


@dataclass(frozen=True)
class CalibrationOptions:
    """What a caller may tune of :func:`~casadi_shock.calibrate`.

    Attributes
    ----------
    ipopt
        IPOPT's stopping rules and printing for the ``ipopt`` method's one problem.
    constraint_tolerance
        IPOPT's ``constr_viol_tol`` (not ``ipopt``'s tolerance): the largest unscaled violation
        of the tests' collocation equations it accepts.
    uncertainty
        The measurements' standard deviation as a share of the measured F_max, t_f or trace peak.
    method
        ``ipopt`` (one IPOPT problem) or ``least-squares`` (a trust-region search on the verified
        solves); None: ``ipopt``, then ``least-squares`` where it does not settle.
    rounds
        The most solves of the ``ipopt`` method's problem, each from the last verified solves.
    window
        Half-width in T of the window around T_0 whose trace samples do not count.
    """

    ipopt: IpoptOptions = ANALYSIS_IPOPT
    constraint_tolerance: float = CONSTRAINT_TOLERANCE
    uncertainty: float = 0.05
    method: str | None = None
    rounds: int = 12
    window: float = WINDOW

    def __post_init__(self) -> None:
        check_kind("calibration", "ipopt", self.ipopt, IpoptOptions)
        tolerance = check_positive("calibration", "constraint_tolerance", self.constraint_tolerance, 1.0)
        object.__setattr__(self, "constraint_tolerance", tolerance)
        share = self.uncertainty
        if isinstance(share, bool) or not isinstance(share, numbers.Real) or not 0 < share < 1:
            raise ProblemError(f"calibration uncertainty must be a share in (0, 1), got {share!r}")
        object.__setattr__(self, "uncertainty", float(share))
        if self.method is not None and self.method not in METHODS:
            raise ProblemError(
                f"calibration method must be one of {', '.join(METHODS)} (or None), got {self.method!r}"
            )
        object.__setattr__(self, "rounds", check_whole("calibration", "rounds", self.rounds))
        object.__setattr__(self, "window", check_window("calibration", self.window))
