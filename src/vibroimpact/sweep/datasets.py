"""Dataset assembly: the finished chunks of a sweep gathered into one CF-style xarray.Dataset
per kind (bifurcation, timing), and the compressed netCDF file of one."""

from __future__ import annotations

import os
import warnings

import numpy as np
import xarray as xr

from ..engine import stability as stab
from ..engine.dataset import file_attributes, scene_attributes
from ..io import DIMENSIONLESS, cf_flags, cf_label, write_netcdf
from ..io import cf_variable as _var
from ..kernels import status as st
from ..quantities import parameter
from .bifurcation import BifurcationSpec
from .points import LYAPUNOV_METHODS, STABLE_FLAGS
from .cases import FLOOR_NOTE, FLOORS
from .checkpoints import sweep_fingerprint
from .spec import NOT_RUN, STATUS_NAMES, SweepSpec
from .timing import NO_SETTING, TIMING_STATUS_NAMES, TimingSpec

MATCHING = "matched impacts: mutual nearest neighbours in time"
TIMING_VARIABLES = {       # name: (long_name, comment, scale kind or None)
    "impacts": ("impacts in the run (impacts_total of the warm-up run)",
                "-1: no such case (beyond the method's ladder) or the run raised", None),
    "steps": ("steps of the run (certified steps for exact/scan, accepted steps for rk4/dopri5)",
              "-1: no such case or the run raised", None),
    "rejected_steps": ("steps rejected by the dopri5 error control (0 for other methods)",
                       "-1: no such case or the run raised", None),
    "error": ("max |w(x_i, t) - w_exact(x_i, t)| against the exact method (same law and modes)",
              "over {samples} evenly spaced times in [0, t_end]", "displacement"),
    "impact_time_error": ("max over the exact impacts of the distance to the nearest impact of "
                          "the case", "inf: the case found no impact and exact found some; "
                          "penalty law: contact start times", "time"),
    "missed_impacts": ("exact impacts with no matching impact of the case",
                       f"{MATCHING}; e.g. scan stepping over a grazing impact", None),
    "extra_impacts": ("impacts of the case with no matching exact impact", MATCHING, None),
    "state_error": ("max over matched impacts of |v+ - v+_exact| / max |v-_exact|",
                    "v-/v+: velocity at x_i before/after the impact (penalty: contact entry/exit); "
                    f"{MATCHING}; NaN without a match", None),
    "energy_error": ("|E_final - E_final_exact| / max(E_initial, E_final_exact)",
                     "E: modal energy plus the penalty spring's stored energy, at t_end", None),
}


def write_sweep(ds, path: str | os.PathLike[str], complevel: int = 4) -> str:
    """Write a sweep Dataset as compressed netCDF4, atomically (temp file, then rename)."""
    return write_netcdf(ds, path, complevel=complevel)


def _gather(spec: SweepSpec, done: dict) -> dict:
    """Concatenate the chunk arrays and put every point at its flat id."""
    parts = [done[c] for c in sorted(done)]
    pid = np.concatenate([p["pid"] for p in parts])
    if pid.size != spec.n_points or np.unique(pid).size != pid.size:
        raise RuntimeError("sweep: finished chunks do not cover every point exactly once")
    order = np.argsort(pid)
    out = {}
    for key in parts[0]:
        values = np.concatenate([p[key] for p in parts])
        out[key] = values[order]
    return out


def _status_var(codes, dims, names_of: dict, long_name: str, meaning) -> xr.Variable:
    """A CF flag variable of status codes; ``meaning(code)`` is its comment entry."""
    names = sorted(names_of)
    return cf_flags(dims, codes, long_name, names_of,
                    comment="; ".join(f"{names_of[c]}: {meaning(c)}"
                                      for c in names if c != st.CAPACITY))


def _common_attrs(spec: SweepSpec, title: str) -> dict:
    """File attributes, then the base scene's values less the swept ones (coordinates)."""
    source = os.path.basename(spec.source)
    attrs = file_attributes(title, f"{spec.kind} sweep {source}")
    attrs.update(scene_attributes(spec.base, leave_out=[a.path for a in spec.axes]))
    attrs.update(kind=spec.kind, sweep_file=source, sweep_toml=spec.text,
                 fingerprint=sweep_fingerprint(spec))
    return attrs


