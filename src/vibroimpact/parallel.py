"""One compute thread per worker process, for the process pools of sweeps and convergence
studies (joblib/loky or Dask run one task per process; threads inside would compete)."""

from __future__ import annotations

import contextlib

import numba


@contextlib.contextmanager
def one_thread():
    """Run the block with numba at one thread, then restore (BLAS threads are capped by the
    caller's joblib ``inner_max_num_threads=1``)."""
    try:
        old = numba.get_num_threads()
        numba.set_num_threads(1)
    except ValueError:  # pragma: no cover - numba could load no threading layer
        old = None
    try:
        yield
    finally:
        if old is not None:
            numba.set_num_threads(old)
