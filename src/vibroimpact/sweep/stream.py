"""The streamed output file of a bifurcation sweep: created at full size before the first point
runs, written chunk by chunk as the chunks finish, and read back on ``--resume`` to learn
which points are done — the file is its own checkpoint.

Every variable is created at the size of the whole grid and holds, until its point is
written, the value a point that was not run has (NaN, ``status = not_run``, ...).  A chunk's
rows are written in place (one hyperslab per run of consecutive points), its ``status`` last
and the file synced, so a run stopped at any moment leaves a file that ``xarray.open_dataset``
reads and in which every point whose status is not ``not_run`` is complete.  The client keeps
nothing but the file open: memory does not grow with the number of points.
"""

from __future__ import annotations

import os

import netCDF4
import numpy as np
import xarray as xr

from ..io import atomic_write, cf_encoding, one_line
from .bifurcation import BifurcationSpec, unflat
from .checkpoints import sweep_fingerprint
from .datasets import (bifurcation_attrs, bifurcation_coords, bifurcation_rows, point_dims,
                       status_counts)
from .planning import chains
from .points import unfinished_points
from .spec import NOT_RUN

COMPLEVEL = 0
"""zlib level of the streamed file: none.  The client writes every point, and compressing
took 3-4 times the rest of the write (20-24 us per point at levels 1-4 against 6 us
uncompressed, benchmarks/atlas_scaling.py) for 30 % smaller files: samples are not
compressible.  ``nccopy -d 1`` compresses a finished file."""
CHUNK_CACHE = 2**18
"""Bytes of HDF5 chunk cache per variable.  The default (16 MiB each, ~20 variables) filled
up as the file grew, so the client's memory grew with the number of points up to ~300 MB
more; a storage chunk is written once or twice, so a cache gains nothing."""
CHUNK_POINTS = 4096
"""Points per storage chunk along the first parameter (one value of the others): a sweep's
chunk, consecutive points of that parameter, touches one or two storage chunks per value of
the second."""


class SweepFile:
    """A bifurcation sweep's netCDF file, written point by point as chunks finish."""

    def __init__(self, path: str, spec: BifurcationSpec, nc: netCDF4.Dataset, done: np.ndarray,
                 starts: dict):
        self.path = path
        self.spec = spec
        self._nc = nc
        for var in nc.variables.values():       # each storage chunk is written once or
            var.set_var_chunk_cache(size=CHUNK_CACHE)   # twice: caching them holds memory
        self.done = done           # (n_points,) bool by flat id
        self.starts = starts       # {first id of a chain's rest: the state to start it from}
        self._counts = status_counts(nc.variables["status"][:].ravel()) if done.any() else {
            NOT_RUN: spec.n_points}

    @staticmethod
    def check(path: str, spec: BifurcationSpec, resume: bool) -> None:
        """Refuse, before any work, what ``open`` would: an unfinished run of this sweep
        without ``resume``; with ``resume``, a file that is not one of this sweep's."""
        unfinished = _unfinished(path, spec)
        if unfinished is not None and not resume:
            raise ValueError(f"{path}: holds an unfinished run of this sweep ({unfinished} of "
                             f"{spec.n_points} points not run); rerun with --resume to "
                             "continue it, or delete it to start over")
        if resume and os.path.exists(path):
            _opened(path, spec, "r").close()

    @classmethod
    def open(cls, path: str, spec: BifurcationSpec, resume: bool) -> SweepFile:
        """The file to write: with ``resume`` this sweep's file at ``path`` if there is one,
        else a new one (``check`` says beforehand what would be refused)."""
        if resume and os.path.exists(path):
            return cls._reopen(path, spec)
        _create(path, spec)
        nc = netCDF4.Dataset(path, "a")
        return cls(path, spec, nc, np.zeros(spec.n_points, dtype=bool), {})

    @classmethod
    def _reopen(cls, path: str, spec: BifurcationSpec) -> SweepFile:
        nc = _opened(path, spec, "a")
        done = _flat(spec, nc.variables["status"][:]) != NOT_RUN
        return cls(path, spec, nc, done, _chain_starts(spec, nc, done))

    def write(self, arrays: dict) -> None:
        """Write one finished chunk's points (status last) and sync the file."""
        rows = bifurcation_rows(self.spec, arrays)
        order = np.argsort(arrays["pid"], kind="stable")
        pid = np.asarray(arrays["pid"])[order]
        runs = _runs(self.spec, pid)
        for name, var in rows.items():
            if name != "status":
                _write_rows(self._nc.variables[name], var.values[order], runs)
        _write_rows(self._nc.variables["status"], rows["status"].values[order], runs)
        for code, count in status_counts(arrays["status"]).items():
            self._counts[code] = self._counts.get(code, 0) + count
        self._counts[NOT_RUN] -= pid.size
        self._nc.setncattr("statuses", bifurcation_attrs(self.spec, self._counts)["statuses"])
        self._nc.sync()

    def close(self) -> None:
        if self._nc.isopen():
            self._nc.close()