def _axis_coords(axis) -> dict:
    """The coordinate of a swept scene field: its quantity's long_name and scale, the
    dotted path; a forcing-frequency axis also gets ``omega_ratio`` = Omega / omega_1."""
    q = parameter(axis.path)
    if not axis.numeric:
        return {axis.name: (axis.name, np.array(axis.values, dtype=object),
                            {"long_name": q.long_name, "scene_path": axis.path})}
    attrs = {"long_name": q.long_name, "units": DIMENSIONLESS, "scene_path": axis.path}
    if q.scale != "none":
        attrs["scale"] = q.scale
    values = np.array(axis.values)
    coords = {axis.name: (axis.name, values, attrs)}
    if axis.path == "forcing.omega":
        coords[f"{axis.name}_ratio"] = (axis.name, values / np.pi**2, {
            "long_name": "forcing frequency over the first natural frequency",
            "units": DIMENSIONLESS, "comment": "Omega / omega_1, omega_1 = pi^2"})
    return coords


# --------------------------------------------------------------------------- bifurcation


def bifurcation_dataset(spec: BifurcationSpec, done: dict) -> xr.Dataset:
    """Points on (direction,) parameter[, parameter2]; samples on ``period``, modal vectors
    on ``mode``."""
    g = _gather(spec, done)
    nd, n1, n2 = spec.shape
    two_d = len(spec.axes) > 1
    both = spec.continuation == "both"

    def shaped(values, extra=()):
        a = np.asarray(values).reshape((nd, n2, n1) + tuple(extra))
        a = np.moveaxis(a, 2, 1)            # (nd, n1, n2, ...)
        if not two_d:
            a = a[:, :, 0]
        if not both:
            a = a[0]
        return a

    data = _point_variables(spec, g, shaped, point_dims(spec))
    return xr.Dataset(data, coords=bifurcation_coords(spec, g["eta_last"].shape[1]),
                      attrs=bifurcation_attrs(spec, status_counts(g["status"])))


def point_dims(spec: BifurcationSpec) -> tuple[str, ...]:
    """The dimensions of one point: (direction,) parameter[, parameter2]."""
    both = spec.continuation == "both"
    return (("direction",) if both else ()) + tuple(a.name for a in spec.axes)


def bifurcation_rows(spec: BifurcationSpec, g: dict) -> dict[str, xr.Variable]:
    """The variables of the points in ``g`` (a chunk's arrays), one row per point on a
    leading dimension ``point``: what a streamed file writes at those points' places."""
    return _point_variables(spec, g, lambda values, extra=(): np.asarray(values), ("point",))


def _point_variables(spec: BifurcationSpec, g: dict, shaped, dims) -> dict[str, xr.Variable]:
    data = _bifurcation_variables(spec, g, shaped, dims)
    if spec.stability:
        data.update(_stability_variables(g, shaped, dims))
    if spec.continuation != "none":
        data.update(_carry_variables(g, shaped, dims))
    return data


def bifurcation_coords(spec: BifurcationSpec, n_modes: int) -> dict:
    """The coordinates of a bifurcation sweep's Dataset (``n_modes``: its modal vectors'
    length, the largest number of modes of any point)."""
    rec = spec.record_periods
    coords = {}
    for axis in spec.axes:
        coords.update(_axis_coords(axis))
    coords["period"] = ("period", np.arange(spec.transient_periods, spec.transient_periods + rec),
                        {"long_name": "forcing period index k of the sample at t = k 2 pi / omega",
                         "units": DIMENSIONLESS})
    coords["mode"] = ("mode", np.arange(1, n_modes + 1),
                      {"long_name": "mode number j", "units": DIMENSIONLESS})
    if spec.stability:
        coords["multiplier"] = ("multiplier", np.arange(2 * n_modes), {
            "long_name": "rank of the Floquet multiplier by modulus (0: largest)",
            "units": DIMENSIONLESS})
    if spec.continuation == "both":
        coords["direction"] = ("direction", np.array(["up", "down"], dtype=object),
                               {"long_name": "continuation direction"})
    return coords


def status_counts(codes) -> dict[int, int]:
    """How many points have each status code."""
    values, counts = np.unique(np.asarray(codes), return_counts=True)
    return {int(v): int(c) for v, c in zip(values, counts)}


