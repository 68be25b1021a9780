"""Builders remembered in each thread (:func:`casadi_shock.memo.per_thread`), as a
decorator without arguments."""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

from casadi_shock.memo import BUILDING
from casadi_shock.memo import per_thread as _per_thread

Built = TypeVar("Built")

__all__ = ["BUILDING", "per_thread"]


def per_thread(builder: Callable[..., Built]) -> Callable[..., Built]:
    """``builder`` remembered by its arguments (the 32 most recently used) in every thread."""
    return _per_thread(32)(builder)
