"""A small bounded cache for what is built once per scene (the Model, a Dataset's scene
attributes), so that repeated ``simulate`` calls on one scene do not rebuild it."""

from __future__ import annotations


class IdentityCache:
    """The last ``size`` values built, each looked up by the identity of its keys.

    Identity, not equality: the keys are frozen scene tables, so the same objects always
    build the same value, whereas equal ones need not (``0.0 == -0.0``, and a sign of zero
    can reach a result) and comparing them costs as much as a small build.  Each entry holds
    its keys, so their ids cannot be taken by other objects while it lives.  Callers share
    the value: it must not be modified.
    """

    def __init__(self, size: int):
        self._size = size
        self._entries = {}

    def get(self, keys: tuple, build):
        """The value cached for ``keys``, else ``build()`` (then cached)."""
        token = tuple(map(id, keys))
        entry = self._entries.get(token)
        if entry is None:
            entry = (keys, build())
            while len(self._entries) >= self._size:
                self._entries.pop(next(iter(self._entries)), None)   # the oldest
            self._entries[token] = entry
        return entry[1]

    def __len__(self) -> int:
        return len(self._entries)

    def clear(self) -> None:
        self._entries.clear()
