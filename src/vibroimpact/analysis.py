"""Reading and analysing the datasets the package writes (simulation, sweep, timing, convergence).

- :func:`open_results` opens a netCDF file written by vibroimpact, loads it into memory and
  closes the file (so it can be overwritten, on Windows too), and refuses anything else with
  a ``ValueError`` that names the path.
- :func:`result_kind` says which kind of dataset it is.
- :func:`orbit_labels` gives the ``"p/n"`` label of every point of a bifurcation sweep.
- :func:`impact_map` gives the forcing phase ``Omega t mod 2 pi`` and the velocity of every
  impact of a forced simulation (the impact map / Poincare section at impact).
- :func:`displacement_field` rebuilds ``w(x, t) = sum_j phi_j(x) eta_j(t)`` at any ``x`` from
  modal data (a simulation's final or sampled state, a sweep's final or last state, or any
  array of modal coordinates).

The model: ``phi_j(x) = sqrt(2) sin(j pi x)`` (:func:`vibroimpact.modal.mode_shapes`).
"""

from __future__ import annotations

import math
import os

import numpy as np
import xarray as xr

from . import modal
from .io import read_netcdf

__all__ = ["open_results", "result_kind", "orbit_labels", "impact_map", "displacement_field",
           "TWO_PI"]

TWO_PI = 2.0 * math.pi

KINDS = ("simulation", "bifurcation", "timing", "convergence", "continuation")
"""What :func:`result_kind` returns."""

_TITLES = {
    "vibroimpact simulation": "simulation",
    "vibroimpact bifurcation sweep": "bifurcation",
    "vibroimpact timing sweep": "timing",
    "vibroimpact modal convergence": "convergence",
    "vibroimpact continuation": "continuation",
}


# --------------------------------------------------------------------------- opening


def open_results(path: str | os.PathLike[str]) -> xr.Dataset:
    """Open a simulation, sweep, timing or convergence netCDF file written by vibroimpact.

    The data are loaded into memory and the file is closed before returning, so the file may
    be overwritten or deleted while the Dataset is in use.  Raises ``FileNotFoundError`` if
    the path does not exist and ``ValueError`` (naming the path) if it is not a netCDF file or
    not one of ours: a vibroimpact dataset has the attribute ``vibroimpact_version`` or a
    ``title`` starting with ``"vibroimpact"``.
    """
    name = os.fspath(path)
    ds = read_netcdf(name)
    if "vibroimpact_version" not in ds.attrs and not str(ds.attrs.get("title", "")).startswith("vibroimpact"):
        raise ValueError(f"{name}: not a vibroimpact dataset (no 'vibroimpact_version' attribute "
                         "and no 'vibroimpact ...' title; expected a file written by "
                         "'vibroimpact simulate', 'sweep' or 'convergence')")
    return current_names(ds)


RENAMED_DIMENSIONS = {"timing": {"method": "solver"}, "simulation": {"time": "t"}}
"""Dimensions renamed since earlier versions wrote them, by dataset kind (old -> new): a
``method`` dimension shadowed ``Dataset.sel``'s own keyword, and CF reserves ``time`` for
calendar time."""


def current_names(ds: xr.Dataset) -> xr.Dataset:
    """A dataset written by an earlier version with today's dimension names (the file itself
    is left as it is); a current dataset is returned unchanged."""
    try:
        renames = RENAMED_DIMENSIONS.get(result_kind(ds), {})
    except ValueError:
        return ds
    found = {old: new for old, new in renames.items() if old in ds.dims and new not in ds.dims}
    return ds.rename(found) if found else ds


def result_kind(ds: xr.Dataset) -> str:
    """``"simulation"``, ``"bifurcation"``, ``"timing"``, ``"convergence"`` or
    ``"continuation"`` (``ValueError`` if unknown)."""
    kind = ds.attrs.get("kind")
    if kind in KINDS:
        return str(kind)
    title = str(ds.attrs.get("title", ""))
    if title in _TITLES:
        return _TITLES[title]
    if "impact_time" in ds and "eta_final" in ds and "impact" in ds.dims:
        return "simulation"
    raise ValueError(f"title = {title!r}, kind = {kind!r}: not a recognised vibroimpact dataset "
                     f"(kinds: {', '.join(KINDS)})")


def _require(ds: xr.Dataset, kinds: tuple[str, ...], what: str) -> str:
    kind = result_kind(ds)
    if kind not in kinds:
        raise ValueError(f"{what} needs a {' or '.join(kinds)} dataset, got a {kind} dataset")
    return kind


# --------------------------------------------------------------------------- orbits


