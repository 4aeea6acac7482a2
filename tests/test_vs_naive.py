"""The engine against the independent naive reference (tests/naive.py: solve_ivp DOP853 with
events at rtol 1e-12), scene by scene, over horizons where the reference itself is trustworthy
(the forced R < 1 cases are chaotic: differences grow ~10x per impact after a few periods)."""

import math

import numpy as np
import pytest

import vibroimpact as vi
from vibroimpact.scene import scene_from_dict

import naive

W1 = math.pi**2

SCENES = {
    "free-R1": dict(scene={"beam": {"modes": 4}, "obstacle": {"x": 0.5},
                           "initial": {"displacement": [-1.01]}, "solver": {"t_end": 4.0}},
                    ref=dict(N=4, x_i=0.5, eta0=naive.sine_series_to_modal([-1.01], 4), t_end=4.0)),
    "free-offcentre-R07": dict(
        scene={"beam": {"modes": 5}, "obstacle": {"x": 0.37, "restitution": 0.7},
               "initial": {"displacement": [-1.2, 0.3], "velocity": [0.0, 0.0, 2.0]},
               "solver": {"t_end": 2.0}},
        ref=dict(N=5, x_i=0.37, R=0.7, eta0=naive.sine_series_to_modal([-1.2, 0.3], 5),
                 deta0=naive.sine_series_to_modal([0.0, 0.0, 2.0], 5), t_end=2.0)),
    "forced-resonant-R1": dict(
        scene={"beam": {"modes": 4}, "obstacle": {"x": 0.5},
               "forcing": {"amplitude": 72.0, "x": 0.5, "omega": W1}, "solver": {"t_end": 2.5}},
        ref=dict(N=4, x_i=0.5, F=72.0, x_f=0.5, Omega=W1, t_end=2.5)),
    "forced-R08-damped": dict(
        scene={"beam": {"modes": 4, "damping": 0.02}, "obstacle": {"x": 0.5, "restitution": 0.8},
               "forcing": {"amplitude": 72.0, "x": 0.3, "omega": 1.63 * W1}, "solver": {"t_end": 1.5}},
        ref=dict(N=4, x_i=0.5, R=0.8, F=72.0, x_f=0.3, Omega=1.63 * W1, zeta=0.02, t_end=1.5)),
    "collocation-CP1": dict(
        scene={"beam": {"modes": 4}, "obstacle": {"x": 0.5, "law": "collocation", "points": [0.2, 0.3, 0.7]},
               "initial": {"displacement": [-1.01]}, "solver": {"t_end": 3.0}},
        ref=dict(N=4, x_i=0.5, law="collocation", points=(0.2, 0.3, 0.7),
                 eta0=naive.sine_series_to_modal([-1.01], 4), t_end=3.0)),
}


@pytest.mark.parametrize("name", sorted(SCENES))
def test_engine_matches_naive_reference(name):
    case = SCENES[name]
    ds = vi.simulate(scene_from_dict(case["scene"]))
    ref = naive.naive_simulate(**case["ref"])
    assert ref["status"] == "ok" and ds.attrs["status"] == "ok"
    n = len(ref["impact_time"])
    assert n >= 3
    assert ds.sizes["impact"] == n
    for var in ["impact_time", "velocity_before", "velocity_after", "energy_before", "energy_after", "impulse"]:
        got = ds[var].values
        want = np.asarray(ref[var])
        scale = max(1.0, np.max(np.abs(want)))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-7 * scale, err_msg=var)
    np.testing.assert_allclose(ds.eta_final.values, ref["eta_final"], atol=1e-7)
    np.testing.assert_allclose(ds.eta_dot_final.values, ref["eta_dot_final"], atol=1e-6 * W1)
    assert ds.attrs["energy_final"] == pytest.approx(ref["energy_final"], rel=1e-8)


def test_engine_is_more_accurate_than_the_reference_on_a_closed_form():
    """Single mode, free, R = 0.8: impact k happens at a closed-form time; the engine is at
    rounding level where DOP853 at rtol 1e-12 drifts by ~1e-12 k^2."""
    scene = scene_from_dict({"beam": {"modes": 1}, "obstacle": {"x": 0.5, "restitution": 0.8},
                             "initial": {"displacement": [-2.0]}, "solver": {"t_end": 3.0}})
    ds = vi.simulate(scene)
    # w = A cos(W1 (t - t0)) phases: between impacts the free oscillation has amplitude A_k
    # with w = 1 at impact, velocity v_k -> -R v_k; so A_{k+1}^2 = 1 + (R v_k / W1)^2.
    t, v = [], []
    amp = 2.0
    # first impact: -2 cos(W1 t) = 1
    tk = math.acos(-0.5) / W1
    vk = W1 * math.sqrt(amp**2 - 1)
    for _ in range(ds.sizes["impact"]):
        t.append(tk)
        v.append(vk)
        vk_after = 0.8 * vk
        amp = math.sqrt(1 + (vk_after / W1) ** 2)
        # leave w = 1 with velocity -vk_after, return to w = 1 with +vk_after after the
        # free arc: duration = 2 (pi - arccos(1/amp)) / W1
        tk = tk + 2 * (math.pi - math.acos(1 / amp)) / W1
        vk = vk_after
    np.testing.assert_allclose(ds.impact_time.values, t, rtol=0, atol=2e-14 * max(t))
    np.testing.assert_allclose(ds.velocity_before.values, v, rtol=1e-13)
