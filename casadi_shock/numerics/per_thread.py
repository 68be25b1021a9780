"""Builders whose CasADi Functions keep state between calls (an nlpsol's stats, an integrator's
memory), so that each thread gets its own."""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from typing import TypeVar

Built = TypeVar("Built")


def per_thread(builder: Callable[..., Built]) -> Callable[..., Built]:
    """``builder`` remembered by its arguments, separately in every thread that calls it."""
    local = threading.local()

    @functools.wraps(builder)
    def built(*args):
        cache = local.__dict__.setdefault("cache", {})
        if args not in cache:
            cache[args] = builder(*args)
        return cache[args]

    return built
