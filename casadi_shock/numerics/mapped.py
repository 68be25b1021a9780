"""A CasADi Function mapped over many evaluations, built once per function, count and threads."""

from __future__ import annotations

import functools

import casadi as ca


@functools.lru_cache(maxsize=None)
def mapped(function: ca.Function, count: int, threads: int | None = None) -> ca.Function:
    """``function`` evaluated ``count`` times in one call: in turn, or on ``threads`` threads."""
    if threads is None:
        return function.map(count)
    return function.map(count, "thread", threads)
