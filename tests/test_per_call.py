"""The per-call caches of ``simulate`` (the Model per scene's model tables, the Dataset header
per scene, the mode table per Model) and the direct Dataset assembly: every scene change
invalidates what it must, cached results are bit-identical to uncached ones, and ``assemble``
gives what xarray's public constructor gives."""

import dataclasses

import numpy as np
import pytest
import xarray as xr

import vibroimpact as vi
from vibroimpact.engine import dataset as dataset_module
from vibroimpact.engine import prepare, run
from vibroimpact.engine.memo import IdentityCache
from vibroimpact.engine.model import MODEL_TABLES, model_bytes, prepare_cached
from vibroimpact.io import cf_flags, cf_variable
from vibroimpact.scene import BOUNDARIES, scene_from_dict, valid_paths, with_value

BASE = {
    "beam": {"modes": 4},
    "obstacle": {"x": 0.5, "restitution": 0.8},
    "forcing": {"amplitude": 72.0, "x": 0.5, "omega": 16.087455173775652},
    "solver": {"t_end": 0.3},
}
CHANGES = {     # every scene field -> another valid value on BASE
    "beam.modes": 5, "beam.boundary": BOUNDARIES[-1], "beam.damping": 0.02,
    "obstacle.x": 0.4, "obstacle.law": "penalty", "obstacle.restitution": 0.6,
    "obstacle.points": (0.2, 0.7, 0.9), "obstacle.stiffness": 1e8, "obstacle.exponent": 1.5,
    "obstacle.contact_damping": 0.1,
    "forcing.amplitude": 50.0, "forcing.x": 0.3, "forcing.omega": 20.0,
    "initial.displacement": (0.1,), "initial.velocity": (0.2, 0.1),
    "initial.modal_displacement": (0.01, 0.0, 0.0, 0.0),
    "initial.modal_velocity": (0.1, 0.2, 0.0, 0.0),
    "solver.method": "dopri5", "solver.t_end": 0.5, "solver.max_impacts": 1000,
    "solver.max_steps": 10**6, "solver.penetration_tol": 1e-10, "solver.time_rtol": 1e-12,
    "solver.chatter_velocity_tol": 1e-8, "solver.grazing_window": 0.05, "solver.dt": 1e-3,
    "solver.rtol": 1e-8, "solver.atol": 1e-10, "solver.max_step": 0.1,
    "solver.energy_audit": False, "output.sample_dt": 0.01,
}


def base_scene():
    return scene_from_dict(BASE)


def same_bits(a, b) -> bool:
    """Equal values down to the bit (signs of zeros, NaN payloads), recursively."""
    if type(a) is not type(b):
        return False
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    if isinstance(a, float | np.floating):
        return np.float64(a).tobytes() == np.float64(b).tobytes()
    if dataclasses.is_dataclass(a):
        return all(same_bits(getattr(a, f.name), getattr(b, f.name))
                   for f in dataclasses.fields(a))
    if isinstance(a, dict):
        return list(a) == list(b) and all(same_bits(a[k], b[k]) for k in a)
    return a == b


def assert_same_dataset(a: xr.Dataset, b: xr.Dataset):
    xr.testing.assert_identical(a, b)
    assert list(a.variables) == list(b.variables)
    assert dict(a.sizes) == dict(b.sizes) and list(a.sizes) == list(b.sizes)
    assert list(a.xindexes) == list(b.xindexes)
    for name in a.xindexes:
        assert type(a.xindexes[name]) is type(b.xindexes[name])
        assert a.xindexes[name].equals(b.xindexes[name])
    assert same_bits(a.attrs, b.attrs)
    for name, var in a.variables.items():
        other = b.variables[name]
        assert type(var) is type(other), name
        assert same_bits(var.values, other.values), name
        assert same_bits(var.attrs, other.attrs), name
        assert var.encoding == other.encoding, name


def test_every_scene_field_has_a_change():
    assert sorted(CHANGES) == sorted(valid_paths())


