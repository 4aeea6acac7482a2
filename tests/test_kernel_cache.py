"""The guard against numba's per-file cache going stale across kernel files, wherever the
cache lives (in-tree ``__pycache__`` or ``NUMBA_CACHE_DIR``)."""

import os
import subprocess
import sys
import textwrap

from vibroimpact.kernels import invalidate_stale_cache


def test_cache_is_dropped_when_any_kernel_source_changes(tmp_path):
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "b.py").write_text("y = 2\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    (cache / "a.f-1.py311.nbi").write_text("index")
    (cache / "a.f-1.py311.1.nbc").write_text("code")
    assert invalidate_stale_cache(tmp_path, [cache])      # no stamp yet: dropped
    assert not list(cache.glob("*.nb[ic]"))
    (cache / "a.f-1.py311.nbi").write_text("index")      # numba writes a fresh cache
    assert not invalidate_stale_cache(tmp_path, [cache])  # same sources: kept
    assert (cache / "a.f-1.py311.nbi").exists()
    (tmp_path / "b.py").write_text("y = 3\n")             # only the other file changed
    assert invalidate_stale_cache(tmp_path, [cache])
    assert not (cache / "a.f-1.py311.nbi").exists()
    (cache / "other.pyc").write_text("bytecode")
    (cache / "elsewhere.f-1.py311.nbi").write_text("not one of these kernels")
    assert not invalidate_stale_cache(tmp_path, [cache]) and (cache / "other.pyc").exists()
    (tmp_path / "a.py").write_text("x = 2\n")
    assert invalidate_stale_cache(tmp_path, [cache])
    assert (cache / "elsewhere.f-1.py311.nbi").exists()   # only these modules' files go


SCRIPT = """\
import sys
from pathlib import Path
sys.path.insert(0, {kernels!r})
from vibroimpact.kernels import invalidate_stale_cache
dropped = invalidate_stale_cache(Path({kernels!r}))
import a
print(dropped, a.f(1.0))
"""


def _run(kernels, cache_dir):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache_dir)}
    out = subprocess.run([sys.executable, "-c", SCRIPT.format(kernels=str(kernels))], env=env,
                         capture_output=True, text=True, check=True)
    dropped, value = out.stdout.strip().splitlines()[-1].split()
    return dropped == "True", float(value)


def test_cache_in_numba_cache_dir_is_dropped_when_a_helper_file_changes(tmp_path):
    """With NUMBA_CACHE_DIR set, numba caches outside the package: the guard must find it."""
    kernels = tmp_path / "kernels"
    kernels.mkdir()
    (kernels / "a.py").write_text(textwrap.dedent("""\
        from numba import njit
        from b import helper

        @njit(cache=True)
        def f(x):
            return helper(x)
    """))
    (kernels / "b.py").write_text("from numba import njit\nhelper = njit(lambda x: x + 1.0)\n")
    cache_dir = tmp_path / "numba-cache"
    assert _run(kernels, cache_dir) == (True, 2.0)         # no stamp yet
    index = list(cache_dir.rglob("a.f-*.nbi"))
    assert index, "numba wrote no cache under NUMBA_CACHE_DIR"
    assert not (kernels / "__pycache__").exists() or not list((kernels / "__pycache__").glob("*.nbi"))
    assert _run(kernels, cache_dir) == (False, 2.0)        # unchanged: the cache is kept
    assert index[0].exists()
    (kernels / "b.py").write_text("from numba import njit\nhelper = njit(lambda x: x + 2.0)\n")
    # only the inlined helper's file changed: numba alone would load a.f with the old helper
    assert _run(kernels, cache_dir) == (True, 3.0)
