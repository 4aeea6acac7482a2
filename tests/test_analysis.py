"""The analysis API: open_results, orbit_labels, impact_map, displacement_field (closed forms)."""

import math
import os
import pathlib

import numpy as np
import pytest
import xarray as xr

import vibroimpact as vi
from vibroimpact import modal
from vibroimpact.io import write_netcdf
from vibroimpact.scene import scene_from_dict
from vibroimpact.sweep import run_sweep, sweep_from_dict

SWEEPS = pathlib.Path(__file__).resolve().parents[1] / "src" / "vibroimpact" / "examples"


def _free_scene(coeffs, modes=6, t_end=0.37):
    """A free beam that never reaches the stop: eta_j(t) = eta_j(0) cos(omega_j t)."""
    return scene_from_dict({"beam": {"modes": modes}, "initial": {"displacement": list(coeffs)},
                            "solver": {"t_end": t_end}})


def _sine_series(coeffs, x, t=0.0):
    k = np.arange(1, len(coeffs) + 1)
    return (np.asarray(coeffs) * np.cos((k * math.pi) ** 2 * t)) @ np.sin(np.pi * np.outer(k, x))


# --------------------------------------------------------------------------- displacement_field


def test_displacement_field_of_a_sine_series_state():
    a = [0.3, -0.1, 0.05, 0.02]
    x = np.linspace(0.0, 1.0, 41)
    eta = modal.sine_series_to_modal(a, 7)
    w = vi.displacement_field(eta, x)
    assert w.dims == ("x",)
    np.testing.assert_allclose(w.values, _sine_series(a, x), atol=1e-14)
    assert float(vi.displacement_field(eta, 0.5)) == pytest.approx(0.3 - 0.05, abs=1e-14)
    # a batch of states: last axis is the modes
    batch = np.stack([eta, 2 * eta])
    np.testing.assert_allclose(vi.displacement_field(batch, x).values[1], 2 * _sine_series(a, x),
                               atol=1e-14)


def test_displacement_field_of_a_simulation_matches_free_vibration():
    a = [0.3, -0.1, 0.05]
    t_end = 0.37
    ds = vi.simulate(_free_scene(a, t_end=t_end))
    assert ds.sizes["impact"] == 0
    x = np.linspace(0.0, 1.0, 17)
    w = vi.displacement_field(ds, x)
    assert float(w["t"]) == ds.attrs["t_reached"] == pytest.approx(t_end)
    np.testing.assert_allclose(w.values, _sine_series(a, x, t_end), atol=1e-12)
    # the velocity field: -a_k omega_k sin(omega_k t)
    k = np.arange(1, 4)
    v_exact = (-np.array(a) * (k * np.pi) ** 2 * np.sin((k * np.pi) ** 2 * t_end)) @ np.sin(np.pi * np.outer(k, x))
    np.testing.assert_allclose(vi.displacement_field(ds, x, velocity=True).values, v_exact, atol=1e-10)


def test_displacement_field_uses_sampled_modal_history_when_present():
    a = [0.3, -0.1, 0.05]
    ds = vi.simulate(_free_scene(a))
    times = np.array([0.0, 0.1, 0.2])
    eta0 = modal.sine_series_to_modal(a, ds.sizes["mode"])
    omega = modal.frequencies(ds.sizes["mode"])
    eta = eta0[None, :] * np.cos(np.outer(times, omega))
    ds = ds.assign_coords(t=("t", times)).assign(eta=(("t", "mode"), eta))
    x = np.array([0.1, 0.5, 0.8])
    w = vi.displacement_field(ds, x)
    assert w.dims == ("t", "x")
    for i, t in enumerate(times):
        np.testing.assert_allclose(w.values[i], _sine_series(a, x, t), atol=1e-13)
    with pytest.raises(ValueError, match="x must lie in"):
        vi.displacement_field(ds, [1.5])
    with pytest.raises(ValueError, match="no variable 'eta_nope'"):
        vi.displacement_field(ds, x, variable="eta_nope")


def _tiny_sweep(values, parameter="forcing.omega", **sweep):
    spec = sweep_from_dict({
        "beam": {"modes": 3, "damping": 0.02},
        "obstacle": {"restitution": 0.8},
        "forcing": {"amplitude": 60.0, "omega": 9.8696},
        "sweep": {"parameter": parameter, "values": values, "transient_periods": 30,
                  "record_periods": 8, **sweep},
    })
    return run_sweep(spec)


def test_displacement_field_of_a_sweep_with_padded_modes():
    ds = _tiny_sweep([1, 3], parameter="beam.modes")
    assert ds.sizes["mode"] == 3 and np.isnan(ds["eta_final"].values[0, 1:]).all()
    w = vi.displacement_field(ds, [0.25, 0.5])
    assert w.dims == ("modes", "x")
    for i in range(2):
        eta = np.nan_to_num(ds["eta_final"].values[i])
        expected = modal.mode_shapes(np.array([0.25, 0.5]), 3) @ eta
        np.testing.assert_allclose(w.values[i], expected, rtol=1e-14, atol=1e-14)
    # the last stroboscopic sample rebuilt at x_i equals the recorded strobe_w
    w_last = vi.displacement_field(ds, 0.5, variable="eta_last")
    np.testing.assert_allclose(w_last.values, ds["strobe_w"].values[:, -1], rtol=1e-12, atol=1e-12)


# --------------------------------------------------------------------------- orbit labels