def _opened(path: str, spec: BifurcationSpec, mode: str) -> netCDF4.Dataset:
    """The file of this sweep at ``path``, open; any other file is a ValueError for
    ``--resume`` that says what to do."""
    try:
        nc = netCDF4.Dataset(path, mode)
    except OSError as err:
        raise ValueError(f"--resume: {path} cannot be opened as netCDF ({one_line(err)}); "
                         "delete it to start over") from None
    why = _foreign(nc, spec)
    if why:
        nc.close()
        raise ValueError(f"--resume: {path} {why}; delete it (or choose another -o) to "
                         "start over")
    return nc


def _create(path: str, spec: BifurcationSpec) -> None:
    """Create the file at full size, every point not run (atomically: a kill during the
    creation leaves no partial file)."""
    n_modes = spec.n_modes_max
    coords = bifurcation_coords(spec, n_modes)
    attrs = bifurcation_attrs(spec, {NOT_RUN: spec.n_points})
    skeleton = xr.Dataset(coords=coords, attrs=attrs)
    for name, var in skeleton.variables.items():
        var.encoding = cf_encoding(var, name in skeleton.dims, COMPLEVEL or None)
    prototype = bifurcation_rows(spec, unfinished_points(spec, n_modes, 1))

    def write(tmp):
        skeleton.to_netcdf(tmp, engine="netcdf4", format="NETCDF4")
        with netCDF4.Dataset(tmp, "a") as nc:
            _define_variables(nc, spec, prototype, skeleton)

    atomic_write(path, write, suffix=".nc")


def _define_variables(nc, spec: BifurcationSpec, prototype: dict, skeleton: xr.Dataset) -> None:
    """Each data variable as xarray would write it (dtype, CF attributes, NaN fill for floats,
    compression for numbers, the auxiliary coordinates named), set to its not-run value."""
    dims = point_dims(spec)
    sizes = {d: nc.dimensions[d].size for d in nc.dimensions}
    aux = [n for n in skeleton.coords if n not in skeleton.dims]
    if "coordinates" in nc.ncattrs():
        nc.delncattr("coordinates")
    for name, var in prototype.items():
        full = dims + var.dims[1:]
        kind = var.dtype.kind
        chunks = _storage_chunks(spec, [sizes[d] for d in var.dims[1:]])
        if kind == "O":
            v = nc.createVariable(name, str, full, chunksizes=chunks)
        else:
            v = nc.createVariable(name, var.dtype, full, zlib=COMPLEVEL > 0,
                                  complevel=COMPLEVEL, shuffle=COMPLEVEL > 0, chunksizes=chunks,
                                  fill_value=np.nan if kind == "f" else False)
        attrs = dict(var.attrs)
        linked = [c for c in aux if set(skeleton[c].dims) <= set(full)]
        if linked:
            attrs["coordinates"] = " ".join(linked)
        v.setncatts(attrs)
        if kind not in "fO":           # floats read NaN and strings "" where not written
            _fill(v, var.values[0])


def _storage_chunks(spec: BifurcationSpec, extra: list[int]) -> list[int]:
    """Storage chunk: ~CHUNK_POINTS points, whole along the first parameter (a sweep's
    chunks hold consecutive points of it), the other dimensions whole."""
    _, n1, n2 = spec.shape
    c1 = min(n1, CHUNK_POINTS)
    chunk = [1] if spec.continuation == "both" else []
    chunk.append(c1)
    if len(spec.axes) > 1:
        chunk.append(1)
    return chunk + [max(1, e) for e in extra]


