"""Tangent dynamics through sticking (the complete-chattering limit map, kernels/tangent.py).

The exact monodromy of periodic sticking orbits -- chattering into the held phase (R = 0.5),
plastic impacts held or flying on (R = 0), with damping and without -- against central finite
differences of the package's own map, computed here one coordinate at a time; every perturbed
run must keep the impacts and sticking intervals of the orbit, else the comparison is invalid
and the test fails.  Then the cases that must stay NaN, each with its reason, and the
sweep's multipliers of a sticking point.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import vibroimpact as vi
from vibroimpact.engine import prepare, run
from vibroimpact.engine.stability import lyapunov_from_periods, stroboscopic_map, tangent
from vibroimpact.scene import scene_from_dict
from vibroimpact.sweep import simulate_point

PI2 = math.pi**2


def sticking_scene(restitution, damping, law="impulse"):
    """A slow forcing (0.3 omega_1) that presses the beam onto an off-centre stop for part of
    every period."""
    obstacle = {"x": 0.45, "restitution": restitution, "law": law}
    if law == "collocation":
        obstacle["points"] = [0.2, 0.7]
    return scene_from_dict({
        "beam": {"modes": 3, "damping": damping}, "obstacle": obstacle,
        "forcing": {"amplitude": 72.0, "x": 0.3, "omega": 0.3 * PI2}})


def settled(scene, periods=200):
    model = prepare(scene)
    res = run(model, scene, periods * 2 * math.pi / scene.forcing.omega, energy_audit=False)
    assert res.status_name == "ok"
    return model, res.eta, res.deta


def naive_monodromy(model, scene, eta, deta, periods, rel):
    """Central differences of the engine's p-period map (simulate from perturbed states, the
    state at p T), and the set of (impacts, sticking rows) of the perturbed runs."""
    act = model.active
    n = act.size
    x0 = np.concatenate([eta[act], deta[act]])
    span = periods * 2 * math.pi / scene.forcing.omega
    jac = np.empty((2 * n, 2 * n))
    counts = set()
    for k in range(2 * n):
        h = rel * max(1.0, abs(x0[k]))
        images = []
        for sign in (1.0, -1.0):
            x = x0.copy()
            x[k] += sign * h
            e, d = np.zeros(model.n_modes), np.zeros(model.n_modes)
            e[act], d[act] = x[:n], x[n:]
            res = run(model, scene, span, eta=e, deta=d, energy_audit=False)
            assert res.status_name == "ok"
            counts.add((res.impacts.shape[0], res.sticks.shape[0]))
            images.append(np.concatenate([res.eta[act], res.deta[act]]))
        jac[:, k] = (images[0] - images[1]) / (2 * h)
    return jac, counts


ORBITS = {
    # restitution, damping, law, periods of the orbit, relative perturbation
    "chatter_damped": (0.5, 0.02, "impulse", 1, 3e-7),     # 21 chattering impacts, then held
    "plastic_damped": (0.0, 0.02, "impulse", 1, 3e-7),     # held twice, flies on once
    "plastic_undamped": (0.0, 0.0, "impulse", 2, 1e-7),    # a period-2 orbit, six held phases
    "collocation_plastic": (0.0, 0.02, "collocation", 1, 1e-7),   # three held phases
}


@pytest.fixture(scope="module", params=sorted(ORBITS))
def orbit(request):
    restitution, damping, law, periods, rel = ORBITS[request.param]
    scene = sticking_scene(restitution, damping, law)
    model, eta, deta = settled(scene)
    span = periods * 2 * math.pi / scene.forcing.omega
    res = run(model, scene, span, eta=eta, deta=deta, energy_audit=False)
    return request.param, scene, model, eta, deta, periods, rel, res


def test_the_orbits_are_periodic_and_stick(orbit):
    name, scene, model, eta, deta, periods, rel, res = orbit
    x0 = np.concatenate([eta, deta])
    assert np.allclose(np.concatenate([res.eta, res.deta]), x0, rtol=0, atol=1e-9)
    assert res.sticks.shape[0] >= periods
    assert np.all(res.sticks[:, 2] > 0.0)                  # held by a positive force
    assert np.all(np.abs(res.sticks[:, 3]) < 1e-9)          # released at zero force
    if name == "chatter_damped":
        assert res.impacts.shape[0] > 20 and res.impacts[:, 1].min() < 1e-4
    else:
        assert np.allclose(res.impacts[:, 2], 0.0, atol=1e-12)   # plastic
    if name == "plastic_damped":
        assert res.impacts.shape[0] > res.sticks.shape[0]  # a decision that flies on


def test_sticking_monodromy_matches_finite_differences(orbit):
    """The exact Jacobian through chatter, sticking and release agrees with central
    differences to 1e-6, every perturbed run keeping the orbit's impacts and sticks."""
    name, scene, model, eta, deta, periods, rel, res = orbit
    smap = stroboscopic_map(scene, eta, deta, periods=periods)
    assert smap.status == "ok", smap.reason
    fd, counts = naive_monodromy(model, scene, eta, deta, periods, rel)
    expected = {(res.impacts.shape[0], res.sticks.shape[0])}
    assert counts == expected, (f"{name}: a perturbation changed the impacts or sticking "
                                f"intervals ({counts} != {expected}): the check is invalid")
    err = np.linalg.norm(smap.jacobian - fd) / np.linalg.norm(fd)
    assert err <= 1e-6, f"{name}: relative error {err:.3g}"
    # sticking collapses the constrained directions: the monodromy is singular in exact
    # arithmetic (rank <= 2n - 2 per held phase), and the orbits are stable
    assert np.abs(smap.multipliers[-1]) < 1e-8
    assert np.abs(smap.multipliers[0]) < 1.0


