"""The linear-time copy in numba's IR inliner (kernels/_inlining.py): the same machine code as
numba's own inliner, one scope copy per inlined function instead of one per block."""

import json
import os
import re
import subprocess
import sys

PROBE = r"""
import json, math, sys
from numba import njit
from numba.core import ir
import vibroimpact.kernels  # installs the inliner copy unless VIBROIMPACT_STOCK_INLINER=1
from vibroimpact.kernels import _inlining

made = {}                 # id -> every scope copy made (kept, so no id is reused)
deepcopy = getattr(ir.Scope, "__deepcopy__", None)
if deepcopy is not None:
    def counted(scope, memo):
        out = deepcopy(scope, memo)
        made.setdefault(id(out), out)
        return out
    ir.Scope.__deepcopy__ = counted

@njit(inline="always")
def leaf(x, k):
    s = 0.0
    for i in range(k):
        if x > i:
            s += math.sin(x - i)
        else:
            s -= math.cos(x * i)
    return s

@njit(inline="always")
def middle(x, a):
    s = leaf(x, 3)
    for j in range(a.shape[0]):
        if a[j] > s:
            s = leaf(a[j], 2) + s
        elif a[j] < -s:
            s = s - leaf(x, 4)
    while s > 10.0:
        s *= 0.5
    return s

@njit
def top(x, a):
    return middle(x, a) + middle(-x, a) * leaf(x, 5)

import numpy as np
value = top(0.7, np.linspace(-2.0, 2.0, 5))
library = top.overloads[top.signatures[0]].library
print(json.dumps({"installed": _inlining._installed, "copies": len(made), "value": value,
                  "llvm": library.get_llvm_str(), "asm": library.get_asm_str()}))
"""


def _compile(tmp_path, stock: bool) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / ("stock" if stock else "linear")),
           "VIBROIMPACT_STOCK_INLINER": "1" if stock else "0"}
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _without_addresses(text: str) -> str:
    """Numba names some globals after the address of a Python object: not the code."""
    return re.sub(r"0x[0-9a-f]+", "ADDR", text)


def test_the_inliner_copy_compiles_the_same_code_with_one_scope_copy_per_inline(tmp_path):
    stock = _compile(tmp_path, stock=True)
    linear = _compile(tmp_path, stock=False)
    assert linear["installed"] and not stock["installed"]
    assert linear["value"] == stock["value"]
    assert _without_addresses(linear["llvm"]) == _without_addresses(stock["llvm"])
    assert _without_addresses(linear["asm"]) == _without_addresses(stock["asm"])
    # inlines: middle twice and leaf once into top, leaf three times into each middle (its
    # untyped passes run per call site).  Numba's inliner copies each callee twice, and a
    # function's scope has a parent (the global scope): four scope copies per inline, however
    # many blocks the callee has (the stock copy makes four per block)
    inlines = 2 + 1 + 2 * 3
    assert linear["copies"] == 4 * inlines
