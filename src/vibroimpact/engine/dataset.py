"""Build the simulation Dataset (docs/architecture.md, "Datasets") with CF-style units and
long_name, from a RunResult read by record field name."""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from .. import modal
from .._version import __version__
from ..io import CONVENTIONS, DIMENSIONLESS, cf_flags, cf_variable, history
from ..kernels import status as st
from ..kernels.records import IMPACT_COLUMNS, STICK_COLUMNS
from ..quantities import DIMENSIONLESS_NOTE
from ..scene import flatten_scene, scene_to_toml

IMPACT_VARIABLES = {      # name: (long_name, scale kind of quantities.SCALES)
    "impact_time": ("time of impact", "time"),
    "velocity_before": ("velocity at the stop x_i just before impact", "velocity"),
    "velocity_after": ("velocity at the stop x_i just after impact", "velocity"),
    "energy_before": ("total modal energy just before impact", "energy"),
    "energy_after": ("total modal energy just after impact", "energy"),
    "impulse": ("impulse applied at x_i (collocation: equivalent point impulse; penalty: "
                "-K times the integral of the penetration over the contact)", "impulse"),
}
CONTACT_VARIABLES = {      # penalty law only
    "contact_duration": ("duration of the penalty contact (penetration > 0)", "time"),
    "max_penetration": ("largest penetration w(x_i) - 1 during the contact", "displacement"),
}
PENALTY_NAMES = {
    "impact_time": "start of the penalty contact",
    "velocity_before": "velocity at x_i at contact entry",
    "velocity_after": "velocity at x_i at contact exit",
    "energy_before": "total modal (beam) energy at contact entry",
    "energy_after": "total modal (beam) energy at contact exit",
}


STICK_VARIABLES = {
    "stick_start": ("start of a sticking interval (beam held on the stop)", "time"),
    "stick_end": ("end of a sticking interval (release, or the end of the run while held)", "time"),
    "stick_force_start": ("contact force holding the beam at the start of sticking", "force"),
    "stick_force_release": ("contact force at release (0 up to rounding; > 0: still held at "
                            "the end)", "force"),
}
MODE_SIMULATED = {0: "dropped", 1: "simulated"}


def netcdf_attr(value):
    """Attribute values netCDF can store: bools as ints, sequences as float arrays or text."""
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, (list, tuple)):
        return np.asarray(value, dtype=np.float64) if len(value) else "[]"
    return value


def scene_attributes(scene, leave_out=()):
    """Every scene value as an attribute named table_key (e.g. ``forcing_omega``), less the
    dotted paths in ``leave_out`` (a sweep's axes: they are coordinates), and the scene as
    TOML."""
    attrs = {key.replace(".", "_"): netcdf_attr(v) for key, v in flatten_scene(scene).items()
             if key not in leave_out}
    attrs["scene_toml"] = scene_to_toml(scene)
    return attrs


def file_attributes(title: str, what: str) -> dict:
    """The global attributes every file starts with: title, CF conventions, history (which
    version wrote it, ``what``), package version and how the model is made dimensionless."""
    return dict(title=title, Conventions=CONVENTIONS, history=history(what),
                vibroimpact_version=__version__, nondimensionalisation=DIMENSIONLESS_NOTE)