@pytest.mark.parametrize("restitution", [0.8, 0.5])
def test_undamped_slow_push_from_rest_matches_finite_differences(restitution):
    """tests/test_sticking.py's slow push (F = 200, Omega = 1, undamped), its first period
    from rest: some 60-120 impacts chattering into held phases, each released at zero force;
    not a periodic orbit, the map over one period all the same."""
    scene = scene_from_dict({
        "beam": {"modes": 4, "damping": 0.0}, "obstacle": {"x": 0.5, "restitution": restitution},
        "forcing": {"amplitude": 200.0, "x": 0.5, "omega": 1.0}})
    model = prepare(scene)
    eta, deta = model.eta0, model.deta0
    res = run(model, scene, 2 * math.pi, eta=eta, deta=deta, energy_audit=False)
    assert res.impacts.shape[0] > 50 and res.sticks.shape[0] >= 2
    smap = stroboscopic_map(scene, eta, deta, periods=1)
    assert smap.status == "ok", smap.reason
    fd, counts = naive_monodromy(model, scene, eta, deta, 1, 1e-8)
    expected = {(res.impacts.shape[0], res.sticks.shape[0])}
    assert counts == expected, f"perturbed runs {counts} != {expected}: the check is invalid"
    assert np.linalg.norm(smap.jacobian - fd) / np.linalg.norm(fd) <= 1e-6


