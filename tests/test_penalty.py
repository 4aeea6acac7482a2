"""Penalty contact with the exact method: the rank-one contact modes, the closed-form contact
phase against brute-force integration, energy, the stiff limit (-> impulse with R = 1), and
the scan method."""

import math

import numpy as np
import pytest

from naive import assert_contacts_match, naive_penalty, naive_rank_one_eigenvalues
from vibroimpact import modal, simulate
from vibroimpact.engine.contact import rank_one_eigh
from vibroimpact.scene import scene_from_dict

FREE = {"beam": {"modes": 4}, "initial": {"displacement": [-1.01]}}


def penalty_scene(stiffness, t_end=1.0, **tables):
    data = {"beam": {"modes": 4}, "obstacle": {"law": "penalty", "stiffness": stiffness},
            "initial": {"displacement": [-1.01]}, "solver": {"t_end": t_end}}
    for table, values in tables.items():
        data.setdefault(table, {}).update(values)
    return scene_from_dict(data)


@pytest.mark.parametrize("stiffness", [1e2, 1e6, 1e12, 1e15, 1e18])
def test_rank_one_eigenvalues_match_a_60_digit_reference(stiffness):
    n = 5
    d = modal.frequencies(n) ** 2
    p = modal.mode_shapes(0.37, n)
    mu, v = rank_one_eigh(d, p, stiffness)
    ref = naive_rank_one_eigenvalues(d, p, stiffness)
    assert np.max(np.abs(mu - ref) / ref) < 4e-15
    assert np.max(np.abs(v.T @ v - np.eye(n))) < 1e-14
    # a plain eigh loses the small eigenvalues at large K (the reason for the secular route)
    if stiffness >= 1e15:
        plain = np.linalg.eigvalsh(np.diag(d) + stiffness * np.outer(p, p))
        assert abs(plain[0] - ref[0]) / ref[0] > 1e-10


def test_rank_one_eigenvectors_diagonalise_the_matrix_at_moderate_k():
    d = modal.frequencies(6) ** 2
    p = modal.mode_shapes(0.61, 6)
    mu, v = rank_one_eigh(d, p, 1e3)
    a = np.diag(d) + 1e3 * np.outer(p, p)
    assert np.allclose(v.T @ a @ v, np.diag(mu), rtol=0, atol=1e-9 * mu.max())


@pytest.mark.parametrize("forced", [False, True])
def test_contacts_match_brute_force_integration(forced):
    extra = ({"forcing": {"amplitude": 72.0, "omega": 1.63 * math.pi**2},
              "beam": {"modes": 4, "damping": 0.02}} if forced else {})
    scene = penalty_scene(1e4, t_end=2.0, **extra)
    ds = simulate(scene)
    assert ds.status == "ok"
    eta0 = modal.sine_series_to_modal([-1.01], 4)
    ref = naive_penalty(4, 0.5, 1e4, eta0, np.zeros(4), 2.0,
                        F=72.0 if forced else 0.0, Omega=1.63 * math.pi**2 if forced else 0.0,
                        zeta=0.02 if forced else 0.0)
    closed = assert_contacts_match(ds, ref, 2.0, time_tol=1e-8, velocity_atol=1e-8,
                                   depth_rtol=1e-5, at_least=2)
    assert np.allclose(ds.velocity_before, [c[2] for c in closed], rtol=1e-7, atol=1e-8)
    assert abs(ds.energy_residual) < 1e-10


@pytest.mark.parametrize("stiffness", [1e2, 1e6, 1e12, 1e15])
def test_linear_spring_conserves_energy_across_contacts(stiffness):
    ds = simulate(penalty_scene(stiffness, t_end=3.0))
    assert ds.status == "ok" and ds.impact_time.size >= 3
    e0 = ds.energy_initial
    assert np.max(np.abs(ds.energy_after - ds.energy_before)) < 1e-12 * e0
    assert abs(ds.energy_residual) < 1e-12
    assert np.all(ds.contact_duration > 0) and np.all(ds.max_penetration > 0)


def test_stiff_contact_has_the_rigid_limit_duration_and_depth():
    """K = 1e12: the effective mass at x_i is 1/U, so the contact is a half period of
    sqrt(K U) and its depth v / sqrt(K U) (to O(omega / sqrt(K U)))."""
    ds = simulate(penalty_scene(1e12))
    u = float(np.sum(modal.mode_shapes(0.5, 4) ** 2))
    s = math.sqrt(1e12 * u)
    v = ds.velocity_before.values
    assert np.allclose(ds.contact_duration, math.pi / s, rtol=1e-4)
    assert np.allclose(ds.max_penetration, v / s, rtol=1e-4)
    assert np.allclose(ds.impulse, -2.0 * v / u, rtol=1e-4)       # = impulse law, R = 1


def test_penalty_converges_to_impulse_with_r_1_like_k_to_the_minus_half():
    impulse = simulate(scene_from_dict({**FREE, "solver": {"t_end": 2.0}}))
    ks = np.array([1e6, 1e8, 1e10, 1e12])
    errors = []
    for k in ks:
        ds = simulate(penalty_scene(k, t_end=2.0))
        m = min(ds.impact_time.size, impulse.impact_time.size, 3)
        errors.append(np.max(np.abs(ds.impact_time.values[:m] - impulse.impact_time.values[:m])))
    slope = np.polyfit(np.log10(ks), np.log10(errors), 1)[0]
    assert -0.65 < slope < -0.35, (errors, slope)
    assert errors[-1] < 1e-5


