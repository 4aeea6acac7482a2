"""simulate(): closed forms, energy identities, grazing, chatter, mode reduction, the Dataset."""

import math

import numpy as np
import pytest
import xarray as xr
from scipy.optimize import minimize_scalar

import vibroimpact as vi
from vibroimpact.engine import INITIAL_IMPACT_CAPACITY, prepare, run
from vibroimpact.engine.closed_form import run_closed_form
from vibroimpact.scene import scene_from_dict, with_value

W1 = math.pi**2
CP = {"CP1": [0.2, 0.3, 0.7], "CP2": [0.15, 0.4, 0.8], "CP3": [0.1, 0.35, 0.9]}


def free_scene(t_end=10.0, restitution=1.0, law="impulse", points=(), modes=4):
    return scene_from_dict({
        "beam": {"modes": modes},
        "obstacle": {"x": 0.5, "law": law, "restitution": restitution, "points": list(points)},
        "initial": {"displacement": [-1.01]},
        "solver": {"t_end": t_end},
    })


def forced_scene(t_end=5.0, restitution=0.8, omega=1.63 * W1, damping=0.0, modes=4):
    return scene_from_dict({
        "beam": {"modes": modes, "damping": damping},
        "obstacle": {"x": 0.5, "restitution": restitution},
        "forcing": {"amplitude": 72.0, "x": 0.5, "omega": omega},
        "solver": {"t_end": t_end},
    })


def test_first_impact_time_closed_form():
    ds = vi.simulate(free_scene(t_end=1.0))
    exact = (math.pi - math.acos(1 / 1.01)) / W1
    assert ds.sizes["impact"] >= 1
    assert abs(ds.impact_time.values[0] - exact) <= 1e-14 * exact


def test_energy_conserved_over_1000_impacts():
    ds = vi.simulate(free_scene(t_end=700.0))
    assert ds.attrs["status"] == "ok"
    assert ds.sizes["impact"] >= 1000
    e0 = ds.attrs["energy_initial"]
    assert np.max(np.abs(ds.energy_after.values - e0)) < 1e-12 * e0
    assert abs(ds.attrs["energy_final"] - e0) < 1e-12 * e0
    assert abs(ds.attrs["energy_residual"]) < 1e-12
    np.testing.assert_allclose(ds.velocity_after.values, -ds.velocity_before.values, rtol=1e-14)


@pytest.mark.parametrize("restitution", [0.0, 0.5, 0.8, 0.95])
def test_energy_loss_per_impact_is_the_identity(restitution):
    """impulse law: E- - E+ = (1 - R^2) v-^2 / (2U) exactly (U = 4 at x_i = 0.5, 4 modes)."""
    ds = vi.simulate(forced_scene(t_end=3.0, restitution=restitution))
    assert ds.sizes["impact"] >= (1 if restitution == 0 else 3)
    v = ds.velocity_before.values
    loss = ds.energy_before.values - ds.energy_after.values
    expected = (1 - restitution**2) * v**2 / (2 * ds.attrs["unit_velocity"])
    assert ds.attrs["unit_velocity"] == pytest.approx(4.0, rel=1e-15)
    if restitution < 1:
        np.testing.assert_allclose(loss, expected, rtol=1e-12, atol=1e-12 * ds.energy_before.values.max())
    np.testing.assert_allclose(ds.velocity_after.values, -restitution * v, rtol=1e-13,
                               atol=1e-14 * np.abs(v).max())   # v+ = v- - (1+R) v-: rounding of v-
    np.testing.assert_allclose(ds.impulse.values, -(1 + restitution) * v / 4.0, rtol=1e-14)


def test_collocation_sets_change_energy_differently():
    """The paper's Fig. 7: with R = 1 the collocation law changes the energy at impacts, and
    by an amount that depends on the collocation set; the impulse law conserves it."""
    energies = {}
    for name, points in CP.items():
        ds = vi.simulate(free_scene(t_end=3.0, law="collocation", points=points))
        e0 = ds.attrs["energy_initial"]
        jumps = ds.energy_after.values - ds.energy_before.values
        assert np.max(np.abs(jumps)) > 1e-3 * e0, name
        np.testing.assert_allclose(np.abs(ds.velocity_after.values), np.abs(ds.velocity_before.values),
                                   rtol=1e-12)        # R = 1 still holds at x_i
        energies[name] = ds.energy_after.values[:3]
    assert not np.allclose(energies["CP1"], energies["CP2"], rtol=1e-3)
    assert not np.allclose(energies["CP1"], energies["CP3"], rtol=1e-3)
    assert not np.allclose(energies["CP2"], energies["CP3"], rtol=1e-3)
    impulse = vi.simulate(free_scene(t_end=3.0))
    np.testing.assert_allclose(impulse.energy_after.values, impulse.attrs["energy_initial"], rtol=1e-13)


