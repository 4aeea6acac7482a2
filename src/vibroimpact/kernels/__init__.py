"""Compiled kernels (numba, cache=True): the lowest layer (docs/architecture.md).

Numba's on-disk cache keys each compiled function on its own source file only.  A kernel
that inlines helpers from another file (the drivers inline ``flight``, ``events``,
``decisions``, ``records``) would keep a stale machine-code copy when only the helper's file
changed -- with changed array layouts, out-of-bounds writes.  So on import the kernels'
sources are hashed together, and numba's cached code for them is dropped wherever numba keeps
it (the package's ``__pycache__``, ``NUMBA_CACHE_DIR``, or a user-wide folder: the folder is
asked of numba's own cache locator) when the hash differs from the one recorded there.
Importing the package also installs the notice that says when kernels are compiled rather
than loaded from that cache (``vibroimpact.compiling``), and the linear-time copy in numba's
IR inliner (``_inlining``; ``VIBROIMPACT_STOCK_INLINER=1`` leaves numba's own).
"""

import hashlib
import os
from pathlib import Path

from ..compiling import install_notice
from . import _inlining

STAMP = "kernel-sources.sha256"


def sources_digest(folder: Path) -> str:
    """One hash of every ``*.py`` file in ``folder`` (names and contents)."""
    digest = hashlib.sha256()
    for source in sorted(folder.glob("*.py")):
        digest.update(source.name.encode())
        digest.update(source.read_bytes())
    return digest.hexdigest()


def cache_folders(folder: Path) -> set[Path]:
    """The folder numba caches the functions of ``folder/*.py`` in (numba's locators depend
    on a source's folder only, so one probe function that claims to live there is asked)."""
    try:
        from numba.core.caching import CompileResultCacheImpl
    except ImportError:        # another numba layout: fall back to the in-tree cache
        return {folder / "__pycache__"}
    sources = sorted(folder.glob("*.py"))
    if not sources:
        return set()
    namespace = {}
    exec(compile("def probe():\n    pass\n", str(sources[0]), "exec"), namespace)
    try:
        return {Path(CompileResultCacheImpl(namespace["probe"])._locator.get_cache_path())}
    except (RuntimeError, AttributeError):
        return set()           # no writable cache location: numba will not cache these


def invalidate_stale_cache(folder: Path = Path(__file__).parent, caches=None) -> bool:
    """Delete numba's cache files of ``folder``'s kernels in each of ``caches`` (default:
    where numba keeps them) if the sources changed since the stamp there was written;
    returns True if it deleted (or would have had to) anywhere."""
    want = sources_digest(folder)
    modules = {source.stem for source in folder.glob("*.py")}
    dropped = False
    for cache in sorted(cache_folders(folder) if caches is None else caches):
        stamp = cache / STAMP
        try:
            if stamp.read_text() == want:
                continue
        except OSError:
            pass
        dropped = True
        try:
            cache.mkdir(parents=True, exist_ok=True)
            for stale in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
                if stale.name.split(".", 1)[0] in modules:
                    stale.unlink(missing_ok=True)
            stamp.write_text(want)
        except OSError:
            pass               # read-only: an installed package whose files never change
    return dropped


invalidate_stale_cache()
install_notice()
if os.environ.get("VIBROIMPACT_STOCK_INLINER", "") in ("", "0"):
    _inlining.install()