def test_finite_time_lyapunov_through_sticking(orbit):
    """The finite-time exponent over k periods of the periodic orbit is ln |M^k v| / (k T),
    M the finite-difference monodromy, v the start vector lyapunov_from_periods uses."""
    name, scene, model, eta, deta, periods, rel, res = orbit
    act = model.active
    period = 2 * math.pi / scene.forcing.omega
    k = 6 * periods
    span = k * period
    long = run(model, scene, span, eta=eta, deta=deta, energy_audit=False,
               sample_times=np.arange(k + 1) * period)
    states = long.samples
    assert states.shape == (k + 1, 2 * act.size)
    lyap, status, reason = lyapunov_from_periods(model, scene, states, period, 0.0,
                                                 long.impacts, long.sticks)
    assert status == "ok", reason
    fd, _ = naive_monodromy(model, scene, eta, deta, periods, rel)
    v = np.full(2 * act.size, 1.0 / math.sqrt(2 * act.size))
    for _ in range(k // periods):
        v = fd @ v
    assert abs(lyap - math.log(np.linalg.norm(v)) / span) <= 1e-6 * abs(lyap)


@pytest.fixture(scope="module")
def plastic():
    scene = sticking_scene(0.0, 0.02)
    model, eta, deta = settled(scene)
    span = 2 * math.pi / scene.forcing.omega
    return scene, model, eta, deta, span, run(model, scene, span, eta=eta, deta=deta,
                                               energy_audit=False)


def test_a_stretch_that_ends_while_held_is_nan_with_its_reason(plastic):
    scene, model, eta, deta, span, res = plastic
    start, end = res.sticks[0, :2]
    tan = tangent(model, scene, eta, deta, 0.0, 0.5 * (start + end), res.impacts, res.sticks)
    assert tan.status == "unavailable" and "open at a section time" in tan.reason
    assert np.all(np.isnan(tan.jacobian))


def test_a_run_that_starts_on_the_stop_is_nan(plastic):
    """From a held state: the run begins with a contact at zero velocity (recorded as an
    impact at t0) and a held phase open at the start time."""
    scene, model, eta, deta, span, res = plastic
    start, end = res.sticks[0, :2]
    mid = 0.5 * (start + end)
    held = run(model, scene, mid, eta=eta, deta=deta, energy_audit=False)
    assert held.sticks.shape[0] == 1 and held.sticks[0, 1] == mid     # still held
    on = run(model, scene, mid + span, eta=held.eta, deta=held.deta, t_start=mid,
             energy_audit=False)
    assert on.sticks.shape[0] >= 1 and on.sticks[0, 0] == mid
    assert abs(on.sticks[0, 1] - end) < 1e-12       # the same held phase, resumed
    tan = tangent(model, scene, held.eta, held.deta, mid, mid + span, on.impacts, on.sticks)
    assert tan.status == "unavailable" and "open at a section time" in tan.reason
    assert np.all(np.isnan(tan.jacobian))


def test_sticking_rows_that_are_not_this_trajectorys_are_refused(plastic):
    """The pass replays the engine's decisions and checks the rows it is given: withheld
    sticking rows, a release moved off the zero of the force, a start that is not the
    impact's, each give NaN and say so."""
    scene, model, eta, deta, span, res = plastic
    withheld = tangent(model, scene, eta, deta, 0.0, span, res.impacts, None)
    assert withheld.status == "decision_mismatch"
    late = res.sticks.copy()
    late[0, 1] += 1e-3
    moved = tangent(model, scene, eta, deta, 0.0, span, res.impacts, late)
    assert moved.status == "release_mismatch"
    shifted = res.sticks.copy()
    shifted[0, 0] += 1e-6
    later = tangent(model, scene, eta, deta, 0.0, span, res.impacts, shifted)
    assert later.status == "unavailable" and "did not begin at the impact" in later.reason
    for tan in (withheld, moved, later):
        assert np.all(np.isnan(tan.jacobian))


def test_sweep_point_of_a_sticking_orbit_has_multipliers(plastic):
    """point_stability (through stability.tangent) gives the sticking orbit's multipliers:
    those of the finite-difference monodromy."""
    scene, model, eta, deta, span, res = plastic
    out = simulate_point(scene, 200, 4, 2, 1e-6, stability=True)
    assert out["orbit_period"] == 1 and out["stability_message"] == ""
    assert out["stable"] == 1 and out["lyapunov_method"] == 1
    fd, _ = naive_monodromy(model, scene, eta, deta, 1, 3e-7)
    expected = np.sort(np.abs(np.linalg.eigvals(fd)))[::-1]
    np.testing.assert_allclose(out["multiplier_abs"][:6], expected, rtol=0, atol=1e-6)


def test_periodic_orbit_refuses_a_sticking_guess(plastic):
    scene, model, eta, deta, span, res = plastic
    with pytest.raises(ValueError, match="sticks to the stop"):
        vi.periodic_orbit(scene, period=1, guess=(eta, deta))