def test_collocation_first_impact_matches_matrix_formula():
    """Post-impact modal velocities of the first impact equal Phi^-1 D Phi deta- (Eq. 16)."""
    scene = free_scene(t_end=0.31, law="collocation", points=CP["CP1"])
    ds = vi.simulate(scene)
    t1 = (math.pi - math.acos(1 / 1.01)) / W1
    assert abs(ds.impact_time.values[0] - t1) < 1e-14
    # before the first impact only mode 1 moves: deta_1 = 1.01/sqrt2 * W1 sin(W1 t1)
    deta = np.zeros(4)
    deta[0] = 1.01 / math.sqrt(2) * W1 * math.sin(W1 * t1)
    x = np.array(CP["CP1"] + [0.5])
    phi = math.sqrt(2) * np.sin(np.pi * np.outer(x, np.arange(1, 5)))
    d = np.diag([1.0, 1.0, 1.0, -1.0])
    after = np.linalg.solve(phi, d @ phi @ deta)
    e_after = 0.5 * np.sum(after**2 + (np.arange(1, 5) ** 2 * W1 * (np.eye(4)[0] * -1.01 / math.sqrt(2) * math.cos(W1 * t1))) ** 2)
    assert ds.energy_after.values[0] == pytest.approx(e_after, rel=1e-12)


def _two_mode_scene(c1, c3, t_end):
    return scene_from_dict({
        "beam": {"modes": 3},
        "obstacle": {"x": 0.5},
        "initial": {"modal_displacement": [c1, 0.0, c3], "modal_velocity": [0.0, 0.0, 0.0]},
        "solver": {"t_end": t_end},
    })


def _grazing_amplitudes(peak_value):
    """Scale a two-mode free motion so that w(0.5, t) peaks at exactly ``peak_value``."""
    c1, c3 = -0.6, 0.05
    w = lambda t: math.sqrt(2) * (c1 * math.cos(W1 * t) - c3 * math.cos(9 * W1 * t))
    res = minimize_scalar(lambda t: -w(t), bracket=(0.30, 1 / math.pi, 0.33), tol=1e-12)
    scale = peak_value / w(res.x)
    return c1 * scale, c3 * scale, res.x


def test_grazing_impact_inside_one_microsecond_is_found():
    """Peak penetration 1.2e-11: the beam is beyond the stop for ~1e-6 time units only."""
    c1, c3, t_peak = _grazing_amplitudes(1 + 1.2e-11)
    ds = vi.simulate(_two_mode_scene(c1, c3, t_end=0.5))
    assert ds.sizes["impact"] == 1
    assert abs(ds.impact_time.values[0] - t_peak) < 1e-6
    # entry velocity ~ sqrt(2 * p * |w''|): tiny but positive
    assert 0 < ds.velocity_before.values[0] < 1e-3


def test_near_miss_is_no_impact_and_is_reported_as_grazing_margin():
    c1, c3, _ = _grazing_amplitudes(1 - 1e-9)
    ds = vi.simulate(_two_mode_scene(c1, c3, t_end=0.5))
    assert ds.sizes["impact"] == 0
    assert ds.attrs["grazing_margin"] == pytest.approx(1e-9, abs=1e-13)


def test_max_impacts_is_an_argument():
    scene = with_value(free_scene(t_end=100.0), "solver.max_impacts", 7)
    ds = vi.simulate(scene)
    assert ds.attrs["status"] == "max_impacts"
    assert ds.sizes["impact"] == 7


def test_impact_buffer_grows_and_resumes_transparently():
    model_scene = free_scene(t_end=200.0)
    small = run(prepare(model_scene), model_scene, 200.0)
    assert small.impacts.shape[0] > INITIAL_IMPACT_CAPACITY   # buffer had to grow
    times = small.impacts[:, 0]
    assert np.all(np.diff(times) > 0)


@pytest.mark.parametrize("scene", [
    forced_scene(t_end=3.0, restitution=0.8),
    free_scene(t_end=5.0, restitution=0.7),
    forced_scene(t_end=3.0, restitution=1.0, omega=W1, damping=0.01),
], ids=["forced", "free", "damped-resonant"])
def test_dropped_modes_do_not_change_the_result(scene):
    reduced = prepare(scene)
    full = prepare(scene, reduce=False)
    assert reduced.dropped == [2, 4] and full.dropped == []
    a = run(reduced, scene, scene.solver.t_end)
    b = run(full, scene, scene.solver.t_end)
    assert a.impacts.shape == b.impacts.shape
    np.testing.assert_allclose(a.impacts, b.impacts, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.eta, b.eta, rtol=1e-10, atol=1e-12)
    assert np.all(a.eta[[1, 3]] == 0)


def test_no_forcing_means_no_forcing_terms():
    model = prepare(free_scene())
    assert not model.forced
    zero_omega = with_value(forced_scene(), "forcing.omega", 0.0)
    assert not prepare(zero_omega).forced


