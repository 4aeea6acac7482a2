"""Tangent dynamics and stability: the exact Jacobian of the stroboscopic map against central
finite differences of the package's own map, the one-mode impact oscillator's period-1 orbits
and multipliers against their independent closed form (tests/naive_orbits.py), Lyapunov
exponents against the decay rate of a non-impacting orbit and on chaos, and the sweep's
``stability`` switch."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

import vibroimpact as vi
from vibroimpact.engine import prepare, run
from vibroimpact.engine.stability import stroboscopic_map, uncoupled_multipliers
from vibroimpact.scene import scene_from_dict, with_value
from vibroimpact.sweep import simulate_point, sweep_from_dict

from naive_orbits import ImpactOscillator

PI2 = math.pi**2


def forced_scene(law="impulse", modes=3, x_stop=0.45, x_force=0.3, ratio=1.3, **solver):
    obstacle = {"x": x_stop, "law": law, "restitution": 0.8}
    if law == "collocation":
        obstacle["points"] = [0.2, 0.7][: modes - 1]
    if law == "penalty":
        obstacle["stiffness"] = 1e6
    return scene_from_dict({"beam": {"modes": modes, "damping": 0.02}, "obstacle": obstacle,
                            "forcing": {"amplitude": 72.0, "x": x_force, "omega": ratio * PI2},
                            "solver": solver or {}})


def settled_state(scene, periods=100):
    model = prepare(scene)
    res = run(model, scene, periods * 2 * math.pi / scene.forcing.omega, energy_audit=False)
    assert res.status_name == "ok"
    return model, res.eta, res.deta


def finite_difference_jacobian(model, scene, eta, deta, periods, rel=1e-6):
    """Central differences of the engine's own p-period map over the simulated modes."""
    act = model.active
    n = act.size
    x0 = np.concatenate([eta[act], deta[act]])
    span = periods * 2 * math.pi / scene.forcing.omega
    jac = np.empty((2 * n, 2 * n))
    for k in range(2 * n):
        h = rel * max(1.0, abs(x0[k]))
        images = []
        for sign in (1.0, -1.0):
            x = x0.copy()
            x[k] += sign * h
            e, d = np.zeros(model.n_modes), np.zeros(model.n_modes)
            e[act], d[act] = x[:n], x[n:]
            res = run(model, scene, span, eta=e, deta=d, energy_audit=False)
            images.append(np.concatenate([res.eta[act], res.deta[act]]))
        jac[:, k] = (images[0] - images[1]) / (2 * h)
    return jac


@pytest.mark.parametrize("law", ["impulse", "collocation", "penalty"])
def test_monodromy_matches_finite_differences(law):
    """Off-centre stop and force, damping, every mode coupled: the exact Jacobian over two
    forcing periods (several impacts, none slow) agrees with central differences."""
    scene = forced_scene(law)
    model, eta, deta = settled_state(scene)
    smap = stroboscopic_map(scene, eta, deta, periods=2)
    assert smap.status == "ok", smap.reason
    assert smap.impact_times.size >= 2 and smap.min_impact_velocity > 5.0
    assert model.active.size == 3
    fd = finite_difference_jacobian(model, scene, eta, deta, 2)
    assert np.linalg.norm(smap.jacobian - fd) / np.linalg.norm(fd) <= 1e-6


def one_mode(ratio, amplitude=72.0):
    """The one-mode beam (x_i = x_f = 0.5: phi = sqrt 2, U = 2, so eta' -> -R eta') and its
    naive twin."""
    scene = scene_from_dict({"beam": {"modes": 1, "damping": 0.02},
                             "obstacle": {"x": 0.5, "restitution": 0.8},
                             "forcing": {"amplitude": amplitude, "x": 0.5, "omega": ratio * PI2}})
    phi = math.sqrt(2.0)
    return scene, ImpactOscillator(PI2, 0.02, phi * amplitude, ratio * PI2, 0.8, 1.0 / phi)


