"""The certified flight step with many modes (kernels/events.py): every step it returns keeps
the gap below the allowance, checked on the textbook closed form of tests/naive.py sampled
densely over the step; the cubic bound's step against the crossing of its polynomial found
by numpy; and the step it gains where the fast modes throttle the Taylor bound."""

import math
from decimal import Decimal

import numpy as np
import pytest
from scipy.optimize import brentq

from vibroimpact.kernels.events import certified_step, cubic_step, quadratic_step
from vibroimpact.kernels.flight import Modes, flight_model
from vibroimpact.modal import frequencies, mode_shapes

import naive

OMEGA_F = 1.63 * math.pi**2


def _first_crossing(g0, g1, g2, m3, allowance, horizon):
    """Smallest u in (0, horizon] where the convex cubic bound reaches the allowance (numpy)."""
    c2 = max(g2, 0.0)
    roots = np.roots([m3 / 6.0, c2 / 2.0, g1, g0 - allowance])
    real = [r.real for r in roots if abs(r.imag) <= 1e-9 * abs(r) and r.real > 0.0]
    return min(real + [horizon])


def test_cubic_step_is_proved_and_close_to_the_crossing():
    rng = np.random.default_rng(7)
    for _ in range(400):
        g0 = -10.0 ** rng.uniform(-12, -1)
        g1 = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-4, 1)
        g2 = rng.normal() * 10.0 ** rng.uniform(0, 6)
        m3 = 10.0 ** rng.uniform(2, 12)
        horizon = 10.0 ** rng.uniform(-6, -1)
        s = cubic_step(g0, g1, g2, m3, 1e-12, horizon)
        u = np.linspace(0.0, s, 2001)
        bound = g0 + g1 * u + max(g2, 0.0) * u**2 / 2 + m3 * u**3 / 6
        assert 0.0 < s <= horizon
        assert bound.max() <= 1e-12 + 1e-15 * (abs(g0) + abs(g1) * s), (g0, g1, g2, m3, horizon)
        assert s >= 0.999 * _first_crossing(g0, g1, g2, m3, 1e-12, horizon)


def test_cubic_step_without_third_derivative_is_the_quadratic_step():
    assert cubic_step(-1e-3, 0.5, 30.0, 0.0, 1e-12, 1.0) == quadratic_step(-1e-3, 0.5, 30.0,
                                                                             1e-12, 1.0)


def _many_modes(n, zeta, forced=True):
    omega = frequencies(n)[::2]                      # the odd modes: those x = 0.5 excites
    phi = mode_shapes(0.5, n)[::2]
    b = mode_shapes(0.5, n)[::2] * 72.0 if forced else np.zeros(omega.size)
    modes = Modes(omega=omega, decay=zeta * omega, omega_d=omega * math.sqrt(1 - zeta**2), b=b,
                  forcing_omega=OMEGA_F, forced=forced)
    return modes, flight_model(modes), phi


def _after_impulse(rng, omega, phi, gap, rate):
    """A state like one just after impacts: every mode with a share of an impulse in its
    velocity and a small displacement, shifted along phi to the given gap and gap rate."""
    deta = phi * rng.normal(0.0, 0.3, omega.size) / omega.size**0.5
    eta = rng.normal(0.0, 1.0, omega.size) / omega**1.5
    u = phi @ phi
    eta += phi * (gap + 1.0 - phi @ eta) / u
    deta += phi * (rate - phi @ deta) / u
    return eta, deta


@pytest.mark.parametrize("n, zeta, forced", [(64, 0.0, True), (200, 0.0, True),
                                             (64, 0.02, True), (128, 0.0, False)])
def test_certified_step_keeps_the_gap_below_the_allowance(n, zeta, forced):
    """Dense samples of the textbook closed form (independent of the kernels' propagator)
    over each certified step: no sample above the allowance."""
    rng = np.random.default_rng(n)
    modes, flight, phi = _many_modes(n, zeta, forced)
    allowance = 1e-10
    for trial in range(60):
        t0 = rng.uniform(0.0, 3.0)
        gap = -10.0 ** rng.uniform(-9, -5)
        rate = 10.0 ** rng.uniform(-2, 1) * (1.0 if trial % 4 else -1.0)   # mostly approaching
        eta, deta = _after_impulse(rng, modes.omega, phi, gap, rate)
        horizon = 10.0 ** rng.uniform(-4, -1)
        s = certified_step(t0, gap, rate, eta, deta, phi, flight, allowance, horizon, 1e-2, False)
        assert 0.0 < s <= horizon
        u = np.linspace(0.0, s, 1501)
        g = _gap_at(eta, deta, t0, u, modes, zeta, phi)
        assert g.max() <= allowance + 1e-13, (trial, g.max(), s)


