"""Checks of the naive reference (tests/naive.py) against closed forms.

The reference must be trustworthy before the fast engine is tested against it, so every
test here compares it with something known independently: textbook single-mode solutions,
the paper's free-vibration case (Vyasarayani et al. 2009, Eq. 29), exact energy identities
of the impact laws, and impact sequences of a single-mode beam worked out by hand.
This file does not import vibroimpact.
"""

import os
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import naive  # noqa: E402

PI2 = np.pi ** 2
CP1 = (0.2, 0.3, 0.7)
CP2 = (0.15, 0.4, 0.8)
CP3 = (0.1, 0.35, 0.9)


def single_mode_ivp(eta0, deta0, t, omega, zeta, b, Omega):
    """eta'' + 2 zeta omega eta' + omega^2 eta = b sin(Omega t) by solve_ivp, tight tolerances."""
    def rhs(tt, y):
        return [y[1], b * np.sin(Omega * tt) - 2 * zeta * omega * y[1] - omega ** 2 * y[0]]

    sol = solve_ivp(rhs, (0.0, float(t[-1])), [eta0, deta0], method="DOP853", t_eval=t,
                    rtol=1e-13, atol=1e-13, max_step=0.05 * 2 * np.pi / max(omega, Omega))
    assert sol.success
    return sol.y[0], sol.y[1]


def paper_initial_state(N):
    """w(x,0) = -1.01 sin(pi x), w_t(x,0) = 0 (Eq. 29)."""
    return naive.sine_series_to_modal([-1.01], N), np.zeros(N)


# --------------------------------------------------------------------------- modal basics

def test_modes_and_shapes():
    np.testing.assert_allclose(naive.modes(4), [PI2, 4 * PI2, 9 * PI2, 16 * PI2], rtol=1e-15)
    np.testing.assert_allclose(naive.phi(0.5, 4), [np.sqrt(2), 0, -np.sqrt(2), 0], atol=1e-15)
    np.testing.assert_allclose(naive.phi(0.25, 2), [1.0, np.sqrt(2)], rtol=1e-15)
    # orthonormality, by quadrature: projecting phi_k gives the unit vector e_k
    for k in range(1, 5):
        e = naive.project(lambda x, k=k: naive.phi(x, k)[-1], 4)
        np.testing.assert_allclose(e, np.eye(4)[k - 1], atol=1e-13)


def test_sine_series_and_projection():
    eta = naive.sine_series_to_modal([-1.01], 4)
    np.testing.assert_allclose(eta, [-1.01 / np.sqrt(2), 0, 0, 0], rtol=1e-15)
    # terms beyond N are dropped, and quadrature agrees with the exact map
    a = [0.3, -0.2, 0.1, 0.05, 0.7]
    eta = naive.sine_series_to_modal(a, 3)
    np.testing.assert_allclose(eta, np.array(a[:3]) / np.sqrt(2), rtol=1e-15)
    proj = naive.project(lambda x: sum(ak * np.sin((k + 1) * np.pi * x)
                                       for k, ak in enumerate(a)), 3)
    np.testing.assert_allclose(proj, eta, atol=1e-13)
    # a non-sine shape: x(1 - x) = sum_{k odd} 8/(k pi)^3 sin(k pi x)
    proj = naive.project(lambda x: x * (1 - x), 6)
    k = np.arange(1, 7)
    exact = np.where(k % 2 == 1, 8.0 / (k * np.pi) ** 3, 0.0) / np.sqrt(2)
    np.testing.assert_allclose(proj, exact, atol=1e-14)


def test_energy():
    omega = naive.modes(2)
    E = naive.naive_energy([0.1, -0.2], [1.0, 2.0], omega)
    assert E == pytest.approx(0.5 * (1 + 4 + PI2 ** 2 * 0.01 + 16 * PI2 ** 2 * 0.04), rel=1e-15)


# ----------------------------------------------------------- single-mode closed forms

@pytest.mark.parametrize("zeta,Omega,b", [(0.0, 0.0, 0.0), (0.0, 3.0, 5.0), (0.02, 7.0, 40.0),
                                          (0.3, 15.0, 2.0), (0.0, 25.0, 100.0)])