def sorted_mu(mu):
    mu = np.asarray(mu)
    return mu[np.lexsort((mu.imag, mu.real))]


@pytest.mark.parametrize("ratio, count", [(1.2, 1), (1.8, 2)])
def test_one_mode_period_one_orbits_match_the_closed_form(ratio, count):
    """Each period-1 one-impact orbit of the naive oscillator is a fixed point of the engine's
    map (1e-10) and its multipliers are those of the 2x2 saltation product (1e-10): the stable
    orbit and, at 1.8 omega_1, the unstable one beside it."""
    scene, osc = one_mode(ratio)
    orbits = osc.orbits()
    assert len(orbits) == count
    unstable = 0
    for tau, u in orbits:
        x0 = osc.phase_zero_state(tau, u)
        smap = stroboscopic_map(scene, x0[:1], x0[1:], periods=1)
        assert smap.status == "ok", smap.reason
        assert smap.impact_times.size == 1
        assert abs(smap.impact_times[0] - tau) <= 1e-10 * osc.T
        assert abs(smap.impact_velocities[0] - math.sqrt(2.0) * u) <= 1e-10 * u
        image = np.array([smap.eta[0], smap.deta[0]])
        assert np.max(np.abs(image - x0)) <= 1e-10 * np.max(np.abs(x0))
        expected = osc.multipliers(tau, u)
        assert np.max(np.abs(sorted_mu(smap.multipliers) - sorted_mu(expected))) <= 1e-10
        unstable += int(np.max(np.abs(expected)) > 1.0)
    assert unstable == count - 1


def test_one_mode_fold_where_the_orbits_meet():
    """Towards the fold (located on the naive side by bisection on the number of orbits) the
    stable and unstable one-impact orbits approach each other and the engine's multipliers of
    both approach +1 from either side, as the closed form says (1e-8: near a fold the naive
    roots themselves are only that accurate)."""
    lo, hi = 1.8, 1.9
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if len(one_mode(mid)[1].orbits(1000)) == 2 else (lo, mid)
    top = []
    for ratio in (lo - 2e-3, lo - 2e-4):
        scene, osc = one_mode(ratio)
        orbits = osc.orbits()
        assert len(orbits) == 2
        pair = []
        for tau, u in orbits:
            x0 = osc.phase_zero_state(tau, u)
            smap = stroboscopic_map(scene, x0[:1], x0[1:])
            assert smap.status == "ok", smap.reason
            expected = osc.multipliers(tau, u)
            assert np.max(np.abs(sorted_mu(smap.multipliers) - sorted_mu(expected))) <= 1e-8
            real = smap.multipliers[np.abs(smap.multipliers.imag) < 1e-12].real
            pair.append(real[np.argmin(np.abs(real - 1.0))])
        top.append(sorted(pair))
    (s1, u1), (s2, u2) = top
    assert s1 < s2 < 1.0 < u2 < u1
    assert u2 - s2 < 0.5 * (u1 - s1)


def test_non_impacting_orbit_decays_at_the_first_modes_rate():
    """Above 1.7 omega_1 the default scene's orbit does not touch the stop: its multipliers are
    e^{(-zeta omega_j +- i omega_d,j) T} and lyapunov_max = -zeta omega_1."""
    scene = with_value(forced_scene("impulse", modes=4, x_stop=0.5, x_force=0.5), "forcing.omega",
                       1.8 * PI2)
    out = simulate_point(scene, 300, 8, 4, 1e-6, stability=True)
    assert out["orbit_period"] == 1 and out["orbit_impacts"] == 0
    assert out["lyapunov_method"] == 1 and out["stable"] == 1
    assert abs(out["lyapunov_max"] + 0.02 * PI2) <= 1e-9
    period = 2 * math.pi / scene.forcing.omega
    expected = np.exp(-0.02 * PI2 * np.array([1, 1, 9, 9]) * period)
    assert np.allclose(out["multiplier_abs"][:4], expected, rtol=1e-9, atol=0)
    assert np.all(np.isnan(out["multiplier_abs"][4:]))