def bifurcation_attrs(spec: BifurcationSpec, counts: dict[int, int]) -> dict:
    """The global attributes of a bifurcation sweep's Dataset (``counts``: points per status)."""
    attrs = _common_attrs(spec, "vibroimpact bifurcation sweep")
    attrs.update(
        parameter=spec.axes[0].path, parameter2=spec.axes[1].path if len(spec.axes) > 1 else "",
        continuation=spec.continuation, transient_periods=spec.transient_periods,
        record_periods=spec.record_periods, max_period=spec.max_period, tolerance=spec.tolerance,
        points=spec.n_points, stability=int(spec.stability),
        statuses=", ".join(f"{STATUS_NAMES[c]} {counts[c]}" for c in sorted(STATUS_NAMES)
                           if counts.get(c)),
    )
    return attrs


def _carry_variables(g: dict, shaped, point_dims) -> dict:
    """The state each point of a continuation chain hands on to the next (what a resumed run
    starts the rest of a chain from)."""
    mdims = point_dims + ("mode",)
    nm = g["carry_eta"].shape[1]
    note = ("forcing phase zero; the end state of a run with status ok, else its last finite "
            "sample; zero padded beyond the point's modes")
    return {
        "carry_valid": cf_flags(point_dims, shaped(np.asarray(g["carry_valid"], dtype=np.int8)),
                                "whether the point hands a state on to the next point of its "
                                "continuation chain", {0: "no", 1: "yes"},
                                comment="no: the next point starts from the scene's own state"),
        "carry_eta": _var(mdims, shaped(g["carry_eta"], (nm,)),
                          "modal displacement handed on to the next point of the chain",
                          scale="displacement", comment=note),
        "carry_eta_dot": _var(mdims, shaped(g["carry_deta"], (nm,)),
                              "modal velocity handed on to the next point of the chain",
                              scale="velocity", comment=note),
    }


def _point_status_meaning(code: int) -> str:
    if code == NOT_RUN:
        return "not computed yet (the run stopped before this point; --resume computes it)"
    return st.MESSAGES.get(code, "the point raised an exception (see message)")


def _bifurcation_variables(spec: BifurcationSpec, g: dict, shaped, point_dims) -> dict:
    rec = spec.record_periods
    pdims = point_dims + ("period",)
    mdims = point_dims + ("mode",)
    strobe = shaped(g["strobe"], (rec, 2))
    nm = g["eta_last"].shape[1]
    return {
        "strobe_w": _var(pdims, strobe[..., 0], "displacement w at the stop x_i at forcing phase zero",
                         scale="displacement"),
        "strobe_v": _var(pdims, strobe[..., 1], "velocity dw/dt at the stop x_i at forcing phase zero",
                         scale="velocity"),
        "impacts": _var(pdims, shaped(g["impacts"], (rec,)),
                        "impacts in the forcing period starting at this sample",
                        comment="NaN: period not completed (the run stopped earlier)"),
        "max_impact_velocity": _var(pdims, shaped(g["max_impact_velocity"], (rec,)),
                                    "largest pre-impact velocity at x_i in the forcing period",
                                    scale="velocity", comment="NaN: no impact in the period, or period not completed"),
        "orbit_period": _var(point_dims, shaped(g["orbit_period"]).astype(np.int16),
                             "smallest repeating period of the stroboscopic modal state, in forcing periods",
                             comment=f"0: none up to min(max_period, record_periods // 2) = "
                                     f"{min(spec.max_period, rec // 2)} within tolerance "
                                     f"{spec.tolerance:g} (quasi-periodic, chaotic, not settled, or "
                                     "the run did not finish)"),
        "orbit_impacts": _var(point_dims, shaped(g["orbit_impacts"]).astype(np.int32),
                              "impacts per orbit period: n of the p/n label",
                              comment="-1 where orbit_period is 0"),
        "orbit_label": cf_label(point_dims, shaped(np.array(
            [f"{p}/{n}" if p else "" for p, n in zip(g["orbit_period"], g["orbit_impacts"])],
            dtype=object)), "p/n: n impacts per p forcing periods (\"\" if no orbit)"),
        "status": _status_var(shaped(g["status"]), point_dims, STATUS_NAMES, "simulation status",
                              _point_status_meaning),
        "message": cf_label(point_dims, shaped(np.asarray(g["message"], dtype=object)),
                            "status message or error of the point"),
        "wall_time": _var(point_dims, shaped(g["wall_time"]), "wall-clock time of the point", "s"),
        "periods_reached": _var(point_dims, shaped(g["periods_reached"]),
                                "forcing periods simulated (t_reached * omega / 2 pi)"),
        "impacts_total": _var(point_dims, shaped(g["impacts_total"]).astype(np.int64),
                              "impacts in the whole run, transient included"),
        "eta_last": _var(mdims, shaped(g["eta_last"], (nm,)),
                         "modal displacement at the last stroboscopic sample", scale="displacement"),
        "eta_dot_last": _var(mdims, shaped(g["eta_dot_last"], (nm,)),
                             "modal velocity at the last stroboscopic sample", scale="velocity"),
        "eta_final": _var(mdims, shaped(g["eta_final"], (nm,)),
                          "modal displacement at the end of the run (t_reached)", scale="displacement"),
        "eta_dot_final": _var(mdims, shaped(g["eta_dot_final"], (nm,)),
                              "modal velocity at the end of the run (t_reached)", scale="velocity"),
    }