def _mode_at(eta0, deta0, t0, u, omega, zeta, b):
    """eta(t0 + u) of eta'' + 2 zeta omega eta' + omega^2 eta = b sin(Omega t) from
    (eta0, deta0) at t0: the textbook particular solution plus naive.closed_form_flight's
    free response to the rest (no mode of these scenes is near resonance)."""
    c, s = math.cos(OMEGA_F * t0), math.sin(OMEGA_F * t0)
    a = omega**2 - OMEGA_F**2
    cc = 2.0 * zeta * omega * OMEGA_F
    den = a * a + cc * cc
    pa, pb = b * a / den, -b * cc / den             # particular: pa sin(W t) + pb cos(W t)
    part0 = pa * s + pb * c                         # its value and rate at t0
    dpart0 = OMEGA_F * (pa * c - pb * s)
    part = pa * np.sin(OMEGA_F * (t0 + u)) + pb * np.cos(OMEGA_F * (t0 + u))
    hom, _ = naive.closed_form_flight(eta0 - part0, deta0 - dpart0, u, omega, zeta, 0.0, 1.0)
    return hom + part


def _gap_at(eta, deta, t0, u, modes, zeta, phi):
    """g(t0 + u) of the textbook closed form, mode by mode (``_mode_at``)."""
    g = -1.0 * np.ones_like(u)
    for j in range(modes.omega.size):
        g += phi[j] * _mode_at(eta[j], deta[j], t0, u, modes.omega[j], zeta, modes.b[j])
    return g


def test_cubic_bound_lengthens_the_steps_of_a_micro_impact():
    """200 modes just after an impulse: the Taylor bound's step (M2 of every mode) is several
    times shorter than the certified step."""
    rng = np.random.default_rng(3)
    modes, flight, phi = _many_modes(200, 0.0)
    eta, deta = _after_impulse(rng, modes.omega, phi, -1e-9, 0.15)
    horizon = 1e-6
    amp = np.sqrt(deta**2 + modes.omega**2 * eta**2) + np.abs(modes.b) * horizon
    m2 = np.sum(np.abs(phi) * (np.abs(modes.b) + (modes.omega + 2 * modes.decay) * amp))
    taylor = quadratic_step(-1e-9, 0.15, m2, 1e-12, horizon)
    s = certified_step(0.3, -1e-9, 0.15, eta, deta, phi, flight, 1e-12, horizon, 1e-2, False)
    assert s >= 3.0 * taylor


def _push_modes(n, zeta):
    """The odd modes of n pushed at x = 0.5 harder than the beam's spring holds it."""
    omega = frequencies(n)[::2]
    phi = mode_shapes(0.5, n)[::2]
    modes = Modes(omega=omega, decay=zeta * omega, omega_d=omega * math.sqrt(1 - zeta**2),
                  b=phi * 2e4, forcing_omega=OMEGA_F, forced=True)
    return modes, flight_model(modes), phi


def _bounce_start(rng, omega, phi, log_rates=(-6, -1)):
    """(t0, eta, deta) on the stop just after an impact, the push near its top: bounces of
    every size (departure rates 10^U(log_rates), the other modes' velocities scaled down by
    up to 1e4)."""
    t0 = (0.5 * math.pi + rng.uniform(-0.3, 0.3)) / OMEGA_F
    rate = -10.0 ** rng.uniform(*log_rates)
    eta, deta = _after_impulse(rng, omega, phi, 0.0, rate)
    deta *= 10.0 ** rng.uniform(-4, 0)
    deta += phi * (rate - phi @ deta) / (phi @ phi)
    return t0, eta, deta