def test_lyapunov_positive_in_the_chaotic_band_negative_on_orbits():
    """The default sweep's band near 1.45 omega_1 has no period and a positive exponent; the
    impacting period-1 orbit at 1.6 omega_1 a negative one equal to ln|mu_max| / T."""
    base = forced_scene("impulse", modes=4, x_stop=0.5, x_force=0.5)
    chaos = simulate_point(with_value(base, "forcing.omega", 1.45 * PI2), 300, 64, 32, 1e-6,
                           stability=True)
    assert chaos["orbit_period"] == 0 and chaos["lyapunov_method"] == 2
    assert chaos["lyapunov_max"] > 0.3
    assert np.all(np.isnan(chaos["multiplier_abs"])) and chaos["stable"] == -1
    orbit = simulate_point(with_value(base, "forcing.omega", 1.6 * PI2), 300, 64, 32, 1e-6,
                           stability=True)
    assert orbit["orbit_period"] == 1 and orbit["orbit_impacts"] >= 1
    assert orbit["stable"] == 1 and orbit["lyapunov_max"] < 0.0
    period = 2 * math.pi / (1.6 * PI2)
    assert orbit["lyapunov_max"] == pytest.approx(math.log(orbit["max_multiplier"]) / period,
                                                  rel=1e-12)


def test_uncoupled_multipliers_of_the_dropped_modes():
    """x_i = x_f = 0.5: modes 2 and 4 are dropped; their multipliers are the free damped
    oscillators' e^{(-zeta omega +- i omega_d) p T} (p = 2 here), in mode order."""
    scene = forced_scene("impulse", modes=4, x_stop=0.5, x_force=0.5)
    model = prepare(scene)
    assert model.dropped == [2, 4]
    mu = uncoupled_multipliers(scene, model, 2)
    span = 2 * 2 * math.pi / scene.forcing.omega
    expected = []
    for j in (2, 4):
        w = (j * math.pi) ** 2
        for sign in (1, -1):
            expected.append(math.exp(-0.02 * w * span)
                            * complex(math.cos(sign * w * math.sqrt(1 - 0.0004) * span),
                                      math.sin(sign * w * math.sqrt(1 - 0.0004) * span)))
    assert np.allclose(mu, expected, rtol=1e-12, atol=1e-15)


def test_unavailable_jacobian_is_nan_with_a_reason():
    """dopri5 has no exact tangent: NaN and a reason, never a number."""
    scene = forced_scene("impulse", method="dopri5")
    smap = stroboscopic_map(scene, None, None)
    assert smap.status == "unavailable" and "exact" in smap.reason
    assert np.all(np.isnan(smap.jacobian)) and np.all(np.isnan(smap.multipliers.real))


def test_bad_periods_are_refused_in_one_line():
    scene = forced_scene()
    with pytest.raises(ValueError, match=r"^periods = 0: must be a whole number >= 1$"):
        stroboscopic_map(scene, periods=0)
    with pytest.raises(ValueError, match=r"^eta = array of shape \(2,\): must have one value "
                                         r"per scene mode \(3\)$"):
        stroboscopic_map(scene, np.zeros(2), np.zeros(3))


SWEEP = """\
[beam]
modes = 4
damping = 0.02
[obstacle]
restitution = 0.8
[forcing]
amplitude = 72.0
omega = 9.869604401089358
[sweep]
parameter = "beam.modes"
values = [1, 3]
transient_periods = 150
record_periods = 8
max_period = 4
"""


def sweep(text):
    return vi.sweep.run_sweep(sweep_from_dict(tomllib.loads(text), text=text, source="t.toml"))