@pytest.mark.parametrize("path", [p for p in valid_paths() if p.split(".")[0] in MODEL_TABLES])
def test_a_change_of_a_model_table_builds_a_new_model(path):
    scene = base_scene()
    cached = prepare_cached(scene)
    changed = with_value(scene, path, CHANGES[path])
    model = prepare_cached(changed)
    assert model is not cached
    assert same_bits(model, prepare(changed))
    assert prepare_cached(changed) is model
    assert prepare_cached(scene) is cached


@pytest.mark.parametrize("path", [p for p in valid_paths() if p.split(".")[0] not in MODEL_TABLES])
def test_solver_and_output_settings_do_not_shape_the_model(path):
    """The Model is shared across them, which is sound only if prepare never reads them."""
    scene = base_scene()
    changed = with_value(scene, path, CHANGES[path])
    assert prepare_cached(changed) is prepare_cached(scene)
    assert same_bits(prepare(changed), prepare(scene))


@pytest.mark.parametrize("path", valid_paths())
def test_the_header_follows_every_scene_change(path):
    scene = base_scene()
    dataset_module.scene_header(scene)
    changed = with_value(scene, path, CHANGES[path])
    assert same_bits(dataset_module.scene_header(changed), dataset_module._scene_header(changed))
    assert same_bits(dataset_module.scene_header(scene), dataset_module._scene_header(scene))


def test_equal_scenes_differing_in_a_sign_of_zero_are_not_confused():
    """0.0 == -0.0, so an equality-keyed cache would hand one scene the other's Model."""
    plus = with_value(base_scene(), "obstacle.restitution", 0.0)
    minus = with_value(base_scene(), "obstacle.restitution", -0.0)
    assert plus == minus
    assert np.signbit(prepare_cached(minus).restitution)
    assert not np.signbit(prepare_cached(plus).restitution)
    assert dataset_module.scene_header(minus)["obstacle_restitution"] == 0.0
    assert np.signbit(dataset_module.scene_header(minus)["obstacle_restitution"])


SCENES = {
    "impulse": {},
    "sampled_damped": {"beam.damping": 0.02, "output.sample_dt": 0.01},
    "penalty": {"obstacle.law": "penalty", "obstacle.stiffness": 1e6, "output.sample_dt": 0.02},
    "collocation": {"obstacle.points": (0.2, 0.7, 0.9), "obstacle.law": "collocation"},
    "dopri5": {"solver.method": "dopri5", "solver.energy_audit": False},
}


def scene_of(changes):
    scene = base_scene()
    for path, value in changes.items():
        scene = with_value(scene, path, value)
    return scene


@pytest.mark.parametrize("name", SCENES)
def test_simulate_cached_equals_simulate_uncached(name, monkeypatch):
    """First call, second call (every cache hit), and a rebuilt equal scene against a run
    with every cache bypassed and the Dataset built by xarray's public constructor."""
    scene = scene_of(SCENES[name])
    first, second = vi.simulate(scene), vi.simulate(scene)
    rebuilt = vi.simulate(scene_of(SCENES[name]))
    monkeypatch.setattr(dataset_module, "scene_header", dataset_module._scene_header)
    monkeypatch.setattr(dataset_module, "mode_table", dataset_module.ModeTable.of)
    monkeypatch.setattr(dataset_module, "assemble", public_constructor)
    monkeypatch.setattr("vibroimpact.engine.runners.prepare_cached", prepare)
    reference = vi.simulate(scene)
    assert reference.sizes["impact"] > 0
    for ds in (first, second, rebuilt):
        assert_same_dataset(ds, reference)


def public_constructor(variables, coords, attrs):
    return xr.Dataset(variables, coords={k: v for k, (v, _) in coords.items()}, attrs=attrs)