@pytest.mark.parametrize("n, zeta", [(4, 0.0), (4, 0.02), (8, 0.0)])
def test_bounce_step_is_convex_with_one_return(n, zeta):
    """Just after an impact (on the stop, moving away, a strong push driving it back:
    g'' > 0), a bounce step that ``bounce_step`` certifies keeps g convex over it, so g stays
    below its chord (and the larger end value), and a step that ends inside the stop crosses
    it exactly once
    (dense samples of the textbook closed form, independent of the kernels' propagator)."""
    from vibroimpact.kernels.events import bounce_step, gap_curvature

    rng = np.random.default_rng(10 + n)
    modes, flight, phi = _push_modes(n, zeta)
    omega, b = modes.omega, modes.b
    proved = crossed = 0
    for trial in range(200):
        t0, eta, deta = _bounce_start(rng, omega, phi)
        g0, dg0 = phi @ eta - 1.0, phi @ deta
        s, ddg = bounce_step(t0, g0, dg0, eta, deta, phi, flight, 1.0)
        assert ddg == pytest.approx(gap_curvature(t0, eta, deta, flight, phi))
        if s == 0.0:
            continue
        proved += 1
        u = np.linspace(0.0, s, 2001)
        g = -1.0 * np.ones_like(u)
        for j in range(omega.size):
            g += phi[j] * _mode_at(eta[j], deta[j], t0, u, omega[j], zeta, b[j])
        scale = 1e-13 * (1.0 + np.sum(np.abs(phi * eta)))
        chord = g[0] + (g[-1] - g[0]) * u / s           # a convex g lies below its chord
        assert np.all(g <= chord + scale), trial
        if g[-1] > scale:
            crossed += 1
            first = np.argmax(g > scale)               # once inside the stop it stays in:
            assert np.all(g[first:] > -scale)           # one crossing, the return
    assert proved >= 20 and crossed >= 10, (proved, crossed)


@pytest.mark.parametrize("n, zeta", [(4, 0.0), (4, 0.02), (8, 0.0)])
def test_bounce_return_is_the_root_of_the_textbook_gap(n, zeta):
    """The return of a certified bounce step, from its quartic prediction
    (``flight_phase._bounce_prediction``, where the step then ends) and the tangent bracket
    there (``flight_phase._land_return``), mostly in one or two evaluations: where it is
    found, the time is the root of the textbook closed-form gap (in 50 digits undamped, brentq
    on float64 damped) to the resolution of float64 g, its state on the safe side; where the
    predicted point is inside the stop, the textbook gap there is too."""
    from vibroimpact.kernels import flight_phase as fp
    from vibroimpact.kernels.decisions import dot
    from vibroimpact.kernels.events import bounce_step
    from vibroimpact.kernels.flight import FlightBase, flight_state, forcing_phase

    rng = np.random.default_rng(30 + n)
    modes, flight, phi = _push_modes(n, zeta)
    found = few = past = tried = 0
    eb, db = np.empty(phi.size), np.empty(phi.size)
    for trial in range(200):
        t0, eta, deta = _bounce_start(rng, modes.omega, phi, (-6, 1))
        g0, dg0 = phi @ eta - 1.0, phi @ deta
        s, ddg = bounce_step(t0, g0, dg0, eta, deta, phi, flight, 1.0)
        if s == 0.0:
            continue
        scale = 1e-15 * (1.0 + np.sum(np.abs(phi * eta)))
        # bounces float64 resolves (higher than 1000 rounding units) should be located here;
        # shallower ones are left to the step's end, as every bounce was before
        tried += dg0 * dg0 / (2.0 * ddg) > 1e3 * scale
        s_r = fp._bounce_prediction(t0, g0, dg0, s, eta, deta, phi, flight)
        if s_r == 0.0:
            continue
        base = FlightBase(t0, forcing_phase(OMEGA_F, t0), eta, deta)
        t_b = t0 + s_r
        flight_state(t_b - t0, base.phase, eta, deta, flight, eb, db)
        g_b, dg_b = dot(phi, eb) - 1.0, dot(phi, db)
        if g_b > 0.0:
            past += 1
            assert _gap_at(eta, deta, t0, np.array([t_b - t0]), modes, zeta, phi)[0] > -scale
            continue
        t, outcome, its = fp._land_return(t_b, g_b, dg_b, t0 + s, base, flight, phi, 1e-15,
                                          eb, db)
        if outcome != fp.RETURN_FOUND:
            continue
        found += 1
        few += its <= 1                                  # with the step's end: two at most
        assert dot(phi, eb) - 1.0 <= 0.0            # never inside the stop (the kernels' g)
        u = np.linspace(0.0, s, 4001)
        g = _gap_at(eta, deta, t0, u, modes, zeta, phi)
        i = np.argmax((g > 0.0) & (u > u[np.argmin(g)]))          # the return, past the dip
        if zeta == 0.0:       # 30 digits: the float64 closed form loses |b / omega^2| eps
            root, rate = naive.naive_forced_root(eta, deta, modes.omega, phi, modes.b,
                                                 OMEGA_F, t0, u[np.argmin(g)], s, digits=30)
            error, allowed = abs(Decimal(t - t0) - root), 8.0 * scale / abs(rate)
        else:
            root = brentq(lambda v: _gap_at(eta, deta, t0, np.array([v]), modes, zeta, phi)[0],
                          u[i - 1], u[i], xtol=1e-300, rtol=4 * np.finfo(float).eps)
            reference = 1e-15 * np.sum(np.abs(phi * modes.b)) / modes.omega.min() ** 2
            error, allowed = abs((t - t0) - root), 8.0 * (scale + reference) / abs(phi @ db)
        assert error <= allowed + 2e-16 * (t0 + 1.0), (trial, float(error), allowed)
    assert tried >= 20 and found >= 0.7 * tried and few >= 0.5 * found, (tried, found, few, past)