def test_sweep_stability_switch_and_padding():
    """On by default: multipliers padded to 2 x the largest beam.modes, NaN beyond each
    point's simulated modes; ``stability = false`` leaves the variables out."""
    ds = sweep(SWEEP)
    assert ds.sizes["multiplier"] == 6 and ds.attrs["stability"] == 1
    for modes, active in ((1, 1), (3, 2)):
        point = ds.sel(modes=modes)
        if int(point.orbit_period) > 0:
            assert np.all(np.isfinite(point.multiplier_abs[: 2 * active]))
            assert float(point.max_multiplier) == float(point.multiplier_abs[0])
        assert np.all(np.isnan(point.multiplier_abs[2 * active:]))
    off = sweep(SWEEP.replace("max_period = 4", "max_period = 4\nstability = false"))
    assert "multiplier_abs" not in off and "lyapunov_max" not in off
    assert off.attrs["stability"] == 0


def test_sweep_stability_must_be_a_switch():
    with pytest.raises(ValueError, match=r"^sweep\.stability = 'yes': must be true or false$"):
        sweep_from_dict(tomllib.loads(SWEEP + 'stability = "yes"\n'), source="t.toml")


# --------------------------------------------------------------------------- shooting


def growth_rate(scene, orbit, periods):
    """The per-period growth of a 1e-9 perturbation along the leading eigenvector, measured
    by the engine's own simulation: (|x_k - x*_k| / 1e-9)^(1/k), x*_k the engine's run from the
    orbit's state itself (which is a fixed point of the engine's map only to ~1e-12: that
    drift must not count as growth)."""
    mu, vectors = np.linalg.eig(orbit.jacobian)
    lead = vectors[:, np.argmax(np.abs(mu))]
    assert np.max(np.abs(lead.imag)) < 1e-12          # a real leading multiplier here
    n = orbit.modes.size
    v = lead.real / np.linalg.norm(lead.real)
    eta, deta = orbit.eta.copy(), orbit.deta.copy()
    eta[orbit.modes] += 1e-9 * v[:n]
    deta[orbit.modes] += 1e-9 * v[n:]
    model = prepare(scene)
    span = periods * orbit.period * 2 * math.pi / scene.forcing.omega
    ends = [run(model, scene, span, eta=e, deta=d, energy_audit=False)
            for e, d in ((orbit.eta, orbit.deta), (eta, deta))]
    x_star, x_end = (np.concatenate([r.eta[orbit.modes], r.deta[orbit.modes]]) for r in ends)
    return (np.linalg.norm(x_end - x_star) / 1e-9) ** (1.0 / periods)


def test_shooting_finds_the_unstable_one_mode_orbit_and_simulation_confirms_it():
    """From a guess 1e-3 off, shooting converges to the naive unstable orbit (1e-10), its
    multipliers are the closed form's and a 1e-9 perturbation grows at |mu_max| per period."""
    scene, osc = one_mode(1.8)
    (tau_s, u_s), (tau_u, u_u) = sorted(osc.orbits(), key=lambda o: o[1], reverse=True)
    for tau, u, stable in ((tau_s, u_s, True), (tau_u, u_u, False)):
        x0 = osc.phase_zero_state(tau, u)
        guess = x0 * (1.0 + 1e-3 * np.array([1.0, -1.0]))
        orbit = vi.periodic_orbit(scene, period=1, guess=(guess[:1], guess[1:]))
        assert orbit.converged and orbit.stable is stable
        assert np.max(np.abs(np.array([orbit.eta[0], orbit.deta[0]]) - x0)) <= 1e-10 * np.max(
            np.abs(x0))
        assert np.max(np.abs(orbit.impact_times - tau)) <= 1e-10
        assert orbit.impact_velocities[0] == pytest.approx(math.sqrt(2.0) * u, rel=1e-10)
        expected = osc.multipliers(tau, u)
        assert np.max(np.abs(sorted_mu(orbit.multipliers) - sorted_mu(expected))) <= 1e-10
        assert orbit.min_clearance > 0.0
    top = float(np.max(np.abs(expected)))
    assert top > 1.5
    assert growth_rate(scene, orbit, 10) == pytest.approx(top, rel=1e-4)


