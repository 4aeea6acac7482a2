"""Sticking: accumulating impacts hand over to the held beam, released where the contact force
vanishes; checked against the geometric series of the impacts and a naive constrained
integration (tests/naive.py)."""

import math

import numpy as np
import pytest

import vibroimpact as vi
from vibroimpact.scene import scene_from_dict, with_value
from vibroimpact.engine import prepare, run

import naive

W1 = math.pi**2


def push_scene(t_end=2 * math.pi, restitution=0.8, damping=0.0, sample_dt=None):
    """The slow strong push of issue 5: F = 200, omega = 1, from rest."""
    d = {"beam": {"modes": 4, "damping": damping}, "obstacle": {"x": 0.5, "restitution": restitution},
         "forcing": {"amplitude": 200.0, "x": 0.5, "omega": 1.0}, "solver": {"t_end": t_end}}
    if sample_dt:
        d["output"] = {"sample_dt": sample_dt}
    return scene_from_dict(d)


@pytest.fixture(scope="module")
def push():
    return vi.simulate(push_scene(sample_dt=1e-3))


def test_slow_push_sticks_instead_of_chattering(push):
    assert push.attrs["status"] == "ok"
    assert push.sizes["stick"] >= 1
    start = push.stick_start.values[0]
    assert 0.8 < start < 0.9
    assert push.stick_end.values[0] > start + 1.0          # held for a long part of the period
    assert np.all(push.stick_force_start.values > 0)
    assert np.all(np.abs(push.stick_force_release.values) < 1e-9 * push.stick_force_start.values)
    assert np.max(push.w.values) <= 1 + 1e-12              # never through the stop
    assert abs(push.attrs["energy_residual"]) < 1e-9
    held = (push.t.values > start + 1e-3) & (push.t.values < push.stick_end.values[0] - 1e-3)
    np.testing.assert_allclose(push.w.values[held], 1.0, atol=1e-12)
    np.testing.assert_allclose(push.w_dot.values[held], 0.0, atol=1e-9)


def test_stick_start_is_the_accumulation_point(push):
    """Impact intervals shrink by ~R; their geometric series, summed from well-resolved
    impacts (v- above 1e-4 of the largest), ends where the engine starts sticking.  The
    ratio drifts by ~1e-3 as the push changes, so the series predicts the end to ~1e-6."""
    start = push.stick_start.values[0]
    before = push.impact_time.values <= start
    t = push.impact_time.values[before]
    v = push.velocity_before.values[before]
    resolved = np.flatnonzero(v > 1e-4 * v.max())[-4:]
    gaps = t[resolved[1:]] - t[resolved[1:] - 1]
    ratios = gaps / (t[resolved[1:] - 1] - t[resolved[1:] - 2])
    np.testing.assert_allclose(ratios, 0.8, rtol=3e-3)     # intervals shrink by ~R (the push drifts)
    r = ratios[-1]
    accumulation = t[resolved[-1]] + gaps[-1] * r / (1 - r)
    assert abs(start - accumulation) < 2e-6
    assert start >= t[-1]                                 # after every impact it absorbed


def test_release_matches_naive_constrained_dynamics(push):
    scene = push_scene()
    start = push.stick_start.values[0]
    model = prepare(scene)
    held = run(model, scene, start + 1e-6)                 # the held state just after sticking
    assert held.sticks.shape[0] == 1 and held.sticks[0, 3] > 0   # still held at that time
    release, force = naive.naive_held_release(4, 0.5, held.eta, held.deta, start + 1e-6,
                                              2 * math.pi, F=200.0, x_f=0.5, Omega=1.0)
    assert force > 0
    assert abs(push.stick_end.values[0] - release) < 1e-8


def test_damped_push_sticks_and_releases_like_the_reference():
    scene = push_scene(damping=0.02)
    ds = vi.simulate(scene)
    assert ds.attrs["status"] == "ok" and ds.sizes["stick"] >= 1
    start = ds.stick_start.values[0]
    held = run(prepare(scene), scene, start + 1e-6)
    release, _ = naive.naive_held_release(4, 0.5, held.eta, held.deta, start + 1e-6, 2 * math.pi,
                                          F=200.0, x_f=0.5, Omega=1.0, zeta=0.02)
    assert abs(ds.stick_end.values[0] - release) < 1e-8


