"""What the package builds once and keeps: CasADi Functions, transcriptions, solvers.

CasADi's symbolic work is not thread-safe (two threads building on shared symbols abort the
process), so every build holds :data:`BUILDING`; a value already built is returned without it.
What is built is kept in an :class:`LRU`: by :func:`built`, per argument; by :func:`per_thread`,
per argument in each thread (Functions with state between calls: an nlpsol's stats); by
:class:`built_once`, as an object's attribute.
"""

from __future__ import annotations

import functools
import threading
from collections import OrderedDict, namedtuple
from collections.abc import Callable, Hashable
from typing import Any, Generic, TypeVar

Built = TypeVar("Built")

#: Held while any thread builds.
BUILDING = threading.RLock()

_MISSING = object()

#: What a builder's cache has done: as functools.lru_cache's cache_info() says it.
CacheInfo = namedtuple("CacheInfo", "hits misses maxsize currsize")


class LRU:
    """A map of at most ``size`` entries (None: no limit) that forgets the least recently used."""

    def __init__(self, size: int | None) -> None:
        self.size = size
        self.hits = self.misses = 0
        self._entries: OrderedDict[Hashable, Any] = OrderedDict()
        self._lock = threading.Lock()  # never held while building

    def get(self, key: Hashable, default: Any = _MISSING) -> Any:
        with self._lock:
            value = self._entries.get(key, _MISSING)
            if value is not _MISSING:
                self._entries.move_to_end(key)
                self.hits += 1
                return value
        return default

    def put(self, key: Hashable, value: Any) -> None:
        with self._lock:
            self.misses += 1
            self._entries[key] = value
            self._entries.move_to_end(key)
            while self.size is not None and len(self._entries) > self.size:
                self._entries.popitem(last=False)

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()

    def __len__(self) -> int:
        return len(self._entries)


def _remembered(builder: Callable[..., Built], store: Callable[[], LRU]) -> Callable[..., Built]:
    @functools.wraps(builder)
    def found(*args: Any, **keywords: Any) -> Built:
        key = (args, tuple(sorted(keywords.items()))) if keywords else args
        cache = store()
        value = cache.get(key)
        if value is _MISSING:
            with BUILDING:
                value = cache.get(key)  # another thread may have built it meanwhile
                if value is _MISSING:
                    value = builder(*args, **keywords)
                    cache.put(key, value)
        return value

    return found


def built(size: int | None = 16) -> Callable[[Callable[..., Built]], Callable[..., Built]]:
    """A builder remembered by its (hashable) arguments, the ``size`` most recently
    used kept (None: all), run by one thread at a time."""

    def decorate(builder: Callable[..., Built]) -> Callable[..., Built]:
        cache = LRU(size)
        found = _remembered(builder, lambda: cache)
        found.cache = cache  # type: ignore[attr-defined]
        found.cache_info = lambda: CacheInfo(cache.hits, cache.misses, size, len(cache))  # type: ignore[attr-defined]
        return found

    return decorate


def per_thread(size: int = 32) -> Callable[[Callable[..., Built]], Callable[..., Built]]:
    """A builder remembered by its arguments separately in every calling thread, the ``size`` most
    recently used kept (a long-lived worker of many shapes stays bounded), run by one thread at a time."""

    def decorate(builder: Callable[..., Built]) -> Callable[..., Built]:
        local = threading.local()

        def store() -> LRU:
            cache = getattr(local, "cache", None)
            if cache is None:
                cache = local.cache = LRU(size)
            return cache

        return _remembered(builder, store)

    return decorate


class built_once(Generic[Built]):
    """An attribute built on first use, once, holding :data:`BUILDING`, and kept on the object."""

    def __init__(self, builder: Callable[[Any], Built]) -> None:
        self.builder = builder
        self.name = builder.__name__
        self.__doc__ = builder.__doc__

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, instance: Any, owner: type | None = None) -> Any:
        if instance is None:
            return self
        value = instance.__dict__.get(self.name, _MISSING)
        if value is _MISSING:
            with BUILDING:
                value = instance.__dict__.get(self.name, _MISSING)
                if value is _MISSING:
                    value = self.builder(instance)
                    instance.__dict__[self.name] = value
        return value
