"""The one in-process cache policy: bounded, least recently used out first, safe across threads.

What a process builds once and reuses (compiled simulation loops, the LMIs compiled into the
solver's form, sampled plants, the R a config's targets chose) is kept in a :class:`Cache`, each
with its own bound, so a long session (a sweep, a notebook) holds a fixed amount of memory.
:func:`clear_all` empties every cache (the benchmarks' cold start).
"""

from __future__ import annotations

import threading
import weakref
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

__all__ = ["Cache", "clear_all"]

V = TypeVar("V")
_ALL: weakref.WeakSet[Cache] = weakref.WeakSet()


class Cache(Generic[V]):
    """At most ``size`` values by key; the least recently used is dropped first.

    Parameters
    ----------
    name : str
        What it holds (for a reader of :func:`clear_all`'s callers and of a repr).
    size : int
        The bound, at least 1.
    """

    def __init__(self, name: str, size: int) -> None:
        if size < 1:
            raise ValueError(f"a cache holds at least one value; size = {size!r}")
        self.name, self.size = name, int(size)
        self._data: OrderedDict[Hashable, V] = OrderedDict()
        self.lock = threading.RLock()
        _ALL.add(self)

    def get(self, key: Hashable, make: Callable[[], V]) -> V:
        """The value for ``key``, made by ``make()`` (under the lock) and kept if it was not there."""
        with self.lock:
            if key in self._data:
                self._data.move_to_end(key)
                return self._data[key]
            value = make()
            self._data[key] = value
            while len(self._data) > self.size:
                self._data.popitem(last=False)
            return value

    def put(self, key: Hashable, value: V) -> None:
        """Keep ``value`` for ``key`` (replacing what was there)."""
        with self.lock:
            self._data[key] = value
            self._data.move_to_end(key)
            while len(self._data) > self.size:
                self._data.popitem(last=False)

    def __contains__(self, key: Hashable) -> bool:
        with self.lock:
            return key in self._data

    def __len__(self) -> int:
        return len(self._data)

    def clear(self) -> None:
        with self.lock:
            self._data.clear()

    def __repr__(self) -> str:
        return f"Cache({self.name!r}, {len(self)}/{self.size})"


def clear_all() -> None:
    """Empty every cache of the process."""
    for cache in list(_ALL):
        cache.clear()
