"""IPOPT on a transcription: the square system solved from the transcription's initial guess."""

from __future__ import annotations

import functools
from collections.abc import Callable

import casadi as ca
import numpy as np

from casadi_shock.memo import per_thread
from casadi_shock.numerics.buffers import evaluate, evaluate_with_stats
from casadi_shock.numerics.compiled import compiled_library, function_key, remember
from casadi_shock.numerics.guess import initial_guess
from casadi_shock.numerics.transcription import Transcription
from casadi_shock.solver.options import IpoptOptions


def solve_nlp(
    tr: Transcription,
    p: np.ndarray,
    options: IpoptOptions | None = None,
    start: np.ndarray | None = None,
) -> tuple[np.ndarray, dict]:
    """Solve the collocation equations for one parameter vector from ``start`` (default: the
    transcription's initial guess); returns the decision vector and IPOPT's stats."""
    solver = ipopt_solver(tr, options or IpoptOptions())
    x0 = evaluate(initial_guess(tr), p)[0] if start is None else start
    # x0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0 in numpy buffers: keywords would go through DMs
    outputs, stats = evaluate_with_stats(solver, x0, p, *_square_bounds(tr.n_variables))
    return outputs[0], stats


@functools.lru_cache(maxsize=64)
def _square_bounds(n: int) -> tuple[np.ndarray, ...]:
    """lbx, ubx, lbg, ubg, lam_x0 and lam_g0 of a square system of ``n`` unknowns: no bounds,
    equalities, no multipliers (read only by IPOPT)."""
    return (np.full(n, -np.inf), np.full(n, np.inf), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n))


@per_thread(32)
def ipopt_solver(tr: Transcription, options: IpoptOptions) -> ca.Function:
    """The NLP solver of a transcription and options, built once per thread (an nlpsol keeps its
    last call's stats)."""
    sizes = (tr.n_variables, tr.n_parameters)
    return square_solver("filling_time", lambda: tr.nlp, sizes, options, tr.identity)


def square_solver(
    name: str, nlp: Callable[[], dict], sizes: tuple[int, int], options: IpoptOptions, identity: tuple
) -> ca.Function:
    """IPOPT with :func:`ipopt_options` on a square system of ``sizes`` (unknowns, parameters),
    from the compiled cache where it holds the Functions (then ``nlp()`` is not called).
    ``identity``: what the system depends on besides the package's source."""
    options = ipopt_options(options, *sizes)
    library = compiled_library(name, identity)
    if library is not None:
        try:  # compiled SX already: nothing to expand
            return ca.nlpsol(name, "ipopt", str(library), {**options, "expand": False})
        except RuntimeError:  # a library CasADi cannot take: the plain solver, not a failed solve
            pass
    solver = ca.nlpsol(name, "ipopt", nlp(), options)
    # what CasADi looks for in the library: the NLP and its derivatives' Functions
    functions = {part: solver.get_function(part) for part in solver.get_function()}
    remember(function_key(name, identity), {"nlp": solver.oracle(), **functions})
    return solver


def zero_hessian(n: int, n_parameters: int) -> ca.Function:
    """The Hessian of the Lagrangian of a square system of ``n`` equations, structurally zero.

    With no objective, no bounds and a nonsingular Jacobian J, IPOPT's step solves J dx = -g
    whatever the Hessian is, and [W, J^T; J, 0] has the inertia IPOPT wants with W = 0 too.
    """
    x, p = ca.SX.sym("x", n), ca.SX.sym("p", n_parameters)
    lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", n)
    return ca.Function(
        "nlp_hess_l",
        [x, p, lam_f, lam_g],
        [ca.SX(n, n)],
        ["x", "p", "lam_f", "lam_g"],
        ["triu_hess_gamma_x_x"],
    )


def ipopt_options(options: IpoptOptions, n: int, n_parameters: int) -> dict:
    """nlpsol's options for a square system of ``n`` unknowns and ``n_parameters`` parameters,
    with its zero Hessian."""
    return {
        "hess_lag": zero_hessian(n, n_parameters),
        **options.nlpsol(
            # the states are scaled already; the (zero) Hessian is evaluated once
            nlp_scaling_method="none",
            hessian_constant="yes",
            # MUMPS's scaling buys nothing on these scaled equations
            mumps_scaling=0,
            mumps_permuting_scaling=0,
            # AMD ordering: cheaper here than MUMPS's own choice
            mumps_pivot_order=0,
        ),
    }
