"""The branch dataset: one ``point`` per continued orbit (the parameter as coordinate), the
located special points on ``special``; CF-clean like every file the package writes."""

from __future__ import annotations

import os

import numpy as np
import xarray as xr

from ..engine.dataset import file_attributes, scene_attributes
from ..io import DIMENSIONLESS, cf_flags, cf_label, write_netcdf
from ..io import cf_variable as _var
from ..modal import mode_shapes
from ..quantities import parameter as quantity
from ..sweep.points import STABLE_FLAGS
from ..sweep.spec import axis_names
from .branch import KINDS, Branch
from .spec import ContinuationSpec

TITLE = "vibroimpact continuation"
KIND = "continuation"


def _orbit_rows(points, n_modes: int, modes: np.ndarray, m: int):
    """Per-point arrays (scene modes for the state, 2n multipliers, m impacts)."""
    k = len(points)
    n_mult = 2 * modes.size
    out = {"eta": np.zeros((k, n_modes)), "eta_dot": np.zeros((k, n_modes)),
           "mu": np.full((k, n_mult), np.nan + 0j), "times": np.full((k, max(m, 1)), np.nan),
           "velocities": np.full((k, max(m, 1)), np.nan)}
    for i, p in enumerate(points):
        o = p.orbit
        out["eta"][i], out["eta_dot"][i] = o.eta, o.deta
        out["mu"][i, :o.multipliers.size] = o.multipliers
        out["times"][i, :o.impact_times.size] = o.impact_times
        out["velocities"][i, :o.impact_velocities.size] = o.impact_velocities
    return out


def _stable_code(orbit) -> int:
    return -1 if not np.all(np.isfinite(orbit.multipliers)) else int(orbit.stable)


def branch_dataset(spec: ContinuationSpec, branch: Branch) -> xr.Dataset:
    """The Dataset of a followed branch (see the README's *Datasets*)."""
    name = axis_names([spec.parameter])[0]
    points = branch.points
    n_modes = spec.base.beam.modes
    rows = _orbit_rows(points, n_modes, branch.modes, branch.impacts)
    specials = _orbit_rows([s.point for s in branch.specials], n_modes, branch.modes,
                           branch.impacts)
    phi = mode_shapes(spec.base.obstacle.x, n_modes) if spec.parameter != "obstacle.x" else None
    values = np.array([p.value for p in points])

    def strobe(eta, xs):
        if phi is not None:
            return eta @ phi
        return np.array([e @ mode_shapes(x, n_modes) for e, x in zip(eta, xs)])

    q = quantity(spec.parameter)
    param_attrs = {"long_name": q.long_name, "units": DIMENSIONLESS, "scene_path": spec.parameter}
    if q.scale != "none":
        param_attrs["scale"] = q.scale
    s_values = np.array([s.point.value for s in branch.specials])
    coords = {name: ("point", values, param_attrs),
              "multiplier": ("multiplier", np.arange(2 * branch.modes.size), {
                  "long_name": "rank of the Floquet multiplier by modulus (0: largest)",
                  "units": DIMENSIONLESS}),
              "mode": ("mode", np.arange(1, n_modes + 1),
                       {"long_name": "mode number j", "units": DIMENSIONLESS}),
              "impact": ("impact", np.arange(max(branch.impacts, 1)),
                         {"long_name": "impact number within one orbit", "units": DIMENSIONLESS}),
              f"special_{name}": ("special", s_values, {**param_attrs, "long_name":
                                                        f"{q.long_name} at the special point"})}
    if spec.parameter == "forcing.omega":
        ratio = {"long_name": "forcing frequency over the first natural frequency",
                 "units": DIMENSIONLESS, "comment": "Omega / omega_1, omega_1 = pi^2"}
        coords[f"{name}_ratio"] = ("point", values / np.pi**2, ratio)
        coords[f"special_{name}_ratio"] = ("special", s_values / np.pi**2, ratio)
    data = _point_variables(points, rows, strobe, values)
    data.update(_special_variables(branch, specials, strobe, s_values, points))
    attrs = file_attributes(TITLE, f"continuation {os.path.basename(spec.source)}")
    attrs.update(scene_attributes(spec.base, leave_out=[spec.parameter]))
    attrs.update(kind=KIND, parameter=spec.parameter, start=spec.start, stop=spec.stop,
                 period=spec.period, step=spec.step, max_points=spec.max_points,
                 impacts_per_orbit=branch.impacts, end_reason=branch.end_reason,
                 continuation_file=os.path.basename(spec.source), continuation_toml=spec.text,
                 simulated_modes=(branch.modes + 1).astype(np.int64),
                 method="pseudo-arclength continuation of multi-segment shooting (fixed impact "
                        "sequence); exact derivatives in the state, central differences in "
                        "the parameter; special points located along the branch by bracketing "
                        "(bisection-safeguarded false position) on their test functions")
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _point_variables(points, rows, strobe, values) -> dict:
    mu = rows["mu"]
    dims, mdims = ("point",), ("point", "mode")
    return {
        "arclength": _var(dims, np.array([p.arclength for p in points]),
                          "arclength along the branch (unknowns and parameter, Euclidean)"),
        "strobe_w": _var(dims, strobe(rows["eta"], values),
                         "displacement w at the stop x_i at forcing phase zero", scale="displacement"),
        "strobe_v": _var(dims, strobe(rows["eta_dot"], values),
                         "velocity dw/dt at the stop x_i at forcing phase zero", scale="velocity"),
        "eta": _var(mdims, rows["eta"], "modal displacement of the orbit at forcing phase zero",
                    scale="displacement"),
        "eta_dot": _var(mdims, rows["eta_dot"], "modal velocity of the orbit at forcing phase zero",
                        scale="velocity"),
        "impacts_per_orbit": _var(dims, np.full(len(points), rows["times"].shape[1] if
                                                np.any(np.isfinite(rows["times"])) else 0,
                                                dtype=np.int32),
                                  "impacts per orbit (fixed along the branch)"),
        "impact_time": _var(("point", "impact"), rows["times"],
                            "time of each impact of the orbit after forcing phase zero",
                            scale="time", comment="NaN: no impact"),
        "impact_velocity": _var(("point", "impact"), rows["velocities"],
                                "velocity at x_i just before each impact of the orbit",
                                scale="velocity", comment="NaN: no impact"),
        "multiplier_abs": _var(("point", "multiplier"), np.abs(mu),
                               "modulus of the Floquet multiplier (simulated modes)",
                               comment="NaN: the Jacobian is not available (e.g. at grazing)"),
        "multiplier_arg": _var(("point", "multiplier"), np.angle(mu), "argument of the Floquet "
                               "multiplier", "rad", comment="in (-pi, pi]"),
        "max_multiplier": _var(dims, np.abs(mu[:, 0]), "largest modulus of the multipliers"),
        "stable": cf_flags(dims, [_stable_code(p.orbit) for p in points],
                           "linear stability of the orbit (every |mu| < 1)", STABLE_FLAGS),
        "min_clearance": _var(dims, np.array([p.clearance for p in points]),
                              "smallest clearance from the stop at a maximum of the gap in flight",
                              scale="displacement", comment="inf: no flight has an interior maximum"),
        "min_impact_velocity": _var(dims, np.array([p.velocity for p in points]),
                                    "smallest impact velocity of the orbit", scale="velocity",
                                    comment="inf: no impact"),
        "bifurcation": cf_label(dims, [p.label for p in points],
                                f"special point at this point of the branch (\"\" or one of "
                                f"{', '.join(KINDS)})"),
        "newton_iterations": _var(dims, np.array([p.iterations for p in points], dtype=np.int32),
                                  "corrector iterations of the point"),
    }


