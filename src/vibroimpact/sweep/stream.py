"""The streamed output of a bifurcation sweep: created at full size before the first point
runs, written chunk by chunk as the chunks finish, and read back on ``--resume`` to learn
which points are done — the output is its own checkpoint.

Every variable is created at the size of the whole grid and holds, until its point is
written, the value a point that was not run has (NaN, ``status = not_run``, ...).  A chunk's
rows are written in place (one block per rectangle of points: at most three for a chunk of a
grid sweep), its ``status`` last and the output flushed, so a run stopped at any moment
leaves a file that xarray reads and in which every point whose status is not ``not_run`` is
complete.  The client keeps nothing but the output open: memory does not grow with the
number of points.

``SweepFile`` holds what does not depend on the format (which points are done, the chains'
carried states, the refusals, the order of the writes); a store holds the format: a netCDF4
file (``NetcdfStore``, here) or, for an output path ending in ``.zarr``, a zarr directory
store (``zarr_store.ZarrStore``).
"""

from __future__ import annotations

import os
from typing import NamedTuple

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
from .zarr_store import ZarrStore, is_zarr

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
the second, and its rows of whole values of the second are whole storage chunks."""


class Planned(NamedTuple):
    """One data variable of the streamed output, as it is created."""

    name: str
    dims: tuple          # the point dimensions, then the variable's own
    shape: tuple
    dtype: np.dtype      # object: strings
    attrs: dict          # its CF attributes
    blank: object        # the value of a point not run (floats: NaN; strings: "")
    chunks: tuple        # storage chunk shape


class Layout(NamedTuple):
    """What a store creates: the coordinates and global attributes (``skeleton``, with their
    netCDF encodings) and the data variables."""

    skeleton: xr.Dataset
    variables: tuple     # of Planned


class Region(NamedTuple):
    """A rectangle of points of one chunk: ``index`` (one slice per point dimension) in the
    output, ``rows`` (a slice) among the chunk's rows sorted by point id, ``grid`` its sizes
    along (direction, parameter, parameter2), 1 where the sweep has no such dimension."""

    index: tuple
    rows: slice
    grid: tuple

    def block(self, values: np.ndarray) -> np.ndarray:
        """The region's rows laid out as the output holds them (point dimensions first)."""
        part = values[self.rows]
        nd, ni, nj = self.grid
        by_id = part.reshape((nd, nj, ni) + part.shape[1:])     # the parameter varies fastest
        shape = tuple(s.stop - s.start for s in self.index) + part.shape[1:]
        return np.moveaxis(by_id, 2, 1).reshape(shape)