@pytest.mark.parametrize("forced", [False, True])
def test_restitution_zero(forced):
    """R = 0: every impact leads at once to sticking or to release; never a hang."""
    d = {"beam": {"modes": 4}, "obstacle": {"x": 0.5, "restitution": 0.0}, "solver": {"t_end": 3.0},
         "output": {"sample_dt": 1e-3}}
    if forced:
        d["forcing"] = {"amplitude": 72.0, "x": 0.5, "omega": 1.63 * W1}
    else:
        d["initial"] = {"displacement": [-1.01]}
    ds = vi.simulate(scene_from_dict(d))
    assert ds.attrs["status"] == "ok"
    assert ds.sizes["impact"] >= 1
    np.testing.assert_allclose(ds.velocity_after.values, 0.0, atol=1e-12)
    assert np.max(ds.w.values) <= 1 + 1e-12
    if not forced:
        # free, R = 0: the first impact stops the beam at x_i; the held beam's internal
        # vibration pulls it off again only when the contact force reaches zero
        assert ds.attrs["energy_final"] < ds.attrs["energy_initial"]


def test_chaotic_forced_cases_run_to_200_and_stick_somewhere():
    """The paper's forcing with R = 0.8 between 1.1 and 1.5 pi^2 is chaotic: when sticking
    happens depends on the last digits, so check the band, not one run."""
    sticks = 0
    for factor in [1.1, 1.2, 1.3, 1.4, 1.5]:
        scene = scene_from_dict({"beam": {"modes": 4}, "obstacle": {"x": 0.5, "restitution": 0.8},
                                 "forcing": {"amplitude": 72.0, "x": 0.5, "omega": factor * W1},
                                 "solver": {"t_end": 200.0}})
        ds = vi.simulate(scene)
        assert ds.attrs["status"] == "ok", factor
        assert ds.attrs["t_reached"] == 200.0
        assert ds.sizes["impact"] < scene.solver.max_impacts
        assert abs(ds.attrs["energy_residual"]) < 1e-9
        sticks += ds.sizes["stick"]
    assert sticks >= 1


def test_impact_cap_still_applies():
    ds = vi.simulate(with_value(push_scene(), "solver.max_impacts", 30))
    assert ds.attrs["status"] == "max_impacts"
    assert ds.sizes["impact"] == 30


def test_an_ordinary_impact_is_never_taken_for_contact():
    """Regression: an accepted point that lands within rounding of the stop just before an
    impact must not make the impact plastic (F = 72, zeta = 0.02, R = 0.8, omega = pi^2:
    a settled period-1 orbit whose impacts all have v- ~ 26)."""
    scene = scene_from_dict({"beam": {"modes": 4, "damping": 0.02},
                             "obstacle": {"x": 0.5, "restitution": 0.8},
                             "forcing": {"amplitude": 72.0, "x": 0.5, "omega": W1},
                             "solver": {"t_end": 240 * 2 * math.pi / W1}})
    ds = vi.simulate(scene)
    assert ds.attrs["status"] == "ok" and ds.sizes["stick"] == 0
    late = ds.impact_time.values > 200 * 2 * math.pi / W1
    np.testing.assert_allclose(ds.velocity_after.values, -0.8 * ds.velocity_before.values,
                               rtol=1e-12, atol=1e-12)
    assert np.all(ds.velocity_before.values[late] > 20)


@pytest.mark.parametrize("method", ["exact", "dopri5"])
def test_a_run_resumed_on_the_stop_reports_a_finite_stick_start(method):
    """Regression: a run that starts held on the stop (a sweep's continuation hand-over, or
    any resumed run) has one impact before sticking and no bounce sequence to extrapolate;
    it reported stick_start = inf.  It starts sticking where it starts, and releases where
    the uninterrupted run does."""
    scene = with_value(push_scene(t_end=4.0), "solver.rtol", 1e-10)
    scene = with_value(with_value(scene, "solver.atol", 1e-10), "solver.method", method)
    model = prepare(scene)
    whole = run(model, scene, 4.0)
    first = run(model, scene, 1.5)
    assert first.sticks[0, 0] < 1.5 < whole.sticks[0, 1]        # split while held
    resumed = run(model, scene, 4.0, eta=first.eta, deta=first.deta, t_start=1.5)
    assert resumed.sticks[0, 0] == pytest.approx(1.5, abs=1e-9)
    assert resumed.sticks[0, 1] == pytest.approx(whole.sticks[0, 1], abs=1e-6)
    assert np.all(np.isfinite(resumed.sticks))
