"""``run_sweep``: plan the chunks for the workers there are, run them on a backend as a
stream, and either assemble the Dataset in memory or write each finished chunk into the
output file as it arrives (kinds that stream; the file is then its own checkpoint)."""

from __future__ import annotations

import collections
import dataclasses
import os
import shutil
import sys

import numpy as np
from tqdm import tqdm

from .backends import Backend
from .checkpoints import Checkpoints, checkpoint_dir_for
from .datasets import write_sweep
from .kinds import SWEEP_KINDS
from .spec import SweepSpec, fail
from .stream import SweepFile, open_output
from .zarr_store import is_zarr


def run_sweep(spec: SweepSpec, *, jobs: int = 1, checkpoint_dir: str | None = None,
              resume: bool = False, scheduler: str | None = None, dask_local: int | None = None,
              progress: bool = False, output: str | os.PathLike[str] | None = None):
    """Run a sweep and return its Dataset (bifurcation or timing).

    ``jobs``: local worker processes (joblib/loky; 1 = in this process).  ``scheduler`` /
    ``dask_local``: run on a Dask cluster instead.  ``output``: write the netCDF file there
    (a bifurcation sweep's path ending in ``.zarr``: a zarr store, the ``zarr`` extra) —
    a bifurcation sweep writes each chunk into it as the chunk finishes (the client holds a
    few chunks, whatever the number of points; a killed run leaves a valid file whose
    unfinished points have status ``not_run``, and ``resume`` computes just those) and
    returns the file opened lazily (close it); a timing sweep checkpoints its chunks in
    ``OUT.nc.parts`` and writes the file at the end.  Without ``output`` the Dataset is
    assembled in memory; ``checkpoint_dir`` then checkpoints each chunk there and ``resume``
    reuses them (fingerprint checked).  ``progress``: a tqdm bar on stderr.  The result does
    not depend on ``jobs``, the backend or the chunking (apart from ``wall_time``).
    """
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise fail("--jobs", jobs, "must be an integer >= 1")
    if dask_local is not None and (not isinstance(dask_local, int) or dask_local < 1):
        raise fail("--dask-local", dask_local, "must be an integer >= 1")
    if scheduler is not None and dask_local is not None:
        raise ValueError("--scheduler and --dask-local cannot be combined")
    kind = SWEEP_KINDS[spec.kind]
    if output is not None and is_zarr(output) and not kind.streams:
        raise ValueError(f"-o {os.fspath(output)}: zarr output is for bifurcation sweeps "
                         f"(they stream); a {spec.kind} sweep writes netCDF")
    if output is not None and kind.streams:
        return _streamed(spec, os.fspath(output), resume, jobs, scheduler, dask_local, progress)
    if output is not None:
        checkpoint_dir = checkpoint_dir_for(output)
    ds = _in_memory(spec, checkpoint_dir, resume, jobs, scheduler, dask_local, progress)
    if output is not None:
        write_sweep(ds, output)
        shutil.rmtree(checkpoint_dir, ignore_errors=True)
    return ds


def _in_memory(spec, checkpoint_dir, resume, jobs, scheduler, dask_local, progress):
    """Every chunk's arrays kept until the end, then one Dataset (checkpointed if asked)."""
    kind = SWEEP_KINDS[spec.kind]
    store = None
    if checkpoint_dir is not None:        # the chunking must not change between runs
        store = Checkpoints(os.fspath(checkpoint_dir), spec, kind.plan(spec, 1, None))
        store.check(resume)
    with Backend(jobs, scheduler, dask_local,
                 meanwhile=lambda: _warm(spec, jobs, scheduler, dask_local)) as backend:
        chunks = (list(store.chunks.values()) if store is not None
                  else kind.plan(spec, backend.workers, None))
        done = store.open() if store is not None else {}

        def finished(cid, arrays):
            if store is not None:
                store.save(cid, arrays)
            done[cid] = arrays

        carries = {cid: _last_carry(arrays) for cid, arrays in done.items()}
        _run_chunks(spec, backend, chunks, set(done), carries, {}, finished, progress)
    return kind.dataset(spec, done)