def _label(dims, values, long_name):
    """A string variable that stays a string when empty (an empty object array would be
    written as float)."""
    var = cf_label(dims, values, long_name)
    return var.astype(str) if len(values) == 0 else var


def _special_variables(branch, rows, strobe, s_values, points) -> dict:
    sdims = ("special",)
    mu = rows["mu"]
    index = [next(i for i, p in enumerate(points) if p is s.point) for s in branch.specials]
    return {
        "special_kind": _label(sdims, [s.kind for s in branch.specials],
                                 f"kind of the special point ({', '.join(KINDS)})"),
        "special_detail": _label(sdims, [s.detail for s in branch.specials],
                                   "what happens at the special point"),
        "special_point": _var(sdims, np.array(index, dtype=np.int32),
                              "index of the special point on the point dimension"),
        "special_test": _var(sdims, np.array([s.test for s in branch.specials]),
                             "value of the test function at the located point (0 exactly at it)"),
        "special_strobe_w": _var(sdims, strobe(rows["eta"], s_values),
                                 "displacement w at the stop x_i at forcing phase zero",
                                 scale="displacement"),
        "special_eta": _var(("special", "mode"), rows["eta"],
                            "modal displacement at forcing phase zero", scale="displacement"),
        "special_eta_dot": _var(("special", "mode"), rows["eta_dot"],
                                "modal velocity at forcing phase zero", scale="velocity"),
        "special_multiplier_abs": _var(("special", "multiplier"), np.abs(mu),
                                       "modulus of the Floquet multiplier at the special point"),
        "special_multiplier_arg": _var(("special", "multiplier"), np.angle(mu),
                                       "argument of the Floquet multiplier at the special point",
                                       "rad"),
    }


def write_branch(ds: xr.Dataset, path: str | os.PathLike[str]) -> str:
    """Write a branch Dataset as compressed netCDF4, atomically."""
    return write_netcdf(ds, path, complevel=4)
