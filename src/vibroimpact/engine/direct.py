"""Calling a compiled kernel many times without numba's per-call type dispatch.

A numba dispatcher types every argument of every call (for the driver's named tuples, some
forty arrays and scalars: ~8 µs, as much as the setup of a short sweep point's run) to find
the machine code it compiled for those types.  A sweep's chunk calls the same kernel thousands
of times with arguments whose types it controls, so ``DirectCalls`` looks the machine code up
once per *key* -- the caller's promise of the argument types, usually numba's own C
fingerprint of the arguments whose types may change -- and calls it directly after that.
The first call with a new key goes through the dispatcher (compiling, or loading from the
cache, as usual) and its result is returned as is.
"""

from __future__ import annotations

from numba import typeof
from numba._dispatcher import compute_fingerprint

__all__ = ["DirectCalls", "fingerprint"]


def fingerprint(value) -> bytes:
    """numba's fingerprint of a value: equal fingerprints, equal numba types (dtype, ndim,
    layout and writability of arrays; the fields of named tuples)."""
    return compute_fingerprint(value)


class DirectCalls:
    """The machine-code entries of one compiled function, by the caller's key of the
    argument types.  ``call(key, *args)`` runs it; a key seen before skips the dispatch."""

    def __init__(self, dispatcher):
        self._dispatcher = dispatcher
        self._entries: dict = {}

    def call(self, key, *args):
        entry = self._entries.get(key)
        if entry is not None:
            return entry(*args)
        result = self._dispatcher(*args)
        try:
            entry = self._dispatcher.get_overload(tuple(typeof(a) for a in args))
        except (KeyError, ValueError, TypeError):
            entry = self._dispatcher          # types numba converts on the way: dispatch
        except AttributeError:
            entry = self._dispatcher          # NUMBA_DISABLE_JIT: the Python function itself
        self._entries[key] = entry
        return result