class SweepFile:
    """A bifurcation sweep's streamed output, written point by point as chunks finish."""

    def __init__(self, path: str, spec: BifurcationSpec, store, done: np.ndarray,
                 starts: dict):
        self.path = path
        self.spec = spec
        self._store = store
        self.done = done           # (n_points,) bool by flat id
        self.starts = starts       # {first id of a chain's rest: the state to start it from}
        self._counts = status_counts(store.read("status").ravel()) if done.any() else {
            NOT_RUN: spec.n_points}

    @staticmethod
    def check(path: str, spec: BifurcationSpec, resume: bool) -> None:
        """Refuse, before any work, what ``open`` would: an unfinished run of this sweep
        without ``resume``; with ``resume``, an output that is not one of this sweep's;
        without, an output that may not be replaced (a zarr path holding something else)."""
        kind = store_for(path)
        kind.available(path)
        unfinished = _unfinished(kind, path, spec)
        if unfinished is not None and not resume:
            raise ValueError(f"{path}: holds an unfinished run of this sweep ({unfinished} of "
                             f"{spec.n_points} points not run); rerun with --resume to "
                             "continue it, or delete it to start over")
        if resume and os.path.exists(path):
            _opened(kind, path, spec, writable=False).close()
        elif not resume:
            kind.replaceable(path)

    @classmethod
    def open(cls, path: str, spec: BifurcationSpec, resume: bool) -> SweepFile:
        """The output to write: with ``resume`` this sweep's at ``path`` if there is one,
        else a new one (``check`` says beforehand what would be refused)."""
        kind = store_for(path)
        if resume and os.path.exists(path):
            store = _opened(kind, path, spec, writable=True)
            done = _flat(spec, store.read("status")) != NOT_RUN
            return cls(path, spec, store, done, _chain_starts(spec, store, done))
        kind.create(path, layout(spec))
        return cls(path, spec, kind.open(path, writable=True),
                   np.zeros(spec.n_points, dtype=bool), {})

    def write(self, arrays: dict) -> None:
        """Write one finished chunk's points (status last) and flush the output."""
        order = np.argsort(arrays["pid"], kind="stable")
        pid = np.asarray(arrays["pid"])[order]
        rows = {n: (v.dims[1:], v.values[order])         # by point id
                for n, v in bifurcation_rows(self.spec, arrays).items()}
        dims = point_dims(self.spec)
        regions = _regions(self.spec, pid)
        for names in ([n for n in rows if n != "status"], ["status"]):
            for region in regions:
                self._store.write(dict(zip(dims, region.index)), {
                    n: xr.Variable(dims + rows[n][0], region.block(rows[n][1])) for n in names})
        for code, count in status_counts(arrays["status"]).items():
            self._counts[code] = self._counts.get(code, 0) + count
        self._counts[NOT_RUN] -= pid.size
        self._store.set_attr("statuses", bifurcation_attrs(self.spec, self._counts)["statuses"])
        self._store.flush()

    def close(self) -> None:
        self._store.close()


def store_for(path: str):
    """The store class of an output path: zarr for a name ending in ``.zarr``, else netCDF."""
    return ZarrStore if is_zarr(path) else NetcdfStore


def open_output(path: str) -> xr.Dataset:
    """A streamed output opened lazily with xarray (close it)."""
    return store_for(path).open_dataset(path)


def layout(spec: BifurcationSpec) -> Layout:
    """The full-size variables of a sweep's output, every point not run."""
    n_modes = spec.n_modes_max
    skeleton = xr.Dataset(coords=bifurcation_coords(spec, n_modes),
                          attrs=bifurcation_attrs(spec, {NOT_RUN: spec.n_points}))
    for name, var in skeleton.variables.items():
        var.encoding = cf_encoding(var, name in skeleton.dims, COMPLEVEL or None)
    dims = point_dims(spec)
    planned = []
    for name, var in bifurcation_rows(spec, unfinished_points(spec, n_modes, 1)).items():
        full = dims + var.dims[1:]
        shape = tuple(skeleton.sizes[d] for d in full)
        kind = var.dtype.kind
        blank = np.nan if kind == "f" else "" if kind == "O" else var.values.reshape(-1)[0]
        planned.append(Planned(name, full, shape, var.dtype, dict(var.attrs), blank,
                               _storage_chunks(spec, list(shape[len(dims):]))))
    return Layout(skeleton, tuple(planned))


def _storage_chunks(spec: BifurcationSpec, extra: list[int]) -> tuple:
    """Storage chunk: ~CHUNK_POINTS points, whole along the first parameter (a sweep's
    chunks hold consecutive points of it), the other dimensions whole."""
    _, n1, n2 = spec.shape
    chunk = [1] if spec.continuation == "both" else []
    chunk.append(min(n1, CHUNK_POINTS))
    if len(spec.axes) > 1:
        chunk.append(1)
    return tuple(chunk + [max(1, e) for e in extra])