def test_sampled_output_and_netcdf_round_trip(tmp_path):
    from vibroimpact.io import write_netcdf

    scene = scene_from_dict({
        "beam": {"modes": 4}, "obstacle": {"x": 0.5},
        "initial": {"displacement": [-1.01]},
        "solver": {"t_end": 2.0}, "output": {"sample_dt": 0.01},
    })
    ds = vi.simulate(scene)
    assert ds.sizes["t"] == 201
    assert np.all(ds.w.values <= 1 + 1e-12)
    np.testing.assert_allclose(ds.energy.values, ds.attrs["energy_initial"], rtol=1e-13)
    # between impacts w follows the closed form: before the first impact w = -1.01 cos(W1 t)
    early = ds.t.values < 0.3
    np.testing.assert_allclose(ds.w.values[early], -1.01 * np.cos(W1 * ds.t.values[early]),
                               atol=1e-13)
    path = tmp_path / "out.nc"
    write_netcdf(ds, path)
    back = xr.open_dataset(path)
    for name in ["impact_time", "velocity_before", "eta_final", "w", "energy"]:
        np.testing.assert_array_equal(back[name].values, ds[name].values)
        assert "units" in back[name].attrs and "long_name" in back[name].attrs
    assert back.attrs["status"] == "ok"
    assert back.attrs["beam_modes"] == 4
    assert back.attrs["vibroimpact_version"] == vi.__version__
    back.close()


def test_dataset_contract_names():
    ds = vi.simulate(forced_scene(t_end=1.0))
    for name in ["impact_time", "velocity_before", "velocity_after", "energy_before",
                 "energy_after", "impulse", "eta_final", "eta_dot_final", "stick_start", "stick_end"]:
        assert name in ds.variables, name
    for name in ["energy_initial", "energy_final", "energy_residual", "work_force", "energy_lost",
                 "min_impact_velocity", "grazing_margin", "method", "status", "vibroimpact_version",
                 "forcing_omega", "obstacle_restitution", "beam_modes", "solver_t_end"]:
        assert name in ds.attrs, name
    np.testing.assert_array_equal(ds.attrs["dropped_modes"], [2, 4])
    assert ds.attrs["dropped_modes"].dtype.kind == "i"


def test_overrides_are_validated():
    with pytest.raises(ValueError, match="solver.t_end"):
        vi.simulate(free_scene(), t_end=-1.0)
    with pytest.raises(ValueError, match="solver.method"):
        vi.simulate(free_scene(), method="ode45")


@pytest.mark.parametrize("scene", [
    forced_scene(t_end=20.0, restitution=1.0, omega=W1),
    forced_scene(t_end=20.0, restitution=0.8),
    forced_scene(t_end=20.0, restitution=0.5, omega=W1, damping=0.02),
    free_scene(t_end=20.0, restitution=0.7),
], ids=["resonant-R1", "R08", "damped-resonant", "free-R07"])
def test_energy_balance_closes(scene):
    """E_final - E_initial = work of the force - impact losses - damping, with the work and
    the dissipation integrated independently of the propagated state."""
    ds = vi.simulate(scene)
    a = ds.attrs
    assert a["status"] == "ok"
    assert abs(a["energy_residual"]) < 1e-11
    lost = np.sum(ds.energy_before.values - ds.energy_after.values)
    assert a["energy_lost_impacts"] == pytest.approx(lost, rel=1e-12, abs=1e-12 * a["energy_initial"] + 1e-12)
    if scene.beam.damping:
        assert a["energy_lost_damping"] > 0
    if not scene.forcing.amplitude:
        assert a["work_force"] == 0.0


def test_energy_audit_can_be_switched_off():
    ds = vi.simulate(with_value(forced_scene(t_end=2.0), "solver.energy_audit", False))
    assert math.isnan(ds.attrs["work_force"]) and math.isnan(ds.attrs["energy_residual"])
    free = vi.simulate(with_value(free_scene(t_end=2.0, restitution=0.5), "solver.energy_audit", False))
    assert abs(free.attrs["energy_residual"]) < 1e-12     # nothing to integrate: still exact


def test_energy_audit_gives_up_rather_than_hang():
    """Regression (found by fuzzing): a huge forcing frequency would need ~1e15 quadrature
    nodes; the quadrature audit is dropped (NaN work) instead of running for ever, and the
    closed-form audit (the default, no nodes) completes and balances."""
    scene = with_value(forced_scene(t_end=1.0), "forcing.omega", 99604401089358.0)
    ds = vi.simulate(scene)
    assert ds.attrs["t_reached"] == 1.0
    assert math.isfinite(ds.attrs["work_force"]) and abs(ds.attrs["energy_residual"]) < 1e-12
    quadrature = run_closed_form(prepare(scene), scene, 1.0, audit_quadrature=True)
    assert quadrature.t_reached == 1.0 and math.isnan(quadrature.work_force)