def test_closed_form_flight_vs_solve_ivp(zeta, Omega, b):
    omega = PI2
    t = np.linspace(0.0, 4.0, 41)
    ref_e, ref_d = single_mode_ivp(0.3, -1.5, t, omega, zeta, b, Omega)
    e, d = naive.closed_form_flight(0.3, -1.5, t, omega, zeta, b, Omega)
    scale = np.max(np.abs(ref_e))
    np.testing.assert_allclose(e, ref_e, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(d, ref_d, rtol=0, atol=1e-10 * scale * omega)
    # initial state is honoured exactly
    e0, d0 = naive.closed_form_flight(0.3, -1.5, 0.0, omega, zeta, b, Omega)
    assert e0 == pytest.approx(0.3, abs=1e-14) and d0 == pytest.approx(-1.5, abs=1e-13)


@pytest.mark.parametrize("omega", [PI2, 9 * PI2])
def test_resonant_flight_vs_solve_ivp(omega):
    b = 72.0
    t = np.linspace(0.0, 3.0, 31)
    ref_e, ref_d = single_mode_ivp(-0.2, 0.7, t, omega, 0.0, b, omega)
    e, d = naive.resonant_flight(-0.2, 0.7, t, omega, b)
    scale = np.max(np.abs(ref_e))
    np.testing.assert_allclose(e, ref_e, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(d, ref_d, rtol=0, atol=1e-10 * scale * omega)
    # secular growth: amplitude of the forced part ~ b t / (2 omega)
    e_forced, _ = naive.resonant_flight(0.0, 0.0, np.array([2 * np.pi / omega * 50]), omega, b)
    assert abs(e_forced[0]) == pytest.approx(b * (2 * np.pi / omega * 50) / (2 * omega), rel=1e-12)


def test_closed_form_near_resonance_limit_and_conditioning():
    """Off-resonance formula tends to the resonant one, but is ill-conditioned very near it."""
    omega, b = PI2, 3.0
    t = np.linspace(0.0, 5.0, 11)
    er, _ = naive.resonant_flight(0.1, -0.2, t, omega, b)
    rel = []
    for d in (1e-2, 1e-4, 1e-6, 1e-12):
        e, _ = naive.closed_form_flight(0.1, -0.2, t, omega, 0.0, b, omega * (1 + d))
        rel.append(np.max(np.abs(e - er)) / np.max(np.abs(er)))
    assert rel[0] > rel[1] > rel[2]          # genuine convergence O(detuning)
    assert rel[2] < 1e-4
    assert rel[3] > 1e-6                     # cancellation: 1e-12 detuning is worse than 1e-6


# ---------------------------------------------------- naive_simulate without impacts

def test_simulate_forced_flight_matches_closed_form():
    """Multi-mode forced, damped flight (no impact reached) equals the per-mode closed form."""
    N, F, x_f, Omega, zeta = 3, 1.0, 0.3, 7.0, 0.02
    eta0 = np.array([0.01, -0.02, 0.003])
    deta0 = np.array([0.1, 0.0, -0.05])
    r = naive.naive_simulate(N, 0.5, F=F, x_f=x_f, Omega=Omega, zeta=zeta, eta0=eta0,
                             deta0=deta0, t_end=3.0)
    assert r["status"] == "ok" and len(r["impact_time"]) == 0
    assert r["max_penetration"] < -0.5
    omega, b = naive.modes(N), naive.phi(x_f, N) * F
    for j in range(N):
        e, d = naive.closed_form_flight(eta0[j], deta0[j], 3.0, omega[j], zeta, b[j], Omega)
        assert r["eta_final"][j] == pytest.approx(float(e), abs=1e-11)
        assert r["eta_dot_final"][j] == pytest.approx(float(d), abs=1e-11 * omega[j])


def test_simulate_resonant_flight_matches_closed_form():
    N, F, x_f = 2, 2.0, 0.5
    omega = naive.modes(N)
    r = naive.naive_simulate(N, 0.3, F=F, x_f=x_f, Omega=omega[0], t_end=2.0)
    assert r["status"] == "ok" and len(r["impact_time"]) == 0
    b = naive.phi(x_f, N) * F
    e, d = naive.resonant_flight(0.0, 0.0, 2.0, omega[0], b[0])
    assert r["eta_final"][0] == pytest.approx(float(e), abs=1e-12)
    assert r["eta_dot_final"][0] == pytest.approx(float(d), abs=1e-11)
    assert abs(r["eta_final"][1]) < 1e-14     # phi_2(0.5) = 0: mode 2 is not forced


# ----------------------------------------------------------------- the impact laws

def test_impact_map_identities():
    rng = np.random.default_rng(0)
    N, x_i = 5, 0.37
    p = naive.phi(x_i, N)
    U = p @ p
    omega = naive.modes(N)
    for R in (1.0, 0.8, 0.3, 0.0):
        dm = rng.normal(size=N)
        vm = p @ dm
        for law, pts in (("impulse", ()), ("collocation", (0.11, 0.25, 0.6, 0.83))):
            dp, P = naive.impact_map(dm, N, x_i, law=law, R=R, points=pts)
            assert p @ dp == pytest.approx(-R * vm, abs=1e-13)          # Eq. 12
            assert P == pytest.approx((p @ dp - vm) / U, abs=1e-13)
            if law == "impulse":
                np.testing.assert_allclose(dp - dm, P * p, atol=1e-14)   # Eq. 26
                dE = naive.naive_energy(0, dp, omega) - naive.naive_energy(0, dm, omega)
                assert dE == pytest.approx(-(1 - R * R) * vm * vm / (2 * U), abs=1e-13)
            else:
                for xc in pts:                                           # Eq. 14
                    assert naive.phi(xc, N) @ dp == pytest.approx(naive.phi(xc, N) @ dm,
                                                                  abs=1e-12)


# ------------------------------------------------------- the paper's free vibration

def test_paper_first_impact():
    N = 4
    eta0, deta0 = paper_initial_state(N)
    r = naive.naive_simulate(N, 0.5, R=1.0, eta0=eta0, deta0=deta0, t_end=0.35)
    # w(0.5, t) = -1.01 cos(pi^2 t) reaches 1 at pi^2 t = pi - arccos(1/1.01)
    t_star = (np.pi - np.arccos(1 / 1.01)) / PI2
    assert len(r["impact_time"]) == 1
    assert r["impact_time"][0] == pytest.approx(t_star, abs=1e-9)
    v_star = PI2 * np.sqrt(1.01 ** 2 - 1)
    assert r["velocity_before"][0] == pytest.approx(v_star, rel=1e-10)
    assert r["velocity_after"][0] == pytest.approx(-v_star, rel=1e-10)
    U = 4.0                                   # modes 1 and 3 at x = 0.5: 2 + 2
    assert r["impulse"][0] == pytest.approx(-2 * v_star / U, rel=1e-10)
    E0 = 0.5 * PI2 ** 2 * 1.01 ** 2 / 2
    assert r["energy_initial"] == pytest.approx(E0, rel=1e-15)
    assert r["energy_before"][0] == pytest.approx(E0, rel=1e-11)


def test_paper_energy_conserved_R1():
    N = 4
    eta0, deta0 = paper_initial_state(N)
    r = naive.naive_simulate(N, 0.5, R=1.0, eta0=eta0, deta0=deta0, t_end=12.5)
    assert r["status"] == "ok"
    n = len(r["impact_time"])
    assert n >= 20
    E0 = r["energy_initial"]
    assert np.max(np.abs(r["energy_before"][:20] / E0 - 1)) < 1e-8
    assert np.max(np.abs(r["energy_after"][:20] / E0 - 1)) < 1e-8
    assert abs(r["energy_final"] / E0 - 1) < 1e-8
    assert np.all(r["velocity_before"] > 0)
    np.testing.assert_allclose(r["velocity_after"], -r["velocity_before"], rtol=1e-12)
    assert np.all(np.diff(r["impact_time"]) > 0)
    assert r["max_penetration"] < 1e-12


def test_paper_energy_loss_R08():
    N, R = 4, 0.8
    eta0, deta0 = paper_initial_state(N)
    r = naive.naive_simulate(N, 0.5, R=R, eta0=eta0, deta0=deta0, t_end=8.0)
    assert r["status"] == "ok"
    assert len(r["impact_time"]) >= 10
    U = float(np.sum(naive.phi(0.5, N) ** 2))
    loss = r["energy_before"] - r["energy_after"]
    predicted = (1 - R * R) * r["velocity_before"] ** 2 / (2 * U)
    np.testing.assert_allclose(loss, predicted, rtol=1e-10)
    # flight between impacts is conservative (zeta = 0, F = 0)
    np.testing.assert_allclose(r["energy_before"][1:], r["energy_after"][:-1], rtol=1e-9)
    np.testing.assert_allclose(r["velocity_after"], -R * r["velocity_before"], rtol=1e-12)
    # energy balance of the whole run: E_final = E_initial - sum of impact losses
    assert r["energy_final"] == pytest.approx(r["energy_initial"] - np.sum(loss), rel=1e-9)
    assert np.sum(loss) > 0.01 * r["energy_initial"]


@pytest.mark.parametrize("points,expected_sign", [(CP1, 1), (CP2, 1), (CP3, 1)])
def test_collocation_changes_energy_impulse_does_not(points, expected_sign):
    """The paper's point (Fig. 7-8): collocation at R = 1 creates energy at impact."""
    N = 4
    eta0, deta0 = paper_initial_state(N)
    t_star = (np.pi - np.arccos(1 / 1.01)) / PI2
    ri = naive.naive_simulate(N, 0.5, law="impulse", R=1.0, eta0=eta0, deta0=deta0, t_end=0.35)
    rc = naive.naive_simulate(N, 0.5, law="collocation", points=points, R=1.0, eta0=eta0,
                              deta0=deta0, t_end=0.35)
    for r in (ri, rc):
        assert len(r["impact_time"]) == 1
        assert r["impact_time"][0] == pytest.approx(t_star, abs=1e-9)
    dEi = (ri["energy_after"][0] - ri["energy_before"][0]) / ri["energy_before"][0]
    dEc = (rc["energy_after"][0] - rc["energy_before"][0]) / rc["energy_before"][0]
    assert abs(dEi) < 1e-13
    assert expected_sign * dEc > 0.01          # CP1: +4.7 %, CP2: +3.6 %, CP3: +1.7 %
    # both laws give v+ = -R v- at x_i; they differ elsewhere
    assert rc["velocity_after"][0] == pytest.approx(-rc["velocity_before"][0], rel=1e-12)
    assert rc["impulse"][0] == pytest.approx(ri["impulse"][0], rel=1e-12)


def test_collocation_cp1_first_impact_value():
    """CP1 first impact by hand: only mode 1 moves before it, so eta'+ = M e_1 eta'_1-."""
    N = 4
    Phi = np.array([naive.phi(x, N) for x in CP1] + [naive.phi(0.5, N)])
    M = np.linalg.inv(Phi) @ np.diag([1, 1, 1, -1.0]) @ Phi
    ratio = np.sum(M[:, 0] ** 2)               # kinetic energy ratio after/before
    t_star = (np.pi - np.arccos(1 / 1.01)) / PI2
    E0 = 0.5 * PI2 ** 2 * 1.01 ** 2 / 2
    KE = 0.5 * (1.01 / np.sqrt(2) * PI2 * np.sin(PI2 * t_star)) ** 2
    expected = KE * (ratio - 1) / E0
    eta0, deta0 = paper_initial_state(N)
    rc = naive.naive_simulate(N, 0.5, law="collocation", points=CP1, R=1.0, eta0=eta0,
                              deta0=deta0, t_end=0.35)
    dEc = (rc["energy_after"][0] - rc["energy_before"][0]) / rc["energy_before"][0]
    assert dEc == pytest.approx(expected, rel=1e-9)
    assert dEc == pytest.approx(0.0472895, rel=1e-5)


# ------------------------------------------------ single-mode impact sequences by hand

def single_mode_sequence(R, n):
    """N = 1, x_i = 0.5, w(x,0) = -1.01 sin(pi x): impact times and v- in closed form.

    In w(0.5, t) units the motion is w'' + omega^2 w = 0 (omega = pi^2).  Leaving the stop
    (w = 1) with velocity -s omega, the next arrival at w = 1 is after
    2 (pi - arctan s) / omega with the mirrored velocity +s omega; so v-_{k+1} = R v-_k.
    """
    w = PI2
    T = [(np.pi - np.arccos(1 / 1.01)) / w]
    V = [w * np.sqrt(1.01 ** 2 - 1)]
    for _ in range(n - 1):
        T.append(T[-1] + 2 * (np.pi - np.arctan(R * V[-1] / w)) / w)
        V.append(R * V[-1])
    return np.array(T), np.array(V)


@pytest.mark.parametrize("law", ["impulse", "collocation"])
@pytest.mark.parametrize("R", [1.0, 0.8])
def test_single_mode_impact_sequence(law, R):
    eta0, deta0 = paper_initial_state(1)
    r = naive.naive_simulate(1, 0.5, law=law, R=R, eta0=eta0, deta0=deta0, t_end=6.0)
    T, V = single_mode_sequence(R, len(r["impact_time"]))
    assert r["status"] == "ok"
    assert len(r["impact_time"]) >= 9
    # observed at rtol = atol = 1e-12: time error grows like ~1e-12 k^2 (about 1e-10 at the
    # 10th impact for R = 1), velocity error ~1.5e-9 relative (near-grazing impacts at R < 1)
    np.testing.assert_allclose(r["impact_time"], T, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r["velocity_before"], V, rtol=1e-8)
    assert abs(r["impact_time"][0] - T[0]) < 1e-12
    if R < 1:
        # later impacts are grazing (penetration of ~1e-4 lasting less than one step):
        # they must have been caught by the maximum-of-g check, not lost
        assert r["grazing_caught"] >= 1
    # no impact skipped: the next predicted impact lies beyond t_end
    T_next, _ = single_mode_sequence(R, len(r["impact_time"]) + 1)
    assert T_next[-1] > 6.0


def test_forced_resonant_impacts_converge_with_tolerance():
    """Paper-like forced case (F = 72 at x_f = 0.5, Omega = omega_1, R = 0.8, N = 4).

    No closed form, so check self-convergence: rtol = atol = 1e-12 against 1e-13.  Only the
    first impacts are compared: this response amplifies perturbations by ~10x per impact
    after t ~ 3, so any two accurate solvers separate later on.
    """
    kw = dict(N=4, x_i=0.5, R=0.8, F=72.0, x_f=0.5, Omega=PI2, t_end=3.0)
    a = naive.naive_simulate(**kw)
    b = naive.naive_simulate(**kw, rtol=1e-13, atol=1e-13)
    assert a["status"] == b["status"] == "ok"
    assert len(a["impact_time"]) == len(b["impact_time"]) >= 8
    np.testing.assert_allclose(a["impact_time"], b["impact_time"], rtol=0, atol=1e-11)
    np.testing.assert_allclose(a["velocity_before"], b["velocity_before"], rtol=1e-9)
    np.testing.assert_allclose(a["velocity_after"], -0.8 * a["velocity_before"], rtol=1e-12)
    assert a["max_penetration"] < 1e-11


# --------------------------------------------------------------------------- chatter

def test_chatter_terminates():
    """A beam pushed into the stop by a slow force with R = 0.5 chatters (Zeno)."""
    r = naive.naive_simulate(1, 0.5, R=0.5, F=500.0, Omega=1.0, t_end=2.0)
    assert r["status"] == "chatter"
    v = r["velocity_before"]
    assert len(v) >= 10
    # velocities decay geometrically with ratio ~R (force ~ constant over the tiny flights)
    np.testing.assert_allclose(v[-5:] / v[-6:-1], 0.5, rtol=5e-3)
    # impacts accumulate: flight durations shrink geometrically too
    dt = np.diff(r["impact_time"])
    np.testing.assert_allclose(dt[-4:] / dt[-5:-1], 0.5, rtol=5e-3)
    # it stopped because the impacts became unresolvable, long before max_impacts
    assert v[-1] < 1e-4 and len(v) < 100
    assert r["t_final"] < 0.4
    assert r["max_penetration"] < 1e-12


def test_max_impacts_stops_run():
    eta0, deta0 = paper_initial_state(4)
    r = naive.naive_simulate(4, 0.5, R=1.0, eta0=eta0, deta0=deta0, t_end=10.0, max_impacts=3)
    assert r["status"] == "chatter"
    assert len(r["impact_time"]) == 3
