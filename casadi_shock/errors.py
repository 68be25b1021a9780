"""The package's errors: bad input (exit 2 at the command line) and failed solves (exit 3)."""


class CasadiShockError(Exception):
    """Base of the package's errors."""


class ProblemError(CasadiShockError, ValueError):
    """A problem or an option is not valid; the message names the key and the reason."""


class SolverError(CasadiShockError, RuntimeError):
    """The solver did not converge, or its solution failed verification."""
