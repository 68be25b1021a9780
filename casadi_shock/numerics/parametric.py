"""A phase's Functions split into the parts that depend on the case's numbers alone and the rest."""

from __future__ import annotations

import casadi as ca

from casadi_shock.memo import built


@built(64)
def split(function: ca.Function) -> tuple[ca.Function, ca.Function]:
    """A phase's rates or outputs f(T, x, t_f, p) as constants(p) -> q and reduced(T, x, t_f, q).

    q holds the subexpressions of p alone (CasADi's ``extract_parametric``: the masses, V_max, ...),
    computed once per case, not at every evaluation."""
    T, x, tf, p = function.sx_in()
    reduced, symbols, parametric = ca.extract_parametric(function(T, x, tf, p), p, {"extract_trivial": True})
    q = ca.vertcat(*symbols)
    return (
        ca.Function(f"{function.name()}_constants", [p], [ca.vertcat(*parametric)]),
        ca.Function(f"{function.name()}_reduced", [T, x, tf, q], [reduced]),
    )