def test_run_ending_inside_a_contact_keeps_the_spring_energy():
    first = simulate(penalty_scene(1e2, t_end=1.0))
    t_mid = float(first.impact_time[0] + 0.5 * first.contact_duration[0])
    ds = simulate(penalty_scene(1e2, t_end=t_mid))
    assert ds.energy_stored > 0.0
    assert abs(ds.energy_residual) < 1e-12
    assert ds.contact_duration.values[-1] == pytest.approx(t_mid - float(first.impact_time[0]))


def test_scan_with_a_small_step_matches_exact_and_a_large_one_misses_a_graze():
    exact = simulate(penalty_scene(1e4, t_end=2.0))
    scan = simulate(penalty_scene(1e4, t_end=2.0, solver={"method": "scan", "dt": 1e-3}))
    assert scan.method == "scan"
    assert np.allclose(scan.impact_time, exact.impact_time, rtol=0, atol=1e-10)
    # a first-mode swing that reaches the stop for ~2e-3 of time: scan at 1e-2 steps over it
    graze = {"beam": {"modes": 1}, "initial": {"displacement": [-(1.0 + 1e-6)]},
             "solver": {"t_end": 0.5}}
    certified = simulate(scene_from_dict(graze))
    coarse = simulate(scene_from_dict({**graze, "solver": {"t_end": 0.5, "method": "scan",
                                                           "dt": 0.01}}))
    assert certified.impact_time.size == 1 and coarse.impact_time.size == 0


def test_nonlinear_contact_is_refused_by_closed_form_methods():
    for method, extra in (("exact", {}), ("scan", {"dt": 1e-3})):
        with pytest.raises(ValueError, match=r'rk4.*dopri5'):
            scene_from_dict({"obstacle": {"law": "penalty", "exponent": 1.5},
                             "solver": {"method": method, **extra}})
    with pytest.raises(ValueError, match="obstacle.contact_damping"):
        scene_from_dict({"obstacle": {"law": "penalty", "contact_damping": 0.1}})


def test_rk4_step_beyond_stability_is_refused_with_the_largest_stable_step():
    with pytest.raises(ValueError, match=r"solver\.dt.*largest stable dt is 0\.0177"):
        scene_from_dict({"solver": {"method": "rk4", "dt": 0.02}})
    scene_from_dict({"solver": {"method": "rk4", "dt": 0.0177}})
    with pytest.raises(ValueError, match=r"stiffest contact mode.*largest stable dt is 1\.4e-06"):
        scene_from_dict({"obstacle": {"law": "penalty", "stiffness": 1e12},
                         "solver": {"method": "rk4", "dt": 1e-5}})
    with pytest.raises(ValueError, match=r"solver\.dt is not set: .*needs it"):
        scene_from_dict({"solver": {"method": "scan"}})


@pytest.mark.parametrize("stiffness", [1e6, 1e12])
def test_exact_penalty_matches_dopri5_at_tight_tolerance_forced_and_damped(stiffness):
    tables = {"beam": {"modes": 9, "damping": 0.01},
              "forcing": {"amplitude": 72.0, "omega": math.pi**2}}
    exact = simulate(penalty_scene(stiffness, t_end=1.0, **tables))
    dopri = simulate(penalty_scene(stiffness, t_end=1.0, **tables,
                                   solver={"method": "dopri5", "rtol": 1e-12, "atol": 1e-14}))
    assert exact.status == dopri.status == "ok"
    assert exact.impact_time.size == dopri.impact_time.size >= 3
    assert np.max(np.abs(exact.impact_time - dopri.impact_time)) < 1e-8
    assert np.max(np.abs(exact.contact_duration - dopri.contact_duration)) < 1e-8
    np.testing.assert_allclose(exact.velocity_after, dopri.velocity_after, rtol=1e-6)
    np.testing.assert_allclose(exact.max_penetration, dopri.max_penetration, rtol=1e-6)
    assert abs(exact.energy_residual) < 1e-10


def test_penalty_bifurcation_sweep_with_continuation_exact_and_dopri5_agree():
    """A sweep hands each point's final state -- possibly inside a contact -- to the next;
    on these damped periodic attractors the closed form and dopri5 end in the same place."""
    from vibroimpact.sweep import run_sweep, sweep_from_dict

    out = {}
    for method in ("exact", "dopri5"):
        spec = sweep_from_dict({
            "beam": {"modes": 2, "damping": 0.02},
            "obstacle": {"law": "penalty", "stiffness": 1e4},
            "forcing": {"amplitude": 72.0, "omega": 8.0},
            "solver": {"method": method, "rtol": 1e-11, "atol": 1e-13},
            "sweep": {"parameter": "forcing.omega", "start": 7.0, "stop": 9.0, "num": 5,
                      "continuation": "both", "transient_periods": 20, "record_periods": 6}})
        ds = run_sweep(spec)
        assert (ds.status.values == 0).all()
        assert np.isfinite(ds.strobe_w.values).all()
        out[method] = ds
    np.testing.assert_allclose(out["dopri5"].strobe_w, out["exact"].strobe_w, atol=1e-6)
    np.testing.assert_array_equal(out["dopri5"].impacts, out["exact"].impacts)