def _streamed(spec, output, resume, jobs, scheduler, dask_local, progress):
    """Each finished chunk written into ``output`` as it arrives; resumed from the file."""
    kind = SWEEP_KINDS[spec.kind]
    SweepFile.check(output, spec, resume)        # refuse before any work
    created = not os.path.exists(output)
    opened = []
    started = False

    def prepare():              # while a local cluster starts (a second or two each)
        _warm(spec, jobs, scheduler, dask_local)
        opened.append(SweepFile.open(output, spec, resume))

    try:
        with Backend(jobs, scheduler, dask_local, meanwhile=prepare) as backend:
            started = True
            sink = opened[0]
            chunks = kind.plan(spec, backend.workers, ~sink.done)
            _run_chunks(spec, backend, chunks, set(), {}, sink.starts,
                        lambda cid, arrays: sink.write(arrays), progress,
                        initial=int(np.sum(sink.done)))
    finally:
        if opened:
            opened[0].close()
            if created and not started:
                # the backend never started (a local cluster that failed): nothing of this
                # run is in the file, so it goes and the next run needs no --resume
                _remove_output(output)
    return open_output(output)


def _remove_output(path):
    """Remove a sweep output: a netCDF file or a zarr directory."""
    if os.path.isdir(path):
        shutil.rmtree(path, ignore_errors=True)
    elif os.path.exists(path):
        os.remove(path)


def _warm(spec, jobs, scheduler, dask_local):
    kind = SWEEP_KINDS[spec.kind]
    if kind.warm is not None and (jobs > 1 or scheduler is not None or dask_local is not None):
        kind.warm(spec)


def _run_chunks(spec, backend, chunks, done: set, carries: dict, starts: dict, finished,
                progress, initial=None):
    """Run the chunks not in ``done`` as a stream: a chunk is submitted once the chunk that
    hands it its start state has finished (continuation chains), and each result goes to
    ``finished(cid, arrays)`` as it arrives.  ``carries``: the state each finished chunk of
    a chain handed on; ``starts``: the start state of a chain resumed midway (by first id)."""
    kind = SWEEP_KINDS[spec.kind]
    work = dataclasses.replace(spec, text="")       # the file text stays in the parent
    n_modes = spec.n_modes_max
    by_id = {c.id: c for c in chunks}
    if initial is None:
        initial = sum(by_id[c].n_points for c in done if c in by_id)
    bar = tqdm(total=spec.n_points, initial=initial, unit="pt", disable=not progress,
               file=sys.stderr, dynamic_ncols=True,
               desc=os.path.basename(spec.source) if spec.source else "sweep")
    waiting = _Dependencies([c for c in chunks if c.id not in done], carries)

    def ready():
        return [(kind.compute, work, n_modes, c.id,
                 tuple((p[0], p[1], _start_state(carries, starts, p)) for p in c.pieces))
                for c in sorted(waiting.ready(), key=lambda c: -c.cost)]

    try:
        for cid, arrays in backend.stream(ready):
            carries[cid] = _last_carry(arrays)
            waiting.finished(cid)
            finished(cid, arrays)
            bar.update(by_id[cid].n_points)
    finally:
        bar.close()


class _Dependencies:
    """The chunks still to run, each released once every chunk it starts from has finished:
    chunks wait under the chunk they need, so a release costs its dependants, not a scan of
    every chunk (a continuation atlas has thousands of chained segments)."""

    def __init__(self, chunks, finished: dict):
        self._released = []
        self._unmet = {}
        self._dependants = collections.defaultdict(list)
        for c in chunks:
            needs = {p[2] for p in c.pieces if p[2] >= 0 and p[2] not in finished}
            if needs:
                self._unmet[c.id] = needs
                for cid in needs:
                    self._dependants[cid].append(c)
            else:
                self._released.append(c)

    def finished(self, cid: int) -> None:
        for c in self._dependants.pop(cid, ()):
            self._unmet[c.id].discard(cid)
            if not self._unmet[c.id]:
                del self._unmet[c.id]
                self._released.append(c)

    def ready(self) -> list:
        """The chunks released since the last call."""
        out, self._released = self._released, []
        return out


def _last_carry(arrays: dict) -> tuple | None:
    """The state a chunk's last point handed on (None: the next starts from its scene)."""
    if "carry_valid" not in arrays or not bool(arrays["carry_valid"][-1]):
        return None
    return (arrays["carry_eta"][-1].copy(), arrays["carry_deta"][-1].copy())


def _start_state(carries: dict, starts: dict, piece) -> tuple | None:
    """The state a piece of a chain starts from: what the previous chunk of the chain handed
    on, or, for a chain resumed midway, what its last finished point handed on."""
    ids, chained, previous = piece
    if not chained:
        return None
    if previous >= 0:
        return carries[previous]
    return starts.get(int(ids[0]))