def _regions(spec: BifurcationSpec, pid: np.ndarray) -> list[Region]:
    """The sorted point ids as rectangles of the output: runs of consecutive ids at one
    (direction, value of the second parameter), and runs of whole rows of the first
    parameter at consecutive values of the second merged into one block."""
    nd, n1, n2 = spec.shape
    both = spec.continuation == "both"
    two_d = len(spec.axes) > 1
    d, rest = np.divmod(pid, n1 * n2)
    j, i = np.divmod(rest, n1)
    breaks = np.flatnonzero((np.diff(pid) != 1) | (np.diff(d) != 0) | (np.diff(j) != 0)) + 1
    runs = []      # [d, i0, i1, j0, j1, row0, row1]
    for a, b in zip(np.concatenate([[0], breaks]), np.concatenate([breaks, [pid.size]])):
        run = [int(d[a]), int(i[a]), int(i[b - 1]) + 1, int(j[a]), int(j[a]) + 1, int(a), int(b)]
        last = runs[-1] if runs else None
        if (last is not None and last[0] == run[0] and last[1:3] == [0, n1] == run[1:3]
                and last[4] == run[3] and last[6] == run[5]):
            last[4], last[6] = run[4], run[6]
        else:
            runs.append(run)
    return [Region(((slice(dd, dd + 1),) if both else ()) + (slice(i0, i1),)
                   + ((slice(j0, j1),) if two_d else ()), slice(r0, r1), (1, i1 - i0, j1 - j0))
            for dd, i0, i1, j0, j1, r0, r1 in runs]


def _flat(spec: BifurcationSpec, values: np.ndarray) -> np.ndarray:
    """A point variable read from the output, by flat point id."""
    nd, n1, n2 = spec.shape
    a = np.asarray(values).reshape(nd, n1, n2)       # (direction, parameter, parameter2)
    return np.moveaxis(a, 1, 2).reshape(-1)


def _opened(kind, path: str, spec: BifurcationSpec, writable: bool):
    """The output of this sweep at ``path``, open; anything else is a ValueError for
    ``--resume`` that says what to do."""
    try:
        store = kind.open(path, writable)
    except kind.ERRORS as err:
        raise ValueError(f"--resume: {path} cannot be opened as {kind.FORMAT} "
                         f"({one_line(err)}); delete it to start over") from None
    why = _foreign(store, spec)
    if why:
        store.close()
        raise ValueError(f"--resume: {path} {why}; delete it (or choose another -o) to "
                         "start over")
    return store


def _unfinished(kind, path: str, spec: BifurcationSpec) -> int | None:
    """How many points an output of this same sweep at ``path`` has not run (None: no such
    output, a finished one, or one of something else)."""
    if not kind.exists(path):
        return None
    try:
        store = kind.open(path, False)
    except kind.ERRORS:
        return None
    try:
        if _foreign(store, spec):
            return None
        left = int(np.sum(store.read("status") == NOT_RUN))
    finally:
        store.close()
    return left or None


def _foreign(store, spec: BifurcationSpec) -> str:
    """Why the open output is not a streamed output of this sweep ('' when it is)."""
    names = store.names()
    fingerprint = store.attr("fingerprint")
    if fingerprint is None or "status" not in names:
        return f"is not a vibroimpact sweep {store.FORMAT} output"
    if fingerprint != sweep_fingerprint(spec):
        return ("was written by a different sweep (the sweep file, its base scene or the "
                "vibroimpact version differ)")
    if spec.continuation != "none" and "carry_valid" not in names:
        return "has no continuation states to resume from"
    return ""


def _chain_starts(spec: BifurcationSpec, store, done: np.ndarray) -> dict:
    """For each chain resumed midway: its first point not done -> the state the chain's
    last finished point handed on (None: that point handed none on)."""
    if spec.continuation == "none":
        return {}
    starts = {}
    both = spec.continuation == "both"
    for chain in chains(spec):
        todo = np.flatnonzero(~done[chain])
        if todo.size == 0 or todo[0] == 0:
            continue
        d, i, j = unflat(spec, int(chain[todo[0] - 1]))
        index = ((d,) if both else ()) + (i,) + ((j,) if len(spec.axes) > 1 else ())
        starts[int(chain[todo[0]])] = (
            (store.read("carry_eta", index).astype(np.float64),
             store.read("carry_eta_dot", index).astype(np.float64))
            if int(store.read("carry_valid", index)) else None)
    return starts