def simulation_dataset(scene, model, result, sample_times=None):
    """Wrap a RunResult in the contract Dataset."""
    imp = result.impacts
    penalty = scene.obstacle.law == "penalty"
    data_vars = {}
    for name, (long_name, scale) in IMPACT_VARIABLES.items():
        if penalty:
            long_name = PENALTY_NAMES.get(name, long_name)
        data_vars[name] = cf_variable(("impact",), imp[:, IMPACT_COLUMNS[name]], long_name,
                                      scale=scale)
    if penalty:
        for name, (long_name, scale) in CONTACT_VARIABLES.items():
            data_vars[name] = cf_variable(("impact",), imp[:, IMPACT_COLUMNS[name]], long_name,
                                          scale=scale)
    n = model.n_modes
    data_vars["eta_final"] = cf_variable(("mode",), result.eta, "modal displacement at the end of the run",
                                         scale="displacement")
    data_vars["eta_dot_final"] = cf_variable(("mode",), result.deta, "modal velocity at the end of the run",
                                             scale="velocity")
    data_vars["natural_frequency"] = cf_variable(("mode",), modal.frequencies(n), "natural frequency omega_j",
                                                 scale="frequency")
    active = np.zeros(n, dtype=np.int8)
    active[model.active] = 1
    data_vars["mode_simulated"] = cf_flags(("mode",), active, "whether the mode was simulated "
                                           "or dropped as unexcitable", MODE_SIMULATED)
    sticks = result.sticks
    for name, (long_name, scale) in STICK_VARIABLES.items():
        data_vars[name] = cf_variable(("stick",), sticks[:, STICK_COLUMNS[name]], long_name,
                                      scale=scale)
    coords = {"mode": ("mode", np.arange(1, n + 1), {"long_name": "mode number j", "units": DIMENSIONLESS})}
    if sample_times is not None:
        k = result.samples.shape[0]
        na = model.active.size
        eta = np.full((sample_times.size, na), np.nan)
        deta = np.full((sample_times.size, na), np.nan)
        eta[:k] = result.samples[:, :na]
        deta[:k] = result.samples[:, na:]
        data_vars["w"] = cf_variable(("t",), eta @ model.phi_impact, "displacement at the stop x_i",
                                     scale="displacement")
        data_vars["w_dot"] = cf_variable(("t",), deta @ model.phi_impact, "velocity at the stop x_i",
                                         scale="velocity")
        data_vars["energy"] = cf_variable(("t",), modal.energy(eta, deta, model.omega), "total modal energy",
                                          scale="energy")
        eta_all = np.zeros((sample_times.size, n))
        deta_all = np.zeros((sample_times.size, n))
        eta_all[:, model.active] = eta
        deta_all[:, model.active] = deta
        data_vars["eta"] = cf_variable(("t", "mode"), eta_all,
                                       "modal displacement eta_j (0 for dropped modes)",
                                       scale="displacement")
        data_vars["eta_dot"] = cf_variable(("t", "mode"), deta_all,
                                           "modal velocity eta_j' (0 for dropped modes)",
                                           scale="velocity")
        coords["t"] = ("t", sample_times, {"long_name": "time of the sample",
                                                 "units": DIMENSIONLESS, "scale": "time"})

    e_init = float(model.energy(model.eta0[model.active], model.deta0[model.active]))
    e_final = float(modal.energy(result.eta, result.deta, modal.frequencies(n)))
    e_final += result.energy_stored      # a penalty spring still compressed at the end
    # (energy_final below includes it; the time series `energy` is the beam's modal energy)
    work = result.work_force
    lost = result.energy_lost + result.energy_damped
    scale = max(e_init, e_final, abs(work), lost, 1e-300)
    residual = (e_final - e_init - work + lost) / scale
    attrs = file_attributes("vibroimpact simulation",
                            f"simulation (method {scene.solver.method}, law {scene.obstacle.law})")
    attrs.update(scene_attributes(scene))
    attrs.update(
        method=scene.solver.method,
        law=scene.obstacle.law,
        status=st.NAMES[result.status],
        status_message=st.MESSAGES.get(result.status, ""),
        t_reached=result.t_reached,
        impacts_total=result.impacts_total,
        steps=result.steps,
        rejected_steps=result.rejected_steps,
        energy_stored=result.energy_stored,
        root_iterations=result.root_iterations,
        energy_initial=e_init,
        energy_final=e_final,
        energy_lost=lost,
        energy_lost_impacts=result.energy_lost,
        energy_lost_damping=result.energy_damped,
        work_force=work,
        energy_residual=residual,
        energy_balance_note=(
            "energy_residual = (E_final - E_initial - work_force + energy_lost) / "
            "max(E_initial, E_final, |work_force|, energy_lost); work and damping are integrated "
            "independently of the energy (exact, scan: in closed form over each segment; rk4, "
            "dopri5: as extra ODE states); energy_lost_impacts "
            "includes the normal kinetic energy removed when the beam starts or ends sticking; "
            "NaN when solver.energy_audit is off in a forced or damped scene"),
        min_impact_velocity=result.min_impact_velocity if result.impacts_total else math.nan,
        grazing_margin=result.grazing_margin if math.isfinite(result.grazing_margin) else math.nan,
        dropped_modes=np.array(model.dropped, dtype=np.int32),   # empty: none dropped
        unit_velocity=model.unit_velocity,
    )
    return xr.Dataset(data_vars, coords=coords, attrs=attrs)

