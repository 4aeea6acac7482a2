"""Files: the one netCDF reader and writer, atomic replacement, and the CF variable helper.

Every file the package writes goes through :func:`atomic_write` (a temp file beside the
target, flushed, renamed): a run that dies mid-write leaves the previous file (or none),
never a partial one, and the result gets the usual permissions (0666 less the umask), not
mkstemp's 0600.
"""

from __future__ import annotations

import os
import tempfile

import numpy as np
import xarray as xr

from ._version import __version__

DIMENSIONLESS = "1"
"""CF units of a dimensionless quantity (every model quantity is)."""
CONVENTIONS = "CF-1.11"
"""The CF version every file follows (checked by compliance-checker in tests/test_datasets.py)."""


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

    ``complevel``: zlib-compress (with shuffle) every numeric variable at this level.  The
    encoding follows CF (:func:`cf_encoding`).
    """
    ds = ds.copy()
    for name, var in ds.variables.items():
        var.encoding = cf_encoding(var, name in ds.dims, complevel)
    return atomic_write(path, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4"),
                        suffix=".nc")


def cf_encoding(var: xr.Variable, dimension_coordinate: bool, complevel: int | None) -> dict:
    """How one variable is stored: coordinates get no ``_FillValue`` (CF 2.5.1: they may not
    have missing values); float data variables keep xarray's NaN ``_FillValue`` (NaN is their
    missing value); a string coordinate variable is a character array (CF 6.1 labels; CF
    coordinate variables are numeric, and the netCDF string type breaks readers that test a
    coordinate for monotonicity); numeric variables are compressed at ``complevel``."""
    encoding = {}
    numeric = var.dtype.kind in "fiub"
    if dimension_coordinate:
        encoding["_FillValue"] = None
        if not numeric:
            encoding["dtype"] = "S1"
    if numeric and complevel is not None:
        encoding.update(zlib=True, complevel=complevel, shuffle=True)
    return encoding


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


def cf_variable(dims, data, long_name, units=DIMENSIONLESS, *, scale=None, **attrs) -> xr.Variable:
    """A variable with CF-style ``long_name`` and ``units`` (then any further attributes).

    ``scale``: how the value was made dimensionless, a key of ``quantities.SCALES`` (written
    as the attribute ``scale``; ``vibroimpact.to_si`` reads it).  Strings and flags have no
    units under CF: use :func:`cf_label` and :func:`cf_flags`.
    """
    head = {"long_name": long_name, "units": units}
    if scale is not None:
        head["scale"] = scale
    return xr.Variable(dims, data, {**head, **attrs}, fastpath=plain_numeric(data))


def plain_numeric(data) -> bool:
    """A numeric numpy array as it is: xarray's conversion of data into a Variable leaves it
    unchanged, so ``fastpath`` may skip it (most of the cost of a small variable)."""
    return type(data) is np.ndarray and data.dtype.kind in "fiub"


def cf_label(dims, data, long_name, **attrs) -> xr.Variable:
    """A string variable: a ``long_name`` and no ``units`` (CF: strings have none)."""
    return xr.Variable(dims, np.asarray(data, dtype=object), {"long_name": long_name, **attrs})


def cf_flags(dims, data, long_name, meanings: dict, **attrs) -> xr.Variable:
    """A CF flag variable: integer codes with ``flag_values`` and ``flag_meanings`` (code ->
    a word, no blanks), no ``units``."""
    codes = sorted(meanings)
    data = np.asarray(data, dtype=np.int8)
    return xr.Variable(dims, data, fastpath=plain_numeric(data), attrs={
        "long_name": long_name,
        "flag_values": np.array(codes, dtype=np.int8),
        "flag_meanings": " ".join(meanings[c] for c in codes), **attrs})


def history(what: str) -> str:
    """The CF ``history`` attribute: which package version wrote the file and how.  No
    timestamp: a resumed or Dask run must write the same Dataset as a plain run."""
    return f"vibroimpact {__version__}: {what}"


def one_line(exc) -> str:
    """An error's message on one line (some library messages, e.g. xarray's, span several)."""
    return " ".join(part.strip() for part in str(exc).splitlines() if part.strip())
