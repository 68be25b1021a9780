"""The package's errors: bad input (exit 2 at the command line) and failed solves (exit 3); and its
warning of a case beyond the model's validity."""

import re
from collections.abc import Iterable


class CasadiShockError(Exception):
    """Base of the package's errors."""


class ProblemError(CasadiShockError, ValueError):
    """A problem or an option is not valid; the message names the key and the reason."""


class SolverError(CasadiShockError, RuntimeError):
    """The solver did not converge, or its solution failed verification."""


def reason(error: Exception) -> str:
    """Why a CasADi call failed: its message's last line (CasADi puts the cause last), without
    the ``.../cvodes_interface.cpp:403:`` prefix of source file and line."""
    lines = [line.strip() for line in str(error).strip().splitlines() if line.strip()]
    if not lines:
        return type(error).__name__
    last = lines[-1]
    prefix = re.match(r"^\S*\.(?:cpp|hpp|c|h):\d+:\s*", last)
    return last[prefix.end() :] if prefix and last[prefix.end() :] else last


#: IPOPT's failing return statuses in words, as a fit or a calibration reports them.
IPOPT_FAILURES = {
    "Restoration_Failed": "could not return to the collocation equations",
    "Infeasible_Problem_Detected": "found the collocation equations and bounds infeasible",
    "Invalid_Number_Detected": "met a NaN (the model left its valid range)",
    "Error_In_Step_Computation": "could not compute a step (a singular problem)",
    "Search_Direction_Becomes_Too_Small": "stalled (its steps became too small)",
    "Maximum_Iterations_Exceeded": "ran out of iterations",
    "Maximum_WallTime_Exceeded": "ran out of time",
    "Diverging_Iterates": "diverged",
}


def ipopt_failure(stats: dict) -> str:
    """How an IPOPT solve failed, in words, with its status and iterations in brackets."""
    status = stats["return_status"]
    words = IPOPT_FAILURES.get(status, "stopped")
    return f"IPOPT {words} ({status}, {stats['iter_count']} iterations)"


def did_you_mean(word: str, known: Iterable[str]) -> str:
    """'; did you mean X?' naming the known words closest to a misspelt one, else ''."""
    import difflib  # here: only a refusal asks

    close = difflib.get_close_matches(word, list(known), n=3, cutoff=0.75)
    return f"; did you mean {' or '.join(close)}?" if close else ""


class FitQualityWarning(UserWarning):
    """A fit converged and verified, but its residuals say the model does not follow the record:
    far above the record's own noise, or correlated from sample to sample."""


class ValidityWarning(UserWarning):
    """A case lies beyond what the model describes (a Mach number at snatch above 0.3, a canopy
    loading or diameter far outside the report's tests): solved and verified, but the model may not hold."""