def _gap_derivatives(t0, eta, deta, omega, zeta, b, phi):
    """(g'', g''') at t0 from the equation of motion, summed plainly."""
    a = zeta * omega
    acc = b * math.sin(OMEGA_F * t0) - 2 * a * deta - omega**2 * eta
    jerk = b * OMEGA_F * math.cos(OMEGA_F * t0) - 2 * a * acc - omega**2 * deta
    return phi @ acc, phi @ jerk


@pytest.mark.parametrize("n, zeta", [(4, 0.0), (16, 0.02), (64, 0.0)])
def test_departure_step_stays_off_the_stop(n, zeta):
    """Leaving the stop as after a release at zero force (g ~ 0, g' <= 0, g'' <= 0,
    g''' < 0): the quartic bound's step keeps the gap below the allowance (dense samples of
    the textbook closed form), and is far longer than the Taylor step at least somewhere."""
    rng = np.random.default_rng(20 + n)
    modes, flight, phi = _many_modes(n, zeta)
    allowance = 1e-12
    tried = longer = 0
    w2 = modes.omega**2
    v = phi * w2 - phi * (phi @ (phi * w2)) / (phi @ phi)    # moves g'', not the gap
    for trial in range(200):
        t0 = rng.uniform(0.0, 3.0)
        eta, deta = _after_impulse(rng, modes.omega, phi, -10.0 ** rng.uniform(-15, -10),
                                   -10.0 ** rng.uniform(-12, -6))
        # set g'' and g''' (both linear in shifts of eta and eta' along v) as just after a
        # release: g'' a little below zero, g''' below zero
        target = np.array([-10.0 ** rng.uniform(-9, -3), -10.0 ** rng.uniform(0, 4)])

        def derivatives(c):
            return np.array(_gap_derivatives(t0, eta + c[0] * v, deta + c[1] * v,
                                             modes.omega, zeta, modes.b, phi))
        base = derivatives(np.zeros(2))
        jac = np.column_stack([derivatives(np.eye(2)[k]) - base for k in range(2)])
        c = np.linalg.solve(jac, target - base)
        eta, deta = eta + c[0] * v, deta + c[1] * v
        gap, rate = phi @ eta - 1.0, phi @ deta
        g2, g3 = _gap_derivatives(t0, eta, deta, modes.omega, zeta, modes.b, phi)
        if not (rate <= 0.0 and gap < 0.0 and g2 <= 0.0 and g3 < 0.0):
            continue
        tried += 1
        horizon = 10.0 ** rng.uniform(-4, -1)
        s = certified_step(t0, gap, rate, eta, deta, phi, flight, allowance, horizon, 1e-2, False)
        assert 0.0 < s <= horizon
        u = np.linspace(0.0, s, 1501)
        g = _gap_at(eta, deta, t0, u, modes, zeta, phi)
        assert g.max() <= allowance + 1e-13 * (1.0 + np.sum(np.abs(phi * eta))), (trial, s)
        amp = np.sqrt(deta**2 + modes.omega**2 * eta**2) + np.abs(modes.b) * horizon
        m2 = np.sum(np.abs(phi) * (np.abs(modes.b) + (modes.omega + 2 * modes.decay) * amp))
        longer += s > 10.0 * quadratic_step(gap, rate, m2, allowance, horizon)
    assert tried >= 20 and longer >= tried // 4, (tried, longer)