def orbit_labels(ds: xr.Dataset) -> xr.DataArray:
    """``"p/n"`` at every point of a bifurcation sweep: n impacts per orbit of p forcing periods.

    ``p`` is ``orbit_period`` (the smallest repeating period of the stroboscopic modal state,
    see :func:`vibroimpact.sweep.classify_orbit`) and ``n`` is ``orbit_impacts`` (or, in an
    older file without it, the impacts of the last ``p`` recorded periods).  Where no orbit was
    found (``orbit_period == 0``: quasi-periodic, chaotic, not settled or a failed point) the
    label is the empty string ``""`` -- the same convention as the sweep's own
    ``orbit_label`` variable (files written before this version spell it ``"(p,n)"``); this
    function always returns ``"p/n"`` (so ``"1/1"`` is the period-one orbit with one impact
    per period).
    """
    _require(ds, ("bifurcation",), "orbit_labels")
    if "orbit_period" in ds:
        p = np.asarray(ds["orbit_period"].values).astype(np.int64)
        if "orbit_impacts" in ds:
            n = np.asarray(ds["orbit_impacts"].values).astype(np.int64)
        elif "impacts" in ds and "period" in ds["impacts"].dims:
            imp = ds["impacts"].transpose(*ds["orbit_period"].dims, "period").values
            n = np.full(p.shape, -1, dtype=np.int64)
            for idx in np.ndindex(p.shape):
                if p[idx] > 0:
                    tail = imp[idx][-p[idx]:]
                    n[idx] = int(np.sum(tail)) if np.all(np.isfinite(tail)) else -1
        else:
            raise ValueError("orbit_labels: the dataset has orbit_period but neither orbit_impacts "
                             "nor impacts per period")
        labels = np.array([f"{a}/{b}" if a > 0 and b >= 0 else "" for a, b in zip(p.ravel(), n.ravel())],
                          dtype=str).reshape(p.shape)
        dims = ds["orbit_period"].dims
        coords = {d: ds[d] for d in dims if d in ds.coords}
    elif "orbit_label" in ds:
        raw = np.asarray(ds["orbit_label"].values, dtype=str)
        labels = np.array([_paren_to_slash(s) for s in raw.ravel()], dtype=str).reshape(raw.shape)
        dims = ds["orbit_label"].dims
        coords = {d: ds[d] for d in dims if d in ds.coords}
    else:
        raise ValueError("orbit_labels: the dataset has no orbit_period or orbit_label variable")
    if labels.dtype.itemsize == 0:       # every label empty: keep a string dtype netCDF can write
        labels = labels.astype("<U1")
    return xr.DataArray(labels, dims=dims, coords=coords, name="orbit_label",
                        attrs={"long_name": "p/n: n impacts per orbit of p forcing periods "
                                            "(empty: no orbit found)"})


def _paren_to_slash(label: str) -> str:
    text = label.strip()
    if not text or text.lower() == "none":
        return ""
    text = text.strip("()")
    parts = [s.strip() for s in text.replace("/", ",").split(",")]
    return f"{parts[0]}/{parts[1]}" if len(parts) == 2 else label


# --------------------------------------------------------------------------- impact map


def impact_map(ds: xr.Dataset) -> xr.Dataset:
    """Forcing phase and velocity at every impact of a forced simulation.

    Returns a Dataset on the ``impact`` dimension with ``phase`` = ``Omega t mod 2 pi`` in
    ``[0, 2 pi)`` (``Omega`` = the attribute ``forcing_omega``, ``t`` = ``impact_time``; the
    force is ``F sin(Omega t)``), ``velocity`` (``velocity_before``, the velocity at x_i just
    before the impact: the impact velocity), ``velocity_after`` and ``impact_time``.  An
    unforced scene (``forcing_amplitude == 0`` or ``forcing_omega == 0``) has no forcing
    phase: ``ValueError``.
    """
    _require(ds, ("simulation",), "impact_map")
    omega = float(ds.attrs.get("forcing_omega", 0.0))
    amplitude = float(ds.attrs.get("forcing_amplitude", 0.0))
    if not (omega > 0.0 and amplitude != 0.0 and math.isfinite(omega)):
        raise ValueError(f"impact_map: the scene is not forced (forcing_amplitude = {amplitude:g}, "
                         f"forcing_omega = {omega:g}), so the forcing phase at impact is undefined; "
                         "use impact_time and velocity_before directly")
    t = np.asarray(ds["impact_time"].values, dtype=np.float64)
    phase = np.mod(omega * t, TWO_PI)
    phase = np.where(phase >= TWO_PI, 0.0, phase)        # rounding guard: [0, 2 pi)
    coords = {"impact": ds["impact"]} if "impact" in ds.coords else {}
    data = {
        "phase": ("impact", phase, {"long_name": "forcing phase at impact, Omega t mod 2 pi",
                                    "units": "rad"}),
        "velocity": ("impact", np.asarray(ds["velocity_before"].values),
                     {"long_name": "impact velocity at x_i (just before impact)", "units": "1"}),
        "velocity_after": ("impact", np.asarray(ds["velocity_after"].values),
                           {"long_name": "velocity at x_i just after impact", "units": "1"}),
        "impact_time": ("impact", t, {"long_name": "time of impact", "units": "1"}),
    }
    return xr.Dataset(data, coords=coords, attrs={"forcing_omega": omega,
                                                  "forcing_amplitude": amplitude,
                                                  "title": "vibroimpact impact map"})


