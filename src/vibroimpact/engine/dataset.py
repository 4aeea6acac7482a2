"""Build the simulation Dataset (docs/architecture.md, "Datasets") with CF-style units and
long_name, from a RunResult read by record field name.

What depends on the scene alone (its attributes and TOML) or on the Model alone (the mode
coordinate and its index, frequencies, flags) is built once and copied into each Dataset;
the Dataset is put together directly (``assemble``): the public constructor's merge and
alignment cost more than the whole run of a short simulation."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import xarray as xr
from xarray.indexes import PandasIndex

from .. import modal
from .._version import __version__
from ..io import CONVENTIONS, DIMENSIONLESS, cf_flags, cf_variable, history
from ..kernels import status as st
from ..kernels.records import IMPACT_COLUMNS, STICK_COLUMNS
from ..quantities import DIMENSIONLESS_NOTE
from ..scene import flatten_scene, scene_to_toml
from .memo import IdentityCache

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
HEADER_CACHE_SIZE = 8
MODE_TABLE_CACHE_SIZE = 8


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
    modes = mode_table(model)
    variables = impact_variables(result.impacts, scene.obstacle.law == "penalty")
    variables.update(mode_variables(modes, result))
    variables.update(stick_variables(result.sticks))
    coords = {"mode": (modes.coordinate(), modes.index)}
    if sample_times is not None:
        variables.update(sample_variables(model, result.samples, sample_times))
        coords["t"] = (cf_variable(("t",), sample_times, "time of the sample", scale="time"),
                       None)
    attrs = scene_header(scene)
    attrs.update(run_attributes(scene, model, modes, result))
    return assemble(variables, coords, attrs)


def impact_variables(imp, penalty: bool) -> dict:
    """One variable per impact column (a penalty contact's own names and two more columns)."""
    variables = {}
    for name, (long_name, scale) in IMPACT_VARIABLES.items():
        if penalty:
            long_name = PENALTY_NAMES.get(name, long_name)
        variables[name] = cf_variable(("impact",), imp[:, IMPACT_COLUMNS[name]], long_name,
                                      scale=scale)
    if penalty:
        for name, (long_name, scale) in CONTACT_VARIABLES.items():
            variables[name] = cf_variable(("impact",), imp[:, IMPACT_COLUMNS[name]], long_name,
                                          scale=scale)
    return variables


@dataclass(frozen=True)
class ModeTable:
    """What a simulation Dataset takes from its Model alone, built once per Model: the
    ``mode`` coordinate's index (immutable, so shared), ω_j of every mode, which modes were
    simulated, the dropped ones and the initial energy.  Its arrays are copied into each
    Dataset, never shared with it."""

    index: PandasIndex
    frequencies: np.ndarray
    simulated: np.ndarray        # int8 flags (MODE_SIMULATED)
    dropped: np.ndarray          # int32 numbers of the dropped modes
    energy_initial: float

    @classmethod
    def of(cls, model) -> ModeTable:
        n = model.n_modes
        simulated = np.zeros(n, dtype=np.int8)
        simulated[model.active] = 1
        index = PandasIndex.from_variables({"mode": mode_coordinate(n)}, options={})
        return cls(index=index, frequencies=modal.frequencies(n), simulated=simulated,
                   dropped=np.array(model.dropped, dtype=np.int32),
                   energy_initial=float(model.energy(model.eta0[model.active],
                                                     model.deta0[model.active])))

    def coordinate(self) -> xr.Variable:
        return mode_coordinate(self.frequencies.size)


_MODE_TABLES = IdentityCache(MODE_TABLE_CACHE_SIZE)


def mode_table(model) -> ModeTable:
    return _MODE_TABLES.get((model,), lambda: ModeTable.of(model))


def mode_variables(modes: ModeTable, result) -> dict:
    """The final state, the natural frequencies and which modes were simulated."""
    return {
        "eta_final": cf_variable(("mode",), result.eta, "modal displacement at the end of the run",
                                 scale="displacement"),
        "eta_dot_final": cf_variable(("mode",), result.deta, "modal velocity at the end of the run",
                                     scale="velocity"),
        "natural_frequency": cf_variable(("mode",), modes.frequencies.copy(),
                                         "natural frequency omega_j", scale="frequency"),
        "mode_simulated": cf_flags(("mode",), modes.simulated.copy(), "whether the mode was "
                                   "simulated or dropped as unexcitable", MODE_SIMULATED),
    }


def stick_variables(sticks) -> dict:
    return {name: cf_variable(("stick",), sticks[:, STICK_COLUMNS[name]], long_name, scale=scale)
            for name, (long_name, scale) in STICK_VARIABLES.items()}


def mode_coordinate(n: int) -> xr.Variable:
    return xr.Variable(("mode",), np.arange(1, n + 1),
                       {"long_name": "mode number j", "units": DIMENSIONLESS})


def sample_variables(model, samples, sample_times) -> dict:
    """The time histories at the sample times (NaN past the last one reached): w and w' at
    the stop, the modal energy, and every mode's state (0 for dropped modes)."""
    n = model.n_modes
    k = samples.shape[0]
    na = model.active.size
    eta = np.full((sample_times.size, na), np.nan)
    deta = np.full((sample_times.size, na), np.nan)
    eta[:k] = samples[:, :na]
    deta[:k] = samples[:, na:]
    eta_all = np.zeros((sample_times.size, n))
    deta_all = np.zeros((sample_times.size, n))
    eta_all[:, model.active] = eta
    deta_all[:, model.active] = deta
    return {
        "w": cf_variable(("t",), eta @ model.phi_impact, "displacement at the stop x_i",
                         scale="displacement"),
        "w_dot": cf_variable(("t",), deta @ model.phi_impact, "velocity at the stop x_i",
                             scale="velocity"),
        "energy": cf_variable(("t",), modal.energy(eta, deta, model.omega), "total modal energy",
                              scale="energy"),
        "eta": cf_variable(("t", "mode"), eta_all, "modal displacement eta_j (0 for dropped modes)",
                           scale="displacement"),
        "eta_dot": cf_variable(("t", "mode"), deta_all,
                               "modal velocity eta_j' (0 for dropped modes)", scale="velocity"),
    }


ENERGY_BALANCE_NOTE = (
    "energy_residual = (E_final - E_initial - work_force + energy_lost) / "
    "max(E_initial, E_final, |work_force|, energy_lost); work and damping are integrated "
    "independently of the energy (exact, scan: in closed form over each segment; rk4, "
    "dopri5: as extra ODE states); energy_lost_impacts "
    "includes the normal kinetic energy removed when the beam starts or ends sticking; "
    "NaN when solver.energy_audit is off in a forced or damped scene")


def run_attributes(scene, model, modes: ModeTable, result) -> dict:
    """What one run reports: its status, counters and energy balance."""
    e_init = modes.energy_initial
    e_final = float(modal.energy(result.eta, result.deta, modes.frequencies))
    e_final += result.energy_stored      # a penalty spring still compressed at the end
    # (energy_final below includes it; the time series `energy` is the beam's modal energy)
    work = result.work_force
    lost = result.energy_lost + result.energy_damped
    scale = max(e_init, e_final, abs(work), lost, 1e-300)
    residual = (e_final - e_init - work + lost) / scale
    return dict(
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
        energy_balance_note=ENERGY_BALANCE_NOTE,
        min_impact_velocity=result.min_impact_velocity if result.impacts_total else math.nan,
        grazing_margin=result.grazing_margin if math.isfinite(result.grazing_margin) else math.nan,
        dropped_modes=modes.dropped.copy(),   # empty: none dropped
        unit_velocity=model.unit_velocity,
    )


def _scene_header(scene) -> dict:
    attrs = file_attributes("vibroimpact simulation",
                            f"simulation (method {scene.solver.method}, law {scene.obstacle.law})")
    attrs.update(scene_attributes(scene))
    return attrs


_HEADERS = IdentityCache(HEADER_CACHE_SIZE)


def scene_header(scene) -> dict:
    """The attributes a simulation file starts with (``file_attributes``, then
    ``scene_attributes``): built once per scene (by identity), a fresh copy per call."""
    header = _HEADERS.get((scene,), lambda: _scene_header(scene))
    return {key: value.copy() if isinstance(value, np.ndarray) else value
            for key, value in header.items()}


def assemble(variables: dict, coords: dict, attrs: dict) -> xr.Dataset:
    """``xr.Dataset(variables, coords=..., attrs=attrs)``, the same Dataset built directly
    (as xarray builds its own results) rather than merged and aligned, which is most of the
    public constructor's cost for a few small variables.  ``coords``: name -> (its variable,
    its index, or None to build it as xarray does).  The variables are taken as they are:
    they must be fresh, as the constructor's shallow copies would be."""
    if not hasattr(xr.Dataset, "_construct_direct"):   # pragma: no cover - a future xarray
        return xr.Dataset(variables, coords={k: v for k, (v, _) in coords.items()}, attrs=attrs)
    everything = dict(variables)
    indexes = {}
    for name, (var, index) in coords.items():
        if index is None:
            index = PandasIndex.from_variables({name: var}, options={})
        indexes[name] = index
        everything[name] = index.create_variables({name: var})[name]
    dims = {}
    for name, var in everything.items():
        for dim, size in zip(var.dims, var.shape):
            if dims.setdefault(dim, size) != size:    # what the public constructor checks
                raise ValueError(f"{name}: dimension {dim} has size {size}, elsewhere "
                                 f"{dims[dim]}")
    return xr.Dataset._construct_direct(everything, set(coords), dims, attrs, indexes)
