"""Numba's IR inliner, made linear in the size of the function it inlines (compile time only).

The drivers inline their step phases at Numba-IR level (``inline="always"``), and the phases
inline their helpers, so a phase such as ``flight_step`` reaches the driver as an IR of
hundreds of blocks and thousands of variables.  Numba's ``InlineWorker.inline_ir`` copies the
callee's IR block by block, each block with its own deep copy of the function's whole scope
(every variable of the function), and then asks whether those copies are one scope by
comparing them field by field: blocks times variables, twice per call site.  Inlining
``flight_step`` once took 7.8 of the 25 s the exact driver's own compile took, and the
integrators' driver spent 20 s in that pass.

``install`` makes the block copies of one ``inline_ir`` call share one copy of each scope --
the layout every other Numba IR has, all blocks of a function on one scope -- so the copy is
linear.  Nothing else changes: the inliner renames the callee's variables into the caller's
scope and then points every inlined block at the caller's scope anyway, and the machine code
compiled is byte for byte the same (``tests/test_inlining.py`` compares the object code of a
kernel compiled both ways).  Where Numba's inliner or IR classes are not laid out as expected
(another Numba), nothing is installed and compiles are only slower.
"""

from __future__ import annotations

import copy
import threading

_shared = threading.local()
"""``copies``: {id(scope): (scope, its copy)} while an ``inline_ir`` call runs, else None.
The original is held in the entry, so its id cannot be reused while the entry exists."""

_installed = False


def _scope_deepcopy(scope, memo):
    """Scope.__deepcopy__: Python's default deep copy, shared by the blocks of one inline."""
    copies = getattr(_shared, "copies", None)
    if copies is not None:
        done = copies.get(id(scope))
        if done is not None:
            memo[id(scope)] = done[1]
            return done[1]
    cls = type(scope)
    new = cls.__new__(cls)
    memo[id(scope)] = new
    new.__dict__.update(copy.deepcopy(scope.__dict__, memo))
    if copies is not None:
        copies[id(scope)] = (scope, new)
    return new


def _one_scope_per_inline(inline_ir):
    def wrapped(*args, **kwargs):
        outer = getattr(_shared, "copies", None)
        _shared.copies = {}
        try:
            return inline_ir(*args, **kwargs)
        finally:
            _shared.copies = outer
    wrapped.__wrapped__ = inline_ir
    wrapped.__doc__ = inline_ir.__doc__
    return wrapped


def install() -> bool:
    """Install the shared-scope copy once; returns whether it is in place."""
    global _installed
    if _installed:
        return True
    try:
        from numba.core import ir
        from numba.core.inline_closurecall import InlineWorker
    except ImportError:
        return False
    if ("__deepcopy__" in vars(ir.Scope) or hasattr(ir.Scope, "__slots__")
            or not callable(getattr(InlineWorker, "inline_ir", None))):
        return False
    ir.Scope.__deepcopy__ = _scope_deepcopy
    InlineWorker.inline_ir = _one_scope_per_inline(InlineWorker.inline_ir)
    _installed = True
    return True