def test_assemble_is_the_public_constructor():
    scene = scene_of(SCENES["sampled_damped"])
    model = prepare(scene)
    times = np.arange(31) * 0.01
    result = run(model, scene, scene.solver.t_end, sample_times=times)
    parts = dict(dataset_module.impact_variables(result.impacts, False))
    parts.update(dataset_module.sample_variables(model, result.samples, times))
    coords = {"mode": (dataset_module.mode_coordinate(4), None),
              "t": (cf_variable(("t",), times, "time of the sample", scale="time"), None)}
    attrs = {"title": "x", "n": 3}
    assert_same_dataset(dataset_module.assemble(parts, coords, attrs),
                        public_constructor(parts, coords, attrs))


def test_a_returned_dataset_can_be_modified_without_touching_the_caches():
    scene = with_value(base_scene(), "initial.displacement", (0.1, 0.0, 0.05))
    first = vi.simulate(scene)
    expected = first.copy(deep=True)
    assert first.attrs["dropped_modes"].size and first.attrs["initial_displacement"].size
    first["natural_frequency"].values[:] = -1.0
    first["mode_simulated"].values[:] = 0
    first["mode"].attrs["long_name"] = "changed"
    first.attrs["dropped_modes"][:] = 7
    first.attrs["initial_displacement"][:] = 7.0
    first.attrs["scene_toml"] = ""
    assert_same_dataset(vi.simulate(scene), expected)


def test_the_caches_are_bounded():
    cache = IdentityCache(3)
    keys = [object() for _ in range(10)]
    built = [cache.get((k,), lambda k=k: ("value", k)) for k in keys]
    assert len(cache) == 3
    assert cache.get((keys[-1],), lambda: "rebuilt") is built[-1]
    assert cache.get((keys[0],), lambda: "rebuilt") == "rebuilt"
    for _ in range(20):
        prepare_cached(with_value(base_scene(), "beam.damping", 0.01))
    assert len(prepare_cached.__globals__["_MODELS"]) <= 8


def test_the_cache_keeps_to_its_memory_budget():
    cache = IdentityCache(10, weigh=len, budget=5)
    keys = [object() for _ in range(4)]
    for key, value in zip(keys, ("aa", "bb", "cc", "dddddd")):
        cache.get((key,), lambda value=value: value)
    assert len(cache) == 2          # "bb" + "cc"; "aa" evicted, "dddddd" too heavy to keep
    assert cache.get((keys[1],), lambda: "rebuilt") == "bb"
    assert cache.get((keys[3],), lambda: "rebuilt") == "rebuilt"
    model = prepare(base_scene())
    arrays = [model.active, model.omega, model.decay, model.omega_d, model.phi_impact,
              model.modal_force, model.collocation, model.eta0, model.deta0, model.stick.touching,
              model.stick.basis, model.stick.eta_star, model.stick.vectors, model.stick.matrices]
    assert model_bytes(model) == sum(a.nbytes for a in arrays)


@pytest.mark.parametrize("data", [np.linspace(0.0, 1.0, 5), np.arange(4),
                                  np.zeros((6, 8))[:, 2], np.array([True, False]),
                                  [0.0, 1.5]])
def test_cf_variable_fastpath_changes_nothing(data):
    fast = cf_variable(("x",), data, "a quantity", scale="time")
    slow = xr.Variable(("x",), data, {"long_name": "a quantity", "units": "1", "scale": "time"})
    assert type(fast.data) is type(slow.data)
    assert same_bits(np.asarray(fast.data), np.asarray(slow.data))
    assert fast.attrs == slow.attrs and fast.dims == slow.dims
    flags = cf_flags(("x",), np.asarray(data) > 0, "flags", {0: "no", 1: "yes"})
    assert flags.dtype == np.int8


def test_assemble_refuses_dimensions_that_disagree():
    coords = {"mode": (dataset_module.mode_coordinate(4), None)}
    bad = {"eta_final": cf_variable(("mode",), np.zeros(3), "modal displacement")}
    with pytest.raises(ValueError, match="mode has size 4, elsewhere 3"):
        dataset_module.assemble(bad, coords, {})
    with pytest.raises(ValueError):
        public_constructor(bad, coords, {})
