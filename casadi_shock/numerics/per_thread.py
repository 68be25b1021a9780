"""Builders whose CasADi Functions keep state between calls (an nlpsol's stats, an integrator's
memory), so that each thread gets its own."""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from typing import TypeVar

Built = TypeVar("Built")

#: Held while any thread builds: CasADi's symbolic expressions are shared (a transcription's
#: NLP), and building Functions from them in several threads at once can abort the process.
BUILDING = threading.RLock()


def per_thread(builder: Callable[..., Built]) -> Callable[..., Built]:
    """``builder`` remembered by its arguments, separately in every thread that calls it, and
    run by one thread at a time."""
    local = threading.local()

    @functools.wraps(builder)
    def built(*args):
        cache = local.__dict__.setdefault("cache", {})
        if args not in cache:
            with BUILDING:
                cache[args] = builder(*args)
        return cache[args]

    return built
