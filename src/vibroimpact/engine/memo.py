"""A small bounded cache for what is built once per scene (the Model, a Dataset's scene
attributes), so that repeated ``simulate`` calls on one scene do not rebuild it."""

from __future__ import annotations

import math
import threading


class IdentityCache:
    """The last ``size`` values built, each looked up by the identity of its keys, and at
    most ``budget`` in all as measured by ``weigh`` (a value heavier than that is not kept).

    Identity, not equality: the keys are frozen scene tables, so the same objects always
    build the same value, whereas equal ones need not (``0.0 == -0.0``, and a sign of zero
    can reach a result) and comparing them costs as much as a small build.  Each entry holds
    its keys, so their ids cannot be taken by other objects while it lives.  Callers share
    the value: it must not be modified.
    """

    def __init__(self, size: int, weigh=None, budget: float = math.inf):
        self._size = size
        self._weigh = weigh or (lambda value: 0)
        self._budget = budget
        self._entries = {}       # id tuple -> (keys, value, weight), oldest first
        self._lock = threading.Lock()

    def get(self, keys: tuple, build):
        """The value cached for ``keys``, else ``build()`` (then cached)."""
        token = tuple(map(id, keys))
        entry = self._entries.get(token)
        if entry is not None:
            return entry[1]
        value = build()
        weight = self._weigh(value)
        if weight <= self._budget:
            with self._lock:
                self._entries[token] = (keys, value, weight)
                while (len(self._entries) > self._size
                       or sum(e[2] for e in self._entries.values()) > self._budget):
                    del self._entries[next(iter(self._entries))]   # the oldest
        return value

    def __len__(self) -> int:
        return len(self._entries)

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()
