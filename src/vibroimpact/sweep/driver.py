"""``run_sweep``: plan the chunks, run them wave by wave on a backend (checkpointing each in
the parent), and assemble the Dataset of the sweep's kind."""

from __future__ import annotations

import dataclasses
import os
import sys

from tqdm import tqdm

from .backends import Backend
from .checkpoints import Checkpoints
from .kinds import SWEEP_KINDS
from .spec import SweepSpec, fail


def run_sweep(spec: SweepSpec, *, jobs: int = 1, checkpoint_dir: str | None = None,
              resume: bool = False, scheduler: str | None = None, dask_local: int | None = None,
              progress: bool = False):
    """Run a sweep and return its Dataset (bifurcation or timing).

    ``jobs``: local worker processes (joblib/loky; 1 = in this process).  ``scheduler`` /
    ``dask_local``: run on a Dask cluster instead.  ``checkpoint_dir``: write each finished
    chunk there; with ``resume`` the chunks already there are reused (fingerprint checked).
    ``progress``: a tqdm bar on stderr.  The result does not depend on ``jobs`` or the backend
    (apart from ``wall_time``).
    """
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise fail("--jobs", jobs, "must be an integer >= 1")
    if dask_local is not None and (not isinstance(dask_local, int) or dask_local < 1):
        raise fail("--dask-local", dask_local, "must be an integer >= 1")
    if scheduler is not None and dask_local is not None:
        raise ValueError("--scheduler and --dask-local cannot be combined")
    kind = SWEEP_KINDS[spec.kind]
    chunks = kind.plan(spec)
    store = None
    if checkpoint_dir is not None:
        store = Checkpoints(os.fspath(checkpoint_dir), spec, chunks)
        store.check(resume)
    work = dataclasses.replace(spec, text="")       # the file text stays in the parent
    n_modes = spec.n_modes_max
    if kind.warm is not None and (jobs > 1 or scheduler is not None or dask_local is not None):
        kind.warm(spec)
    with Backend(jobs, scheduler, dask_local) as backend:
        done = store.open() if store is not None else {}
        bar = tqdm(total=spec.n_points, initial=sum(chunks[c].n_points for c in done),
                   unit="pt", disable=not progress, file=sys.stderr, dynamic_ncols=True,
                   desc=os.path.basename(spec.source) if spec.source else "sweep")
        try:
            for wave in sorted({c.wave for c in chunks}):
                todo = sorted((c for c in chunks if c.wave == wave and c.id not in done),
                              key=lambda c: -c.cost)
                tasks = [(kind.compute, work, n_modes, c.id,
                          tuple((p[0], p[1], _start_state(done, p)) for p in c.pieces))
                         for c in todo]
                for cid, arrays in backend.map(tasks):
                    if store is not None:
                        store.save(cid, arrays)
                    done[cid] = arrays
                    bar.update(chunks[cid].n_points)
        finally:
            bar.close()
    return kind.dataset(spec, done)


def _start_state(done: dict, piece) -> tuple | None:
    """The state the previous chunk of a chain handed on (None: the scene's own)."""
    prev = piece[2]
    if prev < 0:
        return None
    r = done[prev]
    if not bool(r["carry_valid"][-1]):
        return None
    return (r["carry_eta"][-1].copy(), r["carry_deta"][-1].copy())
