"""Where chunks run: in this process, in joblib's loky worker processes, or on a Dask cluster
(an existing one, or a local one started here).  Workers only compute; they write no files."""

from __future__ import annotations

import contextlib

import joblib

from ..parallel import one_thread

LOKY_BATCH_SIZE = "auto"
"""Chunks per loky dispatch.  Each dispatch costs the parent ~1 ms of CPU (pickling the task
and the sweep spec, unpickling the result, loky's bookkeeping) and the worker about as much:
with 2 workers on 2 cores that time is taken from the points.  joblib's "auto" batches fast
chunks together (a batch lasting ~0.2 s) and splits the last ones finely, so the cores still
finish together.  Batching only groups chunks: which chunks exist, and what each computes, is
unchanged."""


def run_chunk(compute, spec, n_modes: int, chunk_id: int, pieces):
    """Worker entry point: one chunk in, (chunk_id, arrays) out.  Pure: writes no files."""
    with one_thread():
        return chunk_id, compute(spec, n_modes, pieces)


class Backend:
    """joblib's loky (jobs > 1), in-process (jobs = 1), or dask (scheduler / dask_local)."""

    def __init__(self, jobs: int, scheduler: str | None, dask_local: int | None):
        self.jobs = jobs
        self.scheduler = scheduler
        self.dask_local = dask_local
        self._stack = None

    @property
    def dask(self) -> bool:
        return self.scheduler is not None or self.dask_local is not None

    def __enter__(self):
        self._stack = contextlib.ExitStack()
        if not self.dask:
            return self
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise ValueError("--scheduler/--dask-local need the optional dask extra: "
                             "pip install 'vibroimpact[dask]'") from None
        if self.scheduler is not None:
            try:
                self.client = self._stack.enter_context(Client(self.scheduler))
            except (OSError, TimeoutError, ValueError) as err:
                self._stack.close()
                raise ValueError(f"--scheduler {self.scheduler}: cannot connect ({err})") from None
        else:
            cluster = self._stack.enter_context(LocalCluster(
                n_workers=self.dask_local, threads_per_worker=1, processes=True,
                dashboard_address=None, host="127.0.0.1"))
            self.client = self._stack.enter_context(Client(cluster))
        return self

    def __exit__(self, *exc):
        self._stack.close()
        return False

    def map(self, tasks):
        """Run ``run_chunk`` argument tuples; yield (chunk_id, arrays) as they finish."""
        if not self.dask and self.jobs == 1:
            for task in tasks:
                yield run_chunk(*task)
            return
        if self.dask:
            config = joblib.parallel_config(backend="dask")
            n_jobs = -1
            batch_size = 1
        else:
            config = joblib.parallel_config(backend="loky", inner_max_num_threads=1)
            n_jobs = self.jobs
            batch_size = LOKY_BATCH_SIZE
        with config:
            parallel = joblib.Parallel(n_jobs=n_jobs, return_as="generator_unordered",
                                       batch_size=batch_size)
            yield from parallel(joblib.delayed(run_chunk)(*t) for t in tasks)
