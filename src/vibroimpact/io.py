"""Files: the one netCDF reader and writer, atomic replacement, and the CF variable helper.

Every file the package writes goes through :func:`atomic_write` (a temp file beside the
target, flushed, renamed): a run that dies mid-write leaves the previous file (or none),
never a partial one, and the result gets the usual permissions (0666 less the umask), not
mkstemp's 0600.
"""

from __future__ import annotations

import os
import tempfile

import xarray as xr

DIMENSIONLESS = "1"
"""CF units of a dimensionless quantity (every model quantity is)."""


def atomic_write(path, write, suffix=""):
    """Call ``write(tmp_path)`` on a temp file in the target's folder, then rename it to path."""
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=suffix, dir=directory)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    try:
        write(tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    return path


def write_netcdf(ds, path, complevel: int | None = None):
    """Write a Dataset as netCDF4, atomically (a failed write leaves no partial file).

    ``complevel``: zlib-compress (with shuffle) every numeric variable at this level; the
    other variables (strings) are written without an encoding.
    """
    if complevel is not None:
        ds = ds.copy()
        for var in ds.variables.values():
            if var.dtype.kind in "fiub":
                var.encoding = {"zlib": True, "complevel": complevel, "shuffle": True}
            else:
                var.encoding = {}
    return atomic_write(path, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4"),
                        suffix=".nc")


def read_netcdf(path) -> xr.Dataset:
    """Open a netCDF file, load it into memory and close it (so it may be overwritten).

    ``FileNotFoundError`` if the path does not exist; anything else that stops the file from
    being read (a directory, not netCDF, damaged: the netCDF/HDF5 layer raises OSError,
    ValueError, RuntimeError or even AttributeError depending on where the damage is) is a
    one-line ``ValueError`` naming the path.
    """
    name = os.fspath(path)
    if not os.path.exists(name):
        raise FileNotFoundError(f"{name}: dataset file not found")
    if os.path.isdir(name):
        raise ValueError(f"{name}: is a directory, expected a netCDF file written by vibroimpact")
    try:
        ds = xr.open_dataset(name)
        with ds:
            return ds.load()
    except Exception as err:  # noqa: BLE001 - only reading the file is inside
        raise ValueError(f"{name}: cannot open as netCDF ({type(err).__name__}: "
                         f"{one_line(err)})") from None


def cf_variable(dims, data, long_name, units=DIMENSIONLESS, **attrs) -> xr.Variable:
    """A variable with CF-style ``long_name`` and ``units`` (then any further attributes)."""
    return xr.Variable(dims, data, {"long_name": long_name, "units": units, **attrs})


def one_line(exc) -> str:
    """An error's message on one line (some library messages, e.g. xarray's, span several)."""
    return " ".join(part.strip() for part in str(exc).splitlines() if part.strip())
