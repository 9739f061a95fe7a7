"""Per-process results of a function of one object, found by the object's identity.

For derived data that is costly to recompute and whose source cannot be hashed cheaply
(a System or a SimModel holds arrays and sympy expressions: printing them for a key costs
more than a lookup should). The last few objects are held here, so that an id is not
reused by a new object while its entry lives.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Generic, TypeVar

K = TypeVar("K")
V = TypeVar("V")


class ByIdentity(Generic[K, V]):
    """``make(obj)`` computed once per object among the ``limit`` last seen (a decorator
    of ``make``)."""

    def __init__(self, make: Callable[[K], V], limit: int = 8) -> None:
        functools.update_wrapper(self, make)
        self._make = make
        self._limit = limit
        self._seen: dict[int, tuple[K, V]] = {}

    def __call__(self, obj: K) -> V:
        seen = self._seen.get(id(obj))
        if seen is not None and seen[0] is obj:
            return seen[1]
        value = self._make(obj)
        if len(self._seen) >= self._limit:
            self._seen.pop(next(iter(self._seen)))
        self._seen[id(obj)] = (obj, value)
        return value