def _fill(var, value) -> None:
    """Set a variable to one value everywhere, a slab of the first dimension at a time."""
    rest = var.shape[1:]
    step = max(1, CHUNK_POINTS * 64 // max(1, int(np.prod(rest))))
    for a in range(0, var.shape[0], step):
        b = min(var.shape[0], a + step)
        slab = np.empty((b - a,) + rest, dtype=object if var.dtype is str else var.dtype)
        slab[...] = value
        var[a:b] = slab


def _runs(spec: BifurcationSpec, pid: np.ndarray) -> list[tuple]:
    """The sorted point ids as runs of consecutive ids at one (direction, grid value): each
    run is one hyperslab (index tuple of the point dimensions) and its slice of the rows."""
    nd, n1, n2 = spec.shape
    both = spec.continuation == "both"
    two_d = len(spec.axes) > 1
    d, rest = np.divmod(pid, n1 * n2)
    j, i = np.divmod(rest, n1)
    breaks = np.flatnonzero((np.diff(pid) != 1) | (np.diff(d) != 0) | (np.diff(j) != 0)) + 1
    runs = []
    for a, b in zip(np.concatenate([[0], breaks]), np.concatenate([breaks, [pid.size]])):
        index = ((int(d[a]),) if both else ()) + (slice(int(i[a]), int(i[b - 1]) + 1),)
        if two_d:
            index += (int(j[a]),)
        runs.append((index, slice(int(a), int(b))))
    return runs


def _write_rows(var, rows: np.ndarray, runs: list[tuple]) -> None:
    for index, part in runs:
        var[index] = rows[part]


def _flat(spec: BifurcationSpec, values: np.ndarray) -> np.ndarray:
    """A point variable read from the file, by flat point id."""
    nd, n1, n2 = spec.shape
    a = np.asarray(values).reshape(nd, n1, n2)       # (direction, parameter, parameter2)
    return np.moveaxis(a, 1, 2).reshape(-1)


def _unfinished(path: str, spec: BifurcationSpec) -> int | None:
    """How many points a file of this same sweep at ``path`` has not run (None: no such
    file, a finished one, or a file of something else — those are simply replaced)."""
    if not os.path.isfile(path):
        return None
    try:
        with netCDF4.Dataset(path) as nc:
            if _foreign(nc, spec):
                return None
            left = int(np.sum(nc.variables["status"][:] == NOT_RUN))
    except OSError:
        return None
    return left or None


def _foreign(nc, spec: BifurcationSpec) -> str:
    """Why the open file is not a streamed file of this sweep ('' when it is)."""
    attrs = nc.ncattrs()
    if "fingerprint" not in attrs or "status" not in nc.variables:
        return "is not a vibroimpact sweep file"
    if nc.getncattr("fingerprint") != sweep_fingerprint(spec):
        return ("was written by a different sweep (the sweep file, its base scene or the "
                "vibroimpact version differ)")
    if spec.continuation != "none" and "carry_valid" not in nc.variables:
        return "has no continuation states to resume from"
    return ""


def _chain_starts(spec: BifurcationSpec, nc, done: np.ndarray) -> dict:
    """For each chain resumed midway: its first point not done -> the state the chain's
    last finished point handed on (None: that point handed none on)."""
    if spec.continuation == "none":
        return {}
    starts = {}
    valid = nc.variables["carry_valid"]
    eta = nc.variables["carry_eta"]
    deta = nc.variables["carry_eta_dot"]
    both = spec.continuation == "both"
    for chain in chains(spec):
        todo = np.flatnonzero(~done[chain])
        if todo.size == 0 or todo[0] == 0:
            continue
        last = int(chain[todo[0] - 1])
        d, i, j = unflat(spec, last)
        index = ((d,) if both else ()) + (i,) + ((j,) if len(spec.axes) > 1 else ())
        starts[int(chain[todo[0]])] = ((np.asarray(eta[index], dtype=np.float64),
                                        np.asarray(deta[index], dtype=np.float64))
                                       if int(valid[index]) else None)
    return starts
