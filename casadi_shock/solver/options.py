"""What a caller may tune of a solve, as frozen dataclasses checked once where they are made.

:class:`SolveOptions` groups them for :func:`casadi_shock.solve`, the batch solvers and the
studies; :class:`IpoptOptions` serves the fits and calibrations too.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, replace

from casadi_shock.errors import ProblemError


def _positive(owner: str, name: str, value: object, integer: bool = False, most: float = math.inf) -> None:
    """Refuse a value that is not a positive (integer) number of at most ``most``."""
    kind = numbers.Integral if integer else numbers.Real
    if isinstance(value, bool) or not isinstance(value, kind) or not 0 < value <= most:
        what = "a positive integer" if integer else "a positive number"
        limit = f" of at most {most:g}" if math.isfinite(most) else ""
        raise ProblemError(f"{owner} {name} must be {what}{limit}, got {value!r}")


@dataclass(frozen=True)
class IpoptOptions:
    """IPOPT's stopping rules and printing.

    Attributes
    ----------
    tolerance
        IPOPT's ``tol`` and ``constr_viol_tol``.
    max_iterations
        IPOPT's ``max_iter``.
    max_wall_time
        Seconds IPOPT may take on one solve (s).
    verbose
        Let IPOPT print its iterations and CasADi its timings and evaluation warnings.
    """

    tolerance: float = 1e-10
    max_iterations: int = 100
    max_wall_time: float = 20.0
    verbose: bool = False

    def __post_init__(self) -> None:
        _positive("ipopt", "tolerance", self.tolerance, most=1e-2)
        _positive("ipopt", "max_iterations", self.max_iterations, integer=True)
        _positive("ipopt", "max_wall_time", self.max_wall_time)
        if not isinstance(self.verbose, bool):
            raise ProblemError(f"ipopt verbose must be true or false, got {self.verbose!r}")

    def nlpsol(self, **ipopt: object) -> dict:
        """CasADi's nlpsol options: these, with ``ipopt`` added to (or overriding) IPOPT's own."""
        return {
            "expand": True,
            "print_time": self.verbose,
            # a case that fails is reported in one line by the caller, not by CasADi's warnings
            "show_eval_warnings": self.verbose,
            "calc_lam_p": False,
            "ipopt": {
                "print_level": 5 if self.verbose else 0,
                "sb": "yes",
                "tol": self.tolerance,
                "constr_viol_tol": self.tolerance,
                "max_iter": self.max_iterations,
                "max_wall_time": float(self.max_wall_time),
                **ipopt,
            },
        }


@dataclass(frozen=True)
class VerificationOptions:
    """What a solution's independent re-integration must meet to be returned.

    Attributes
    ----------
    tolerance
        The largest accepted continuity residual (Eq 27's Q(1) - 1 of every inflation), velocity
        mismatch (by the states' speed scale), relative error of every force maximum and error of
        its time (a share of its stage's t_f); the docs' verification page says why 5e-8.
    """

    tolerance: float = 5e-8

    def __post_init__(self) -> None:
        _positive("verification", "tolerance", self.tolerance, most=1e-2)


@dataclass(frozen=True)
class RefinementOptions:
    """How a mesh whose solution fails its verification is refined.

    Attributes
    ----------
    refinements
        The most refined meshes tried after the first.
    split_share
        An interval is split where its defect is at least this share of the largest.
    most_intervals
        No mesh of more intervals in a phase (or a segment) is tried.
    """

    refinements: int = 8
    split_share: float = 0.1
    most_intervals: int = 128

    def __post_init__(self) -> None:
        _positive("refinement", "refinements", self.refinements, integer=True, most=32)
        _positive("refinement", "split_share", self.split_share, most=1)
        _positive("refinement", "most_intervals", self.most_intervals, integer=True, most=256)


#: Fewer cases are solved case by case (IPOPT) where this process has not built the batch's
#: fast path: the build costs more than it saves on so few.
SINGLE_SOLVES_BELOW = 200


@dataclass(frozen=True)
class BatchOptions:
    """How a batch of cases is solved (:func:`casadi_shock.sweep`, :func:`casadi_shock.monte_carlo`).

    Attributes
    ----------
    chunk
        Cases per chunk: the unit of progress and of the work sent to a Dask worker.
    single_solves_below
        Fewer cases are solved case by case where this process has not built the fast path
        (None: :data:`SINGLE_SOLVES_BELOW`).
    accepted
        A case whose largest collocation residual stays above this after Newton's steps goes to IPOPT.
    threads
        Threads of the mapped calls and of chunks side by side (None: the CPUs this process may
        use, 1 on a Dask worker).
    """

    chunk: int = 256
    single_solves_below: int | None = None
    accepted: float = 1e-8
    threads: int | None = None

    def __post_init__(self) -> None:
        _positive("batch", "chunk", self.chunk, integer=True)
        if self.single_solves_below is not None and not (
            isinstance(self.single_solves_below, numbers.Integral)
            and not isinstance(self.single_solves_below, bool)
            and self.single_solves_below >= 0
        ):
            raise ProblemError(
                f"batch single_solves_below must be a whole number >= 0, got {self.single_solves_below!r}"
            )
        if not (isinstance(self.accepted, numbers.Real) and not isinstance(self.accepted, bool)) or not (
            0 <= self.accepted < math.inf
        ):
            raise ProblemError(f"batch accepted must be a number >= 0, got {self.accepted!r}")
        if self.threads is not None:
            _positive("batch", "threads", self.threads, integer=True)

    @property
    def smallest_fast(self) -> int:
        """The fewest cases that take a fast path this process has not built."""
        return SINGLE_SOLVES_BELOW if self.single_solves_below is None else int(self.single_solves_below)


@dataclass(frozen=True)
class SolveOptions:
    """The options of a solve: IPOPT's, the verification's and the refinement's, and a batch's."""

    ipopt: IpoptOptions = field(default_factory=IpoptOptions)
    verification: VerificationOptions = field(default_factory=VerificationOptions)
    refinement: RefinementOptions = field(default_factory=RefinementOptions)
    batch: BatchOptions = field(default_factory=BatchOptions)

    def __post_init__(self) -> None:
        for name, kind in (
            ("ipopt", IpoptOptions),
            ("verification", VerificationOptions),
            ("refinement", RefinementOptions),
            ("batch", BatchOptions),
        ):
            given = getattr(self, name)
            if not isinstance(given, kind):
                raise TypeError(f"options {name}: expected {kind.__name__}, got {type(given).__name__}")

    @property
    def tolerance(self) -> float:
        return self.verification.tolerance


#: The default options, made once (they are frozen).
DEFAULTS = SolveOptions()


def solve_options(options: SolveOptions | None, verbose: bool = False) -> SolveOptions:
    """The options of a call (the defaults where None), printing IPOPT's iterations where ``verbose``."""
    if options is None:
        options = DEFAULTS
    elif not isinstance(options, SolveOptions):
        raise TypeError(f"options: expected SolveOptions, got {type(options).__name__}")
    if verbose and not options.ipopt.verbose:
        options = replace(options, ipopt=replace(options.ipopt, verbose=True))
    return options
