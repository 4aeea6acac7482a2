"""The closed-form flight propagator against scipy DOP853, at and near resonance, and damped.

Test problems with known answers first, then the checks.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flight_call import flight_state_py

W1 = math.pi**2
B = 72.0 * math.sqrt(2.0)          # phi_1(0.5) * F for the paper's forcing


def dop853(eta0, deta0, t0, h, omega, zeta, b, forcing_omega):
    """One forced damped mode by scipy at rtol 1e-13 (the fair judge on a smooth interval)."""
    def rhs(t, y):
        return [y[1], b * math.sin(forcing_omega * t) - 2 * zeta * omega * y[1] - omega**2 * y[0]]
    sol = solve_ivp(rhs, (t0, t0 + h), [eta0, deta0], method="DOP853", rtol=1e-13, atol=1e-14)
    assert sol.success
    return sol.y[:, -1]


CASES = {
    "resonant": (W1, 0.0, W1),
    "near-resonant": (W1, 0.0, W1 * (1 + 1e-7)),
    "off-resonant": (W1, 0.0, 1.63 * W1),
    "damped": (4 * W1, 0.05, 3.0),
    "damped-resonant": (W1, 0.02, W1),
    "high-mode": (16 * W1, 0.0, 1.63 * W1),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_propagator_matches_dop853(name):
    omega, zeta, forcing_omega = CASES[name]
    for t0, h in [(0.0, 0.7), (0.3, 0.05), (2.1, 1.9)]:
        eta, deta = flight_state_py(h, t0, [0.2], [-1.0], [omega], zeta, [B], forcing_omega)
        ref = dop853(0.2, -1.0, t0, h, omega, zeta, B, forcing_omega)
        scale = max(1.0, abs(ref[0]))
        assert abs(eta[0] - ref[0]) < 1e-10 * scale
        assert abs(deta[0] - ref[1]) < 1e-10 * scale * omega


def test_resonant_closed_form():
    """eta'' + w^2 eta = b sin(w t) from rest: b/(2 w^2) (sin wt - w t cos wt)."""
    for t in [1e-6, 0.3, 5.0, 40.0]:
        eta, deta = flight_state_py(t, 0.0, [0.0], [0.0], [W1], 0.0, [B], W1)
        exact = B / (2 * W1**2) * (math.sin(W1 * t) - W1 * t * math.cos(W1 * t))
        dexact = B / 2 * t * math.sin(W1 * t)
        assert abs(eta[0] - exact) <= 1e-13 * max(1.0, abs(exact)) * max(1.0, W1 * t)
        assert abs(deta[0] - dexact) <= 1e-13 * max(1.0, abs(dexact)) * max(1.0, W1 * t)


@pytest.mark.parametrize("rel", [1e-12, -1e-12])
def test_near_resonance_agrees_with_resonance(rel):
    """No 1/(w^2 - Omega^2) cancellation: Omega = w (1 +- 1e-12) agrees with Omega = w to
    1e-9 over a few periods (the true difference there is below 1e-9)."""
    for t in [0.3, 1.0, 3.0]:
        eta_r, deta_r = flight_state_py(t, 0.1, [0.2], [-1.0], [W1], 0.0, [B], W1)
        eta, deta = flight_state_py(t, 0.1, [0.2], [-1.0], [W1], 0.0, [B], W1 * (1 + rel))
        assert abs(eta[0] - eta_r[0]) < 1e-9
        assert abs(deta[0] - deta_r[0]) < 1e-9 * W1


@pytest.mark.parametrize("t", [0.3, 3.0, 30.0])
def test_near_resonance_change_is_the_physical_one(t):
    """The change from Omega = w to w (1 + 1e-12) equals d(eta)/d(Omega) * dOmega (measured
    with a 1e6 times larger offset): a cancelling formula would be off by eps / 1e-12."""
    eta_r, deta_r = flight_state_py(t, 0.1, [0.2], [-1.0], [W1], 0.0, [B], W1)
    e_small, d_small = flight_state_py(t, 0.1, [0.2], [-1.0], [W1], 0.0, [B], W1 * (1 + 1e-12))
    e_big, d_big = flight_state_py(t, 0.1, [0.2], [-1.0], [W1], 0.0, [B], W1 * (1 + 1e-6))
    e_big2, d_big2 = flight_state_py(t, 0.1, [0.2], [-1.0], [W1], 0.0, [B], W1 * (1 - 1e-6))
    slope = (e_big[0] - e_big2[0]) / 2e-6            # central difference, per unit rel
    dslope = (d_big[0] - d_big2[0]) / 2e-6
    scale = max(1.0, abs(eta_r[0]))
    assert abs((e_small[0] - eta_r[0]) - slope * 1e-12) < 1e-12 * scale
    assert abs((d_small[0] - deta_r[0]) - dslope * 1e-12) < 1e-12 * scale * W1


@pytest.mark.parametrize("zeta", [1e-15, 1e-12, 1e-9])
def test_vanishing_damping_is_continuous(zeta):
    for forcing_omega in [W1, 1.63 * W1]:
        for t in [0.3, 3.0]:
            e0, d0 = flight_state_py(t, 0.0, [0.2], [-1.0], [W1], 0.0, [B], forcing_omega)
            e, d = flight_state_py(t, 0.0, [0.2], [-1.0], [W1], zeta, [B], forcing_omega)
            # the true change is O(zeta * w * t * |eta|): tiny for zeta <= 1e-9
            allowed = 1e-9 + 10 * zeta * W1 * t * max(1.0, abs(e0[0])) * (1 + W1 * t)
            assert abs(e[0] - e0[0]) < allowed
            assert abs(d[0] - d0[0]) < allowed * W1


def test_free_undamped_rotation_is_exact():
    """Without forcing the flight is a rotation: energy exact, amplitude/phase closed form."""
    omega = np.array([W1, 9 * W1, 25 * W1])
    eta0 = np.array([0.3, -0.01, 0.002])
    deta0 = np.array([1.0, 2.0, -3.0])
    t = 123.456
    eta, deta = flight_state_py(t, 0.0, eta0, deta0, omega, 0.0, np.zeros(3), 0.0)
    exact = eta0 * np.cos(omega * t) + deta0 / omega * np.sin(omega * t)
    np.testing.assert_allclose(eta, exact, rtol=0, atol=1e-12)
    e_before = 0.5 * np.sum(deta0**2 + (omega * eta0) ** 2)
    e_after = 0.5 * np.sum(deta**2 + (omega * eta) ** 2)
    assert abs(e_after - e_before) < 1e-13 * e_before


def test_long_horizon_keeps_forcing_phase():
    """Starting at t0 = 1e5 (a whole number of forcing periods) equals starting at 0:
    the phase comes from the absolute time, so only ~ eps * Omega * t0 is lost."""
    forcing_omega = 1.63 * W1
    period = 2 * math.pi / forcing_omega
    t0 = round(1e5 / period) * period
    for h in [0.05, 0.4]:
        e0, d0 = flight_state_py(h, 0.0, [0.2], [-1.0], [W1], 0.0, [B], forcing_omega)
        e1, d1 = flight_state_py(h, t0, [0.2], [-1.0], [W1], 0.0, [B], forcing_omega)
        phase_error = forcing_omega * t0 * 2.3e-16 * 4
        assert abs(e1[0] - e0[0]) < 1e-9
        assert abs(e1[0] - e0[0]) < B * h * h * phase_error + 1e-13
        assert abs(d1[0] - d0[0]) < 1e-9 * W1