def _stability_variables(g: dict, shaped, point_dims) -> dict:
    """Floquet multipliers, ``stable`` and the largest Lyapunov exponent of each point."""
    nmu = g["multiplier_abs"].shape[1]
    mdims = point_dims + ("multiplier",)
    coupled = ("eigenvalues of the exact Jacobian of the p-period stroboscopic map over the "
               "simulated (coupled) modes, p = orbit_period, taken over the last p recorded "
               "periods; largest modulus first; NaN: no orbit, status not ok, the Jacobian not "
               "available (see stability_message), or padding beyond 2 x simulated modes")
    return {
        "multiplier_abs": _var(mdims, shaped(g["multiplier_abs"], (nmu,)),
                               "modulus of the Floquet multiplier of the orbit", comment=coupled),
        "multiplier_arg": _var(mdims, shaped(g["multiplier_arg"], (nmu,)),
                               "argument of the Floquet multiplier of the orbit", "rad",
                               comment=coupled),
        "max_multiplier": _var(point_dims, shaped(g["max_multiplier"]),
                               "largest modulus of the coupled Floquet multipliers",
                               comment="NaN where multiplier_abs is NaN"),
        "stable": cf_flags(point_dims, shaped(g["stable"]), "orbit stability (coupled modes)",
                           STABLE_FLAGS, comment="stable: every coupled multiplier has |mu| < "
                           f"1 - {stab.STABLE_MARGIN:g}; unknown: no multipliers"),
        "uncoupled_multiplier_abs": _var(
            mdims, shaped(g["uncoupled_multiplier_abs"], (nmu,)),
            "modulus of the closed-form multiplier of a mode left out of the simulation",
            comment="exp((-zeta omega_j +- i omega_d,j) p T) for each dropped mode j, in mode "
                    "order, + first (1 when undamped); NaN: no orbit, or padding"),
        "uncoupled_multiplier_arg": _var(
            mdims, shaped(g["uncoupled_multiplier_arg"], (nmu,)),
            "argument of the closed-form multiplier of a mode left out of the simulation", "rad",
            comment="NaN: no orbit, or padding"),
        "lyapunov_max": _var(point_dims, shaped(g["lyapunov_max"]),
                             "largest Lyapunov exponent per unit time (coupled modes)",
                             scale="frequency", comment="lyapunov_method says how it was obtained; "
                             "NaN: not available (see stability_message)"),
        "lyapunov_method": cf_flags(point_dims, shaped(g["lyapunov_method"]),
                                    "how lyapunov_max was obtained", LYAPUNOV_METHODS,
                                    comment="monodromy: ln|mu_max| / (p T) of the detected "
                                    "orbit; finite_time: tangent propagation over the recorded "
                                    "periods (one vector, renormalised every period; Euclidean "
                                    "norm of (eta, eta')); none: NaN"),
        "stability_message": cf_label(point_dims, shaped(np.asarray(g["stability_message"],
                                                                    dtype=object)),
                                      "why the multipliers or the Lyapunov exponent are not "
                                      "available (\"\" where they are)"),
    }


# --------------------------------------------------------------------------- timing