def test_orbit_labels_from_a_sweep():
    ds = _tiny_sweep([9.8696, 12.0])
    labels = vi.orbit_labels(ds)
    assert labels.dims == ds["orbit_period"].dims
    for lab, p, n in zip(labels.values, ds["orbit_period"].values, ds["orbit_impacts"].values):
        assert lab == (f"{p}/{n}" if p > 0 else "")
    # an older file with only the (p,n) spelling
    old = ds.drop_vars(["orbit_period", "orbit_impacts"]).assign(
        orbit_label=("omega", np.array(["(2,1)", ""], dtype=object)))
    assert list(vi.orbit_labels(old).values) == ["2/1", ""]
    # orbit_impacts missing: counted from the impacts of the last p periods
    synthetic = ds.drop_vars(["orbit_impacts"]).assign(
        orbit_period=("omega", np.array([2, 0], dtype=np.int16)),
        impacts=(("omega", "period"), np.tile([1.0, 0.0], (2, 4))))
    assert list(vi.orbit_labels(synthetic).values) == ["2/1", ""]


def test_orbit_labels_rejects_a_simulation():
    with pytest.raises(ValueError, match="bifurcation"):
        vi.orbit_labels(vi.simulate(_free_scene([0.3])))


# --------------------------------------------------------------------------- impact map


def test_impact_map_phases_match_naive_modulo():
    scene = vi.load_scene(SWEEPS / "forced_resonance.toml")
    ds = vi.simulate(scene, t_end=3.0)
    m = vi.impact_map(ds)
    assert m.sizes["impact"] == ds.sizes["impact"] > 3
    phase = m["phase"].values
    assert np.all(phase >= 0.0) and np.all(phase < 2 * math.pi)
    omega = scene.forcing.omega
    naive = np.array([math.fmod(omega * t, 2 * math.pi) for t in ds["impact_time"].values])
    np.testing.assert_allclose(phase, naive, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(m["velocity"].values, ds["velocity_before"].values)
    assert m["phase"].attrs["units"] == "rad"


def test_impact_map_refuses_unforced_scene():
    ds = vi.simulate(vi.load_scene(SWEEPS / "free_vibration.toml"), t_end=1.0)
    with pytest.raises(ValueError, match="not forced"):
        vi.impact_map(ds)


# --------------------------------------------------------------------------- open_results


def test_open_results_round_trip_and_releases_the_file(tmp_path):
    ds = vi.simulate(vi.load_scene(SWEEPS / "free_vibration.toml"), t_end=1.0)
    path = tmp_path / "free.nc"
    write_netcdf(ds, path)
    back = vi.open_results(path)
    np.testing.assert_array_equal(back["impact_time"].values, ds["impact_time"].values)
    assert back.attrs["vibroimpact_version"] == vi.__version__
    write_netcdf(ds.isel(impact=slice(0, 1)), path)  # overwrite while `back` is alive
    os.remove(path)                                  # closed: removable while `back` is in use
    assert back.sizes["impact"] == ds.sizes["impact"]


def test_open_results_sweep(tmp_path):
    ds = _tiny_sweep([9.8696, 12.0])
    from vibroimpact.sweep import write_sweep

    write_sweep(ds, tmp_path / "s.nc")
    back = vi.open_results(tmp_path / "s.nc")
    assert back.attrs["kind"] == "bifurcation"
    assert list(vi.orbit_labels(back).values) == list(vi.orbit_labels(ds).values)


def test_open_results_rejects_foreign_files(tmp_path):
    foreign = tmp_path / "other.nc"
    xr.Dataset({"a": ("x", np.arange(3.0))}, attrs={"title": "someone else's"}).to_netcdf(foreign)
    with pytest.raises(ValueError, match="not a vibroimpact dataset") as err:
        vi.open_results(foreign)
    assert str(foreign) in str(err.value)
    text = tmp_path / "notes.txt"
    text.write_text("hello\n")
    with pytest.raises(ValueError, match="cannot open as netCDF") as err:
        vi.open_results(text)
    assert str(text) in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(FileNotFoundError, match="not found"):
        vi.open_results(tmp_path / "missing.nc")


# --------------------------------------------------------------------------- files of earlier versions


def test_files_of_earlier_versions_open_with_todays_dimension_names(tmp_path):
    """A simulation with a ``time`` dimension and a timing sweep with a ``method`` dimension
    (as earlier versions wrote them) open with ``t`` and ``solver``; the data are untouched."""
    scene = scene_from_dict({"beam": {"modes": 2}, "initial": {"velocity": [20.0]},
                             "solver": {"t_end": 0.5}, "output": {"sample_dt": 0.05}})
    sim = vi.simulate(scene)
    write_netcdf(sim.rename(t="time"), tmp_path / "old_sim.nc")
    text = ('kind = "timing"\n[beam]\nmodes = 1\n[initial]\nvelocity = [20.0]\n[solver]\n'
            't_end = 0.3\n[sweep]\nmethods = ["exact"]\nrepeats = 1\nerror_samples = 10\n')
    import tomllib

    timing = run_sweep(sweep_from_dict(tomllib.loads(text), text=text, source="t.toml"))
    write_netcdf(timing.rename(solver="method"), tmp_path / "old_timing.nc")

    old_sim = vi.open_results(tmp_path / "old_sim.nc")
    assert "t" in old_sim.dims and "time" not in old_sim.dims
    np.testing.assert_array_equal(old_sim.w.sel(t=sim.t.values[3]).values, sim.w.values[3])
    old_timing = vi.open_results(tmp_path / "old_timing.nc")
    assert "solver" in old_timing.dims and "method" not in old_timing.dims
    assert old_timing.impacts.sel(solver="exact").values.tolist() == \
        timing.impacts.sel(solver="exact").values.tolist()
    current = vi.open_results(tmp_path / "old_sim.nc")            # and today's files unchanged
    write_netcdf(sim, tmp_path / "new_sim.nc")
    assert set(vi.open_results(tmp_path / "new_sim.nc").dims) == set(current.dims)
