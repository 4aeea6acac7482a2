"""The zarr output of a streamed bifurcation sweep (an output path ending in ``.zarr``): a
zarr v3 directory store with the variables, attributes and not-run values of the netCDF
file, for object stores and readers that want one object per storage chunk.

xarray creates it at full size from a lazy (dask) template with ``compute=False``: only the
metadata and the coordinates are written, every data chunk reads as its array's fill value,
which is the not-run value (NaN, ``status = not_run``, ...).  Each finished chunk is written
by xarray's region writes, a rectangle of points at a time; a storage chunk spans whole rows
of the first parameter (``stream._storage_chunks``), so only the first and last row of a
sweep's chunk are read back and merged.  The metadata is consolidated at the creation (the
arrays' metadata never changes; the group's attributes are rewritten with it), so
``xarray.open_zarr`` reads one document.  zarr and dask are optional (the ``zarr`` extra).
"""

from __future__ import annotations

import os
import shutil
import tempfile
import warnings

import numpy as np
import xarray as xr

ZARR_EXTRA = "pip install 'vibroimpact[zarr]'"
COMPRESSORS = None
"""No compression, as in the netCDF file: the samples are not compressible and the client
writes every point."""


def is_zarr(path) -> bool:
    """Whether an output path names a zarr store (its name ends in ``.zarr``)."""
    return os.fspath(path).rstrip("/" + os.sep).endswith(".zarr")


class ZarrStore:
    """A zarr directory store written in place by xarray's region writes."""

    FORMAT = "zarr"
    ERRORS = (OSError, ValueError, KeyError, TypeError)
    """What opening a damaged store raises (zarr's own errors are ValueErrors; a broken
    metadata document a JSON, key or type error)."""

    def __init__(self, path: str, group):
        self.path = path
        self._group = group

    @staticmethod
    def available(path: str) -> None:
        """A one-line error naming the extra when zarr or dask is not installed."""
        try:
            import dask.array  # noqa: F401
            import zarr  # noqa: F401
        except ImportError:
            raise ValueError(f"-o {path}: zarr output needs the optional zarr extra: "
                             f"{ZARR_EXTRA}") from None

    @staticmethod
    def exists(path: str) -> bool:
        return os.path.isdir(path)

    @classmethod
    def replaceable(cls, path: str) -> None:
        """A new run replaces a vibroimpact sweep store, never another directory or file."""
        if not os.path.lexists(path):
            return
        try:
            store = cls.open(path, False)
        except cls.ERRORS:
            store = None
        ours = store is not None and store.attr("fingerprint") is not None
        if store is not None:
            store.close()
        if not ours:
            raise ValueError(f"-o {path}: exists and is not a vibroimpact sweep zarr store "
                             "(it is not replaced); delete it or choose another -o")

    @classmethod
    def open(cls, path: str, writable: bool) -> ZarrStore:
        import zarr

        if not os.path.isdir(path):
            raise NotADirectoryError("not a directory")
        return cls(path, zarr.open_group(path, mode="r+" if writable else "r"))

    @staticmethod
    def open_dataset(path: str) -> xr.Dataset:
        return xr.open_zarr(path)

    @classmethod
    def create(cls, path: str, plan) -> None:
        """Create the store at full size, every point not run: built in a temporary folder
        beside ``path`` and renamed into place (a kill leaves no partial store at ``path``)."""
        parent = os.path.dirname(os.path.abspath(path))
        tmp = tempfile.mkdtemp(prefix=".tmp-", suffix=".zarr", dir=parent)
        try:
            with warnings.catch_warnings():      # consolidated metadata: zarr's v3 extension
                warnings.filterwarnings("ignore", "Consolidated metadata")
                _template(plan).to_zarr(tmp, mode="w", compute=False, consolidated=True,
                                        zarr_format=3)
            _replace(tmp, path)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise

    def names(self) -> set:
        return set(self._group.array_keys())

    def attr(self, name: str):
        return self._group.attrs.get(name)

    def read(self, name: str, index=Ellipsis) -> np.ndarray:
        return np.asarray(self._group[name][index])

    def write(self, region: dict, variables: dict) -> None:
        """xarray's region write; ``consolidated=True`` opens the store from its consolidated
        metadata (listing the arrays took a third of the write) and consolidates it again."""
        xr.Dataset(variables).to_zarr(self.path, region=region, mode="r+", consolidated=True)

    def set_attr(self, name: str, value) -> None:
        """One atomic write of the group's document, its consolidated metadata kept (the
        group was opened from it): a kill never leaves a store without it."""
        self._group.attrs[name] = value

    def flush(self) -> None:
        """Nothing to do: zarr writes each chunk file and document atomically, and the
        arrays' metadata, consolidated at the creation, never changes."""

    def close(self) -> None:
        """Nothing is held open between writes."""


def _template(plan) -> xr.Dataset:
    """The output as a lazy Dataset: the coordinates and attributes of the netCDF file, each
    data variable a dask array of its not-run value, its zarr fill value the same (integers
    are not masked: zarr v3's fill value is not netCDF's ``_FillValue``)."""
    import dask.array as da

    ds = plan.skeleton.copy()
    for var in ds.variables.values():       # string coordinates: zarr strings, not characters
        var.encoding = {k: v for k, v in var.encoding.items() if k != "dtype"}
    for var in plan.variables:
        lazy = da.full(var.shape, var.blank, dtype=np.dtypes.StringDType() if var.dtype.kind == "O" else var.dtype, chunks=-1)
        ds[var.name] = xr.Variable(var.dims, lazy, dict(var.attrs))
        ds[var.name].encoding = {"chunks": var.chunks, "fill_value": var.blank,
                                 "compressors": COMPRESSORS}
        if var.dtype.kind == "O":
            ds[var.name].encoding["dtype"] = str
    return ds


def _replace(tmp: str, path: str) -> None:
    """Move the new store ``tmp`` to ``path``, the store there (if any) out of the way first."""
    if not os.path.lexists(path):
        os.rename(tmp, path)
        return
    old = tempfile.mkdtemp(prefix=".old-", dir=os.path.dirname(os.path.abspath(path)))
    os.rename(path, os.path.join(old, "store"))
    os.rename(tmp, path)
    shutil.rmtree(old, ignore_errors=True)