# --------------------------------------------------------------------------- w(x, t)


def _modal_array(data, velocity: bool, variable: str | None):
    """(DataArray over ..., mode) of modal coordinates and the mode numbers."""
    if isinstance(data, xr.Dataset):
        if variable is None:
            if velocity:
                variable = "eta_dot" if "eta_dot" in data else "eta_dot_final"
            else:
                variable = "eta" if "eta" in data else "eta_final"
        if variable not in data:
            have = ", ".join(v for v in data.data_vars if "mode" in data[v].dims) or "none"
            raise ValueError(f"displacement_field: the dataset has no variable {variable!r} "
                             f"(modal variables present: {have})")
        arr = data[variable]
        if "mode" not in arr.dims:
            raise ValueError(f"displacement_field: {variable!r} has no 'mode' dimension")
        if variable.endswith("_final") and "t_reached" in data.attrs and "t" not in arr.dims \
                and result_kind(data) == "simulation":
            arr = arr.assign_coords(t=float(data.attrs["t_reached"]))
    elif isinstance(data, xr.DataArray):
        if "mode" not in data.dims:
            raise ValueError("displacement_field: a DataArray of modal coordinates needs a "
                             "'mode' dimension")
        arr = data
    else:
        values = np.asarray(data, dtype=np.float64)
        if values.ndim == 0:
            raise ValueError("displacement_field: modal coordinates must be an array (last axis: "
                             "modes 1..n)")
        dims = tuple(f"dim_{i}" for i in range(values.ndim - 1)) + ("mode",)
        arr = xr.DataArray(values, dims=dims,
                           coords={"mode": np.arange(1, values.shape[-1] + 1)})
    if "mode" in arr.coords:
        modes = np.asarray(arr["mode"].values).astype(np.int64)
    else:
        modes = np.arange(1, arr.sizes["mode"] + 1)
    if modes.size and modes.min() < 1:
        raise ValueError("displacement_field: mode numbers must be >= 1")
    return arr, modes


def displacement_field(data, x, *, velocity: bool = False, variable: str | None = None) -> xr.DataArray:
    """``w(x, t) = sum_j phi_j(x) eta_j(t)`` at the points ``x`` (scalar or array in [0, 1]).

    ``data`` is one of:

    - a simulation Dataset: the sampled modal history ``eta`` (dims ``t, mode``) when the
      dataset has one, else ``eta_final`` (the state at ``t = t_reached``, returned with a
      scalar ``t`` coordinate);
    - a bifurcation sweep Dataset: ``eta_final`` (the state at the end of each point's run,
      forcing phase zero), or ``variable="eta_last"`` (the last stroboscopic sample);
    - a DataArray with a ``mode`` dimension, or an array whose last axis is modes 1..n.

    ``velocity=True`` rebuilds ``w_t`` from the modal velocities instead (``eta_dot``,
    ``eta_dot_final``, ``eta_dot_last``).  ``variable`` picks the modal variable explicitly.
    NaN modal entries of a point that has some finite ones are modes that point did not
    have (a ``beam.modes`` sweep pads with NaN) and count as zero; a point whose modal
    coordinates are all NaN (a failed point) gives NaN.

    Returns a DataArray with the dimensions of the modal data, ``mode`` replaced by ``x``.
    """
    arr, modes = _modal_array(data, velocity, variable)
    xs = np.asarray(x, dtype=np.float64)
    scalar = xs.ndim == 0
    xs = np.atleast_1d(xs)
    if xs.ndim != 1:
        raise ValueError(f"displacement_field: x must be a scalar or a 1-D array, got shape {xs.shape}")
    if not np.all(np.isfinite(xs)) or xs.min(initial=0.0) < 0.0 or xs.max(initial=0.0) > 1.0:
        raise ValueError("displacement_field: x must lie in [0, 1] (the beam)")
    top = int(modes.max()) if modes.size else 0
    phi = modal.mode_shapes(xs, max(top, 1))[:, modes - 1] if modes.size else np.zeros((xs.size, 0))
    arr = arr.transpose(..., "mode")
    values = np.asarray(arr.values, dtype=np.float64)
    missing = np.isnan(values)
    failed = np.all(missing, axis=-1, keepdims=False) if values.shape[-1] else np.zeros(values.shape[:-1], bool)
    w = np.where(missing, 0.0, values) @ phi.T                  # (..., x)
    w = np.where(failed[..., None], np.nan, w)
    dims = tuple(d for d in arr.dims if d != "mode") + ("x",)
    coords = {name: c for name, c in arr.coords.items() if "mode" not in c.dims}
    coords["x"] = ("x", xs, {"long_name": "position along the beam", "units": "1"})
    long_name = "velocity w_t(x, t)" if velocity else "displacement w(x, t)"
    out = xr.DataArray(w, dims=dims, coords=coords, name="w_dot" if velocity else "w",
                       attrs={"long_name": f"{long_name} rebuilt from the modal coordinates",
                              "units": "1"})
    if scalar:
        out = out.isel(x=0)
    return out