def timing_dataset(spec: TimingSpec, done: dict) -> xr.Dataset:
    """Cases on (law, solver, modes, setting); timed runs on ``repeat``."""
    g = _gather(spec, done)
    laws, methods, modes = (a.values for a in spec.axes)
    nl, nm, nk, ns = len(laws), len(methods), len(modes), spec.n_settings

    def shaped(values, extra=()):
        a = np.asarray(values).reshape((nl, nk, nm, ns) + tuple(extra))
        return np.moveaxis(a, 2, 1)         # (law, solver, modes, setting, ...)

    dims = ("law", "solver", "modes", "setting")
    wall = shaped(g["wall_time"], (spec.repeats,))
    absent = shaped(g["status"]) == NO_SETTING
    with np.errstate(all="ignore"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)   # all-NaN cells: no such case
            median = np.nanmedian(wall, axis=-1) if wall.size else np.zeros(wall.shape[:-1])
    median = np.where(absent, np.nan, median)
    nan_note = ("NaN: no such case (beyond the method's ladder), or the case or the exact "
                "reference did not reach t_end with status ok")
    data = {
        "wall_time": _var(dims + ("repeat",), wall, "wall-clock time of one run (prepare + run), "
                          "warm, no samples, no energy audit", "s"),
        "wall_time_median": _var(dims, median, "median wall-clock time over the repeats", "s"),
    }
    for name, (long_name, comment, scale) in TIMING_VARIABLES.items():
        values = shaped(g[name])
        comment = comment.format(samples=spec.error_samples)
        if values.dtype.kind == "f":
            comment = f"{comment}; {nan_note}"
        data[name] = _var(dims, values, long_name, scale=scale, comment=comment)
    data.update(_floor_variables(spec, g, nl, nk))
    data["status"] = _status_var(
        shaped(g["status"]), dims, TIMING_STATUS_NAMES, "simulation status of the case",
        lambda c: ("the method's ladder has no rung here (no such case)" if c == NO_SETTING
                   else st.MESSAGES.get(c, "the case raised an exception (see message)")))
    data["message"] = cf_label(dims, shaped(np.asarray(g["message"], dtype=object)),
                               "status message of the case")
    data.update(_settings_variables(spec))
    coords = {
        "law": ("law", np.array(laws, dtype=object),
                {"long_name": "contact law", "scene_path": "obstacle.law"}),
        "solver": ("solver", np.array(methods, dtype=object),
                   {"long_name": "solver method", "scene_path": "solver.method"}),
        "modes": ("modes", np.array(modes, dtype=np.int64),
                  {"long_name": parameter("beam.modes").long_name, "units": DIMENSIONLESS,
                   "scene_path": "beam.modes"}),
        "setting": ("setting", np.arange(ns), {"long_name": "rung of the method's settings "
                                               "ladder (sweep.settings; 0 = its first value)",
                                               "units": DIMENSIONLESS}),
        "repeat": ("repeat", np.arange(spec.repeats), {"long_name": "timed repetition",
                                                       "units": DIMENSIONLESS}),
    }
    attrs = _common_attrs(spec, "vibroimpact timing sweep")
    attrs.update(t_end=spec.base.solver.t_end, repeats=spec.repeats, reference_method="exact",
                 skipped="; ".join(spec.skipped), error_samples=spec.error_samples,
                 settings="; ".join(f"{m}: {spec.method_settings(m).text()}"
                                    for m in methods if m in dict(spec.settings)))
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _floor_variables(spec: TimingSpec, g: dict, nl: int, nk: int) -> dict:
    """Per (law, modes): each error measure of exact against itself from a perturbed start."""
    out = {}
    for name, measure in FLOORS.items():
        long_name, _, scale = TIMING_VARIABLES[measure]
        out[name] = _var(("law", "modes"), np.asarray(g[name]).reshape(nl, nk),
                         f"error floor of {measure}: {long_name}, for exact against itself "
                         "started from an initial state perturbed by a few ulps", scale=scale,
                         comment=(f"max over the perturbations ({FLOOR_NOTE}); below "
                                  "this a method's error cannot be measured on this scene; "
                                  "NaN: the exact reference did not reach t_end with status ok"))
    return out


def _settings_variables(spec: TimingSpec) -> dict:
    """Each method's ladder: its solver key, the key's value and every override per rung."""
    methods = spec.axes[1].values
    nm, ns = len(methods), spec.n_settings
    value = np.full((nm, ns), np.nan)
    described = np.full((nm, ns), "", dtype=object)
    key = np.full(nm, "", dtype=object)
    for c, method in enumerate(methods):
        s = spec.method_settings(method)
        key[c] = s.key
        for r in range(s.rungs):
            described[c, r] = s.describe(r)
            if s.key:
                value[c, r] = float(s.values[r])
    return {
        "setting_name": cf_label(("solver",), key, "solver key of the method's ladder "
                                 "(sweep.settings)", comment="'': no ladder"),
        "setting_value": _var(("solver", "setting"), value, "value of the ladder's solver "
                              "key at this rung", comment="NaN: no ladder, or beyond it"),
        "solver_settings": cf_label(("solver", "setting"), described, "solver overrides of "
                                    "the case (sweep.settings)",
                                    comment="'': the base scene's solver"),
    }
