"""File output: netCDF datasets written atomically (a temp file beside the target, flushed,
renamed).

A run that dies mid-write leaves the previous file (or none), never a partial one; the
result gets the usual permissions (0666 less the umask), not mkstemp's 0600.
"""

import os
import tempfile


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


def write_netcdf(ds, path):
    """Write a Dataset as netCDF4, atomically (a failed write leaves no partial file)."""
    return atomic_write(path, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4"),
                        suffix=".nc")
