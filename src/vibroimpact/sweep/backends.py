"""Where chunks run: in this process, in joblib's loky worker processes, or on a Dask cluster
(an existing one, or a local one started here).  Workers only compute; they write no files."""

from __future__ import annotations

import contextlib
import multiprocessing
import threading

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


DASK_TASKS_PER_WORKER = 4
"""Chunks submitted to a Dask cluster ahead of the results, per worker thread: enough to keep
every worker busy while results travel back, few enough that the client holds little."""


WORKER_PRELOAD = ("vibroimpact.sweep.points",)
"""What a local Dask cluster's workers import as they start, while the client warms the
kernels, instead of on their first task."""

LOCAL_WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.worker.multiprocessing-method": (
        "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"),
}
"""The local cluster's workers run without Dask's statistical profiler (it walks the task
thread's stack every 10 ms, holding the GIL: a sweep point's Python was ~10 % slower; there is
no dashboard to show its profiles), and are forked from a server process where the platform
has one (closing two spawned workers took ~0.5 s, forked ones ~0.05 s)."""


class Backend:
    """joblib's loky (jobs > 1), in-process (jobs = 1), or dask (scheduler / dask_local).

    ``meanwhile``: what the client does before the first task (warming the kernels, creating
    the output); a local Dask cluster starts in the background while it runs, an external
    one is connected to first (a wrong address is refused before the output exists)."""

    def __init__(self, jobs: int, scheduler: str | None, dask_local: int | None,
                 meanwhile=None):
        self.jobs = jobs
        self.scheduler = scheduler
        self.dask_local = dask_local
        self._meanwhile = meanwhile or (lambda: None)
        self._stack = None

    @property
    def dask(self) -> bool:
        return self.scheduler is not None or self.dask_local is not None

    def __enter__(self):
        self._stack = contextlib.ExitStack()
        if not self.dask:
            self._run_meanwhile()
            return self
        try:
            from dask.distributed import Client
        except ImportError:
            raise ValueError("--scheduler/--dask-local need the optional dask extra: "
                             "pip install 'vibroimpact[dask]'") from None
        if self.scheduler is not None:
            try:
                self.client = self._stack.enter_context(Client(self.scheduler))
            except (OSError, TimeoutError, ValueError) as err:
                self._stack.close()
                raise ValueError(f"--scheduler {self.scheduler}: cannot connect ({err})") from None
            self._run_meanwhile()
        else:
            cluster = self._stack.enter_context(self._local_cluster())
            self.client = self._stack.enter_context(Client(cluster))
        return self

    def _run_meanwhile(self):
        try:
            self._meanwhile()
        except BaseException:
            self._stack.close()
            raise

    def _local_cluster(self):
        """A LocalCluster of ``dask_local`` one-thread worker processes, started in a thread
        while ``meanwhile`` runs here (here ~2.6 s and ~1.7 s for a 200k-point sweep)."""
        import dask
        from dask.distributed import LocalCluster

        started = {}

        def start():
            try:
                with dask.config.set(LOCAL_WORKER_CONFIG):   # the workers take it with them
                    started["cluster"] = LocalCluster(
                        n_workers=self.dask_local, threads_per_worker=1, processes=True,
                        dashboard_address=None, host="127.0.0.1",
                        preload=list(WORKER_PRELOAD))
            except BaseException as err:        # re-raised in the caller's thread
                started["error"] = err

        thread = threading.Thread(target=start, name="vibroimpact-cluster-start", daemon=True)
        thread.start()
        try:
            self._meanwhile()
        except BaseException:
            thread.join()
            if "cluster" in started:
                started["cluster"].close()
            raise
        thread.join()
        if "error" in started:
            raise started["error"]
        return started["cluster"]

    def __exit__(self, *exc):
        self._stack.close()
        return False

    @property
    def workers(self) -> int:
        """How many chunks run at once: the jobs, or the cluster's worker threads."""
        if not self.dask:
            return self.jobs
        threads = sum(w.get("nthreads", 1) for w in
                      self.client.scheduler_info().get("workers", {}).values())
        return max(1, threads)

    def stream(self, ready):
        """Run tasks as they become ready; yield (chunk_id, arrays) as each finishes.

        ``ready()`` returns the ``run_chunk`` argument tuples that can start now (it is asked
        again after every result: a finished chunk can unlock the next of its chain)."""
        if self.dask:
            yield from self._dask_stream(ready)
            return
        tasks = ready()
        if self.jobs == 1:
            while tasks:
                yield run_chunk(*tasks[0])
                tasks = tasks[1:] + ready()
            return
        while tasks:
            yield from self.map(tasks)
            tasks = ready()

    def _dask_stream(self, ready):
        """Submit to the cluster a window of tasks ahead of the results (so that the client
        holds a few results at a time, not every chunk's) and top it up as each comes back."""
        from dask.distributed import as_completed

        window = DASK_TASKS_PER_WORKER * self.workers
        queue = list(ready())
        spec = None
        running = as_completed()
        submitted = 0

        def submit():
            nonlocal spec, submitted
            compute, work, n_modes, cid, pieces = queue.pop(0)
            if spec is None:
                spec = self.client.scatter(work, broadcast=True)
            running.add(self.client.submit(run_chunk, compute, spec, n_modes, cid, pieces,
                                           pure=False))
            submitted += 1

        while queue and submitted < window:
            submit()
        for future in running:
            result = future.result()
            future.release()
            submitted -= 1
            queue.extend(ready())
            while queue and submitted < window:
                submit()
            yield result

    def map(self, tasks):
        """Run ``run_chunk`` argument tuples on loky workers; yield (chunk_id, arrays) as
        they finish."""
        config = joblib.parallel_config(backend="loky", inner_max_num_threads=1)
        with config:
            parallel = joblib.Parallel(n_jobs=self.jobs, return_as="generator_unordered",
                                       batch_size=LOKY_BATCH_SIZE)
            yield from parallel(joblib.delayed(run_chunk)(*t) for t in tasks)