# --------------------------------------------------------------------------- netCDF


class NetcdfStore:
    """A netCDF4 file (uncompressed, HDF5 chunks of ``_storage_chunks``), written in place."""

    FORMAT = "netCDF"
    ERRORS = (OSError,)

    def __init__(self, nc: netCDF4.Dataset):
        self._nc = nc
        for var in nc.variables.values():       # each storage chunk is written once or
            var.set_var_chunk_cache(size=CHUNK_CACHE)   # twice: caching them holds memory

    @staticmethod
    def available(path: str) -> None:
        """netCDF4 is a core dependency."""

    @staticmethod
    def exists(path: str) -> bool:
        return os.path.isfile(path)

    @staticmethod
    def replaceable(path: str) -> None:
        """Any file may be replaced by a new run."""

    @classmethod
    def open(cls, path: str, writable: bool) -> NetcdfStore:
        return cls(netCDF4.Dataset(path, "a" if writable else "r"))

    @staticmethod
    def open_dataset(path: str) -> xr.Dataset:
        return xr.open_dataset(path)

    @staticmethod
    def create(path: str, plan: Layout) -> None:
        """Create the file at full size, every point not run (atomically: a kill during the
        creation leaves no partial file)."""
        def write(tmp):
            plan.skeleton.to_netcdf(tmp, engine="netcdf4", format="NETCDF4")
            with netCDF4.Dataset(tmp, "a") as nc:
                _define_variables(nc, plan)

        atomic_write(path, write, suffix=".nc")

    def names(self) -> set:
        return set(self._nc.variables)

    def attr(self, name: str):
        return self._nc.getncattr(name) if name in self._nc.ncattrs() else None

    def read(self, name: str, index=Ellipsis) -> np.ndarray:
        return np.asarray(self._nc.variables[name][index])

    def write(self, region: dict, variables: dict) -> None:
        for name, var in variables.items():
            self._nc.variables[name][tuple(region[d] for d in var.dims if d in region)] = \
                var.values

    def set_attr(self, name: str, value) -> None:
        self._nc.setncattr(name, value)

    def flush(self) -> None:
        self._nc.sync()

    def close(self) -> None:
        if self._nc.isopen():
            self._nc.close()


def _define_variables(nc, plan: Layout) -> None:
    """Each data variable as xarray would write it (dtype, CF attributes, NaN fill for floats,
    the auxiliary coordinates named), set to its not-run value."""
    skeleton = plan.skeleton
    aux = [n for n in skeleton.coords if n not in skeleton.dims]
    if "coordinates" in nc.ncattrs():
        nc.delncattr("coordinates")
    for var in plan.variables:
        kind = var.dtype.kind
        if kind == "O":
            v = nc.createVariable(var.name, str, var.dims, chunksizes=var.chunks)
        else:
            v = nc.createVariable(var.name, var.dtype, var.dims, zlib=COMPLEVEL > 0,
                                  complevel=COMPLEVEL, shuffle=COMPLEVEL > 0,
                                  chunksizes=var.chunks,
                                  fill_value=np.nan if kind == "f" else False)
        attrs = dict(var.attrs)
        linked = [c for c in aux if set(skeleton[c].dims) <= set(var.dims)]
        if linked:
            attrs["coordinates"] = " ".join(linked)
        v.setncatts(attrs)
        if kind not in "fO":           # floats read NaN and strings "" where not written
            _fill(v, var.blank)


def _fill(var, value) -> None:
    """Set a variable to one value everywhere, a slab of the first dimension at a time."""
    rest = var.shape[1:]
    step = max(1, CHUNK_POINTS * 64 // max(1, int(np.prod(rest))))
    for a in range(0, var.shape[0], step):
        b = min(var.shape[0], a + step)
        slab = np.empty((b - a,) + rest, dtype=object if var.dtype is str else var.dtype)
        slab[...] = value
        var[a:b] = slab