def test_shooting_finds_the_unstable_period_one_orbit_inside_a_period_two_window():
    """At 0.6 omega_1 the default scene (4 modes) settles on a period-2 orbit; the period-1
    orbit it doubled from is still there, unstable through mu < -1.  Shooting from the
    period-2 orbit finds it, and the engine confirms the growth rate of a perturbation."""
    scene = with_value(forced_scene("impulse", modes=4, x_stop=0.5, x_force=0.5), "forcing.omega",
                       0.6 * PI2)
    two = vi.periodic_orbit(scene, period=2)
    assert two.converged and two.stable
    one = vi.periodic_orbit(scene, period=1, guess=(two.eta, two.deta))
    assert one.converged and not one.stable
    mu = one.multipliers[0]
    assert abs(mu.imag) < 1e-12 and -1.2 < mu.real < -1.0
    assert one.min_clearance > 0.0 and one.min_impact_velocity > 1.0
    smap = stroboscopic_map(scene, one.eta, one.deta)          # a fixed point of the engine's map
    assert np.max(np.abs(smap.eta - one.eta)) <= 1e-9 * np.max(np.abs(one.eta))
    assert smap.impact_times.size == one.impact_times.size
    assert growth_rate(scene, one, 20) == pytest.approx(abs(mu), rel=1e-4)


def test_shooting_refuses_what_it_cannot_do():
    with pytest.raises(ValueError, match=r"^period = 0: must be a whole number >= 1"):
        vi.periodic_orbit(forced_scene(), period=0)
    with pytest.raises(ValueError, match=r"^obstacle\.law = 'penalty': periodic_orbit supports"):
        vi.periodic_orbit(forced_scene("penalty"))


def test_sweeps_compile_the_tangent_kernels_in_the_parent():
    """Workers must not each compile the tangent kernels on a cold start: ``warm_kernels``
    (run in the parent before the workers start) loads both, and only with stability on.
    A fresh process, so that nothing else has loaded them."""
    import subprocess
    import sys
    from pathlib import Path

    code = """
import sys
from vibroimpact.kernels import tangent as tg
from vibroimpact.sweep import sweep_from_dict
from vibroimpact.sweep.points import warm_kernels
omega = 1.6 * 9.869604401089358          # the default scene's 2-impact period-1 orbit
table = {"beam": {"modes": 4, "damping": 0.02}, "obstacle": {"restitution": 0.8},
         "forcing": {"amplitude": 72.0, "omega": omega},
         "sweep": {"parameter": "forcing.omega", "values": [omega, 1.01 * omega],
                   "stability": sys.argv[1] == "on"}}
spec = sweep_from_dict(table)
warm_kernels(spec)
print(len(tg.tangent_run.signatures), len(tg.tangent_periods.signatures))
if spec.stability:      # what a worker then runs needs no other specialisation
    from vibroimpact.sweep.bifurcation import point_scene
    from vibroimpact.sweep.points import simulate_point
    point = simulate_point(point_scene(spec, 0), 300, 8, 4, 1e-6, stability=True)
    assert point["orbit_period"] == 1 and point["orbit_impacts"] == 2, point
    assert point["lyapunov_method"] == 1, point
    print(len(tg.tangent_run.signatures), len(tg.tangent_periods.signatures))
"""
    src = str(Path(__file__).resolve().parents[1] / "src")
    for switch, want in (("on", "1 1 1 1"), ("off", "0 0")):
        out = subprocess.run([sys.executable, "-c", code, switch], capture_output=True, text=True,
                             env={**__import__("os").environ, "PYTHONPATH": src}, check=True)
        assert out.stdout.split() == want.split(), (switch, out.stdout, out.stderr)