def _approach_trials(n, zeta, seed, trials, log_rates, log_distances):
    """Approach steps from random states closing in on the stop: g' = 10^U(log_rates), the
    crossing 10^U(log_distances) of the fastest mode's 1 / omega away (at that rate).  Over
    every step the gap rises (dense samples of the textbook closed form: no fall, so at most
    one crossing), and where it crosses, the step ends at most 2.5 APPROACH_MAX_MISS of its
    length past the crossing (1e-4 plus twice the cubic prediction's estimated error past the
    predicted crossing is aimed for).  Returns (steps aimed, steps that crossed)."""
    from vibroimpact.kernels.events import APPROACH_MAX_MISS, approach_step

    rng = np.random.default_rng(seed)
    modes, flight, phi = _many_modes(n, zeta)
    aimed = crossed = 0
    for trial in range(trials):
        t0 = rng.uniform(0.0, 3.0)
        rate = 10.0 ** rng.uniform(*log_rates)
        gap = -rate * 10.0 ** rng.uniform(*log_distances) / modes.omega.max()
        eta, deta = _after_impulse(rng, modes.omega, phi, gap, rate)
        s = approach_step(t0, gap, rate, eta, deta, phi, flight, 1.0, 1e-15 * (t0 + 1.0))
        if s == 0.0:
            continue
        aimed += 1
        u = np.linspace(0.0, s, 4001)
        g = _gap_at(eta, deta, t0, u, modes, zeta, phi)
        scale = 1e-13 * (1.0 + np.sum(np.abs(phi * eta)))
        assert np.all(np.diff(g) >= -scale), trial
        if g[-1] > 0.0:
            crossed += 1
            first = np.argmax(g > 0.0)
            assert u[first] >= (1.0 - 2.5 * APPROACH_MAX_MISS) * s, (trial, u[first] / s)
    return aimed, crossed


@pytest.mark.parametrize("n, zeta", [(4, 0.0), (16, 0.02)])
def test_approach_step_rises_and_ends_just_past_the_crossing(n, zeta):
    """Closing in on the stop from within AIM_FIRST times the fastest mode's 1 / omega, where
    flight_step aims first (``_approach_trials``): most aimed steps end past the crossing."""
    from vibroimpact.kernels.flight_phase import AIM_FIRST

    aimed, crossed = _approach_trials(n, zeta, 40 + n, 300, (-1, 2), (-6, math.log10(AIM_FIRST)))
    assert aimed >= 60 and crossed >= 0.8 * aimed, (aimed, crossed)


@pytest.mark.parametrize("n, zeta", [(4, 0.0), (4, 0.02)])
def test_a_farther_approach_step_rises_and_mostly_ends_past_the_crossing(n, zeta):
    """The approach tried after a certified step, the crossing 0.25 to 3 of the fastest mode's
    1 / omega away, where the cubic prediction is a few per cent off (with more modes M3
    rarely certifies steps that long): aimed past the prediction by twice its estimated
    error, at least 80 % of the aimed steps end past the crossing (70 % when they aimed 1e-4
    past it)."""
    aimed, crossed = _approach_trials(n, zeta, 70 + n, 600, (0, 2),
                                      (math.log10(0.25), math.log10(3.0)))
    assert aimed >= 60 and crossed >= 0.8 * aimed, (aimed, crossed)
