"""The penalty contact's stiff mode in closed form (kernels/stiff_contact.py): the mode it
picks, the root search on a damped sinusoid plus a line against a dense grid and brentq, the
soft remainder's bounds and rates against its sampled derivatives, the step's certificate on
a dense grid of the exact penetration, and whole runs against brute-force DOP853 with events
(tests/naive.py) across stiffness, modes, damping, grazing and chattering contacts."""

import cmath
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize_scalar

import naive
from naive import assert_contacts_match, naive_penalty
from vibroimpact import modal, simulate
from vibroimpact.engine import prepare, run
from vibroimpact.engine.closed_form import modal_tables
from vibroimpact.kernels.exact_state import Tolerances
from vibroimpact.kernels.stick import (stick_coordinates, stick_force, stick_model,
                                       stick_propagate, stick_soft_bounds, stick_soft_rates,
                                       stiff_forced)
from vibroimpact.kernels.stiff_contact import first_root, stiff_step
from vibroimpact.scene import scene_from_dict

PENETRATION_TOL = 1e-12


def penalty_scene(stiffness, modes=4, damping=0.0, forcing=None, displacement=None,
                  t_end=1.0):
    data = {"beam": {"modes": modes, "damping": damping},
            "obstacle": {"law": "penalty", "stiffness": stiffness},
            "solver": {"t_end": t_end, "penetration_tol": PENETRATION_TOL}}
    if forcing is not None:
        data["forcing"] = forcing
    if displacement is not None:
        data["initial"] = {"displacement": [displacement]}
    return scene_from_dict(data)


def contact_system(stiffness, modes, damping, amplitude=72.0):
    scene = penalty_scene(stiffness, modes, damping,
                          {"amplitude": amplitude, "x": 0.5, "omega": math.pi**2})
    model = prepare(scene)
    table, packed = modal_tables(model)
    return model, stick_model(packed, table.forcing_omega, table.forced)


def state_on_stop(model, velocity, seed):
    """A state of the kept modes exactly on the stop (g = 0) moving into it at ``velocity``."""
    rng = np.random.default_rng(seed)
    p = model.phi_impact
    u = p @ p
    eta = p / u + 0.1 * rng.normal(size=p.size)
    eta -= p * (p @ eta - 1.0) / u
    deta = rng.normal(size=p.size)
    deta += p * (velocity - p @ deta) / u
    return eta, deta


def penetration(system, t0, z0, times):
    """g at each time from z0 at t0, by the kernels' exact propagation."""
    z = np.empty_like(z0)
    out = np.empty((len(times), 2))
    for i, t in enumerate(times):
        stick_propagate(t - t0, t0, z0, system, z)
        out[i] = stick_force(t, z, system)
    return out


@pytest.mark.parametrize("stiffness, picked", [(1e2, False), (1e6, True), (1e12, True)])
def test_stiff_mode_is_the_spring_mode(stiffness, picked):
    """At K >= 1e6 the picked mode has the largest eigenvalue of D + K p p^T (numpy eigvalsh,
    accurate for the largest one); at K = 1e2 no mode stands out."""
    model, system = contact_system(stiffness, 9, 0.0)
    assert (system.stiff >= 0) == picked
    if picked:
        p = model.phi_impact[system.touching > 0]
        omega2 = model.omega[system.touching > 0] ** 2
        top = np.linalg.eigvalsh(np.diag(omega2) + stiffness * np.outer(p, p))[-1]
        assert system.d[system.stiff].imag == pytest.approx(math.sqrt(top), rel=1e-10)


def _reference_first_root(w, d, c0, c1, width):
    """The first root of F on [0, width] from a dense grid's first sign change and brentq."""
    def f(u):
        return (w * np.exp(d * u)).real + c0 + c1 * u
    grid = np.linspace(0.0, width, 400001)
    values = f(grid)
    below = np.flatnonzero(values <= 0.0)
    if below.size == 0:
        return None, f
    i = below[0]
    return brentq(f, grid[i - 1], grid[i], xtol=1e-300, rtol=1e-15), f


@pytest.mark.parametrize("seed", range(40))
def test_first_root_matches_a_dense_grid_and_brentq(seed):
    rng = np.random.default_rng(seed)
    omega = 1.0
    d = complex(-rng.choice([0.0, 0.01, 0.2]) * omega, omega)
    w = cmath.rect(1.0, rng.uniform(-math.pi, math.pi))
    c1 = rng.normal() * 0.05
    c0 = rng.uniform(-0.9, 1.2)
    if (w.real + c0) <= 0.0:
        c0 = -w.real + rng.uniform(1e-9, 0.5)
    width = rng.choice([0.3, 1.0, 2.0]) * 2.0 * math.pi
    slack = 1e-9
    u, found = first_root(w, d, c0, c1, width, slack, 1e-15)
    root, f = _reference_first_root(w, d, c0, c1, width)
    if root is None:
        assert not found and u == width
        return
    assert found
    assert -slack <= f(u) <= 0.0
    assert root - 1e-12 <= u <= root + slack / abs((w * d * np.exp(d * root)).real + c1) + 1e-12


def test_first_root_of_a_graze_just_below_zero_is_found():
    """F touches down to -1e-7 at its minimum only: a dense grid sees it, and so must the
    convex-piece test (the minimum of the monotone F')."""
    w, d = 1.0 + 0j, complex(0.0, 1.0)
    c0 = 1.0 - 1e-7                     # F = cos u + c0: minimum -1e-7 at u = pi
    u, found = first_root(w, d, c0, 0.0, 2 * math.pi, 1e-10, 1e-15)
    assert found and abs(u - (math.pi - math.sqrt(2e-7))) < 1e-6
    u, found = first_root(w, d, 1.0 + 1e-7, 0.0, 2 * math.pi, 1e-10, 1e-15)
    assert not found and u == 2 * math.pi


@pytest.mark.parametrize("stiffness", [1e6, 1e9])
def test_soft_bounds_and_rates_match_the_sampled_remainder(stiffness):
    """r = g - H (H the stiff mode's free oscillation, from its closed form in numpy): its
    second derivative by central differences stays below M2 over the window, and
    stick_soft_rates' r'' and r''' match differences at the start.  (At K = 1e12 the
    differences of r ~ 1e-8 over steps of 1e-9 are below rounding.)"""
    model, system = contact_system(stiffness, 9, 0.02)
    eta, deta = state_on_stop(model, 3.0, 7)
    z0 = np.zeros(system.d.shape[0], dtype=complex)
    stick_coordinates(eta, deta, system, z0)
    t0 = 0.3
    k = system.stiff
    d, c, g1, om = system.d[k], system.c[k], system.g1[k], system.forcing_omega
    # z' = d z + g1 sin(om t): steady state from sin = (e^{i om t} - e^{-i om t}) / 2i
    zp0 = g1 / 2j * (np.exp(1j * om * t0) / (1j * om - d) - np.exp(-1j * om * t0) / (-1j * om - d))
    w = c * (z0[k] - zp0)
    width = 2 * math.pi / d.imag
    m2, m4 = stick_soft_bounds(z0, system, width)
    h = width / 2000.0
    times = t0 + np.arange(-2, 2003) * h
    g = penetration(system, t0, z0, times)[:, 0]
    r = g - (w * np.exp(d * (times - t0))).real
    r2 = (r[2:] - 2 * r[1:-1] + r[:-2]) / h**2
    assert np.max(np.abs(r2)) <= m2
    assert np.max(np.abs(r2)) > 1e-3 * m2                 # the bound is not vacuous
    zp = stiff_forced(math.sin(om * t0), math.cos(om * t0), system)
    assert zp == pytest.approx(zp0, rel=1e-12)
    s2, s3 = stick_soft_rates(math.sin(om * t0), math.cos(om * t0), z0, zp, system)
    i = 2                                                   # times[i] == t0
    fd2 = (r[i + 1] - 2 * r[i] + r[i - 1]) / h**2
    fd3 = (r[i + 2] - 2 * r[i + 1] + 2 * r[i - 1] - r[i - 2]) / (2 * h**3)
    assert s2 == pytest.approx(fd2, rel=1e-3, abs=1e-6 * m2)
    assert s3 == pytest.approx(fd3, rel=2e-2, abs=1e-3 * m2 * d.imag)


@pytest.mark.parametrize("stiffness", [1e6, 1e9, 1e12])
@pytest.mark.parametrize("modes, damping", [(4, 0.0), (9, 0.0), (9, 0.03)])
@pytest.mark.parametrize("velocity", [3.0, 1e-3])
def test_stiff_step_certificate_on_a_dense_grid(stiffness, modes, damping, velocity):
    """From the entry of a contact: g >= -allow at 20001 points over the step, and where the
    step located the exit, g there is zero to time_rtol and the deepest penetration it
    reports is the maximum of the exact g (bounded search) to 1e-13."""
    model, system = contact_system(stiffness, modes, damping)
    eta, deta = state_on_stop(model, velocity, 3)
    z0 = np.zeros(system.d.shape[0], dtype=complex)
    stick_coordinates(eta, deta, system, z0)
    t0 = 0.25
    g0, dg0 = stick_force(t0, z0, system)
    tol = Tolerances(PENETRATION_TOL, 1e-15, 1e-8, 0.0, 0.0)
    allow = PENETRATION_TOL * (abs(system.l0) + 1.0)
    t_b, located, u_m, g_m = stiff_step(t0, g0, dg0, 0.05, 2.0, system, tol, z0)
    assert t_b > t0
    times = np.linspace(t0, t_b, 20001)
    g = penetration(system, t0, z0, times)
    assert np.min(g[:, 0]) >= -allow
    if stiffness >= 1e12:
        assert located                                # one step for the whole contact
    if located:
        g_b, dg_b = g[-1]
        assert abs(g_b) <= 1e-15 * (t_b + 1e-3) * abs(dg_b) + 1e-20
        assert dg_b < 0.0
    if g_m > -math.inf:
        best = minimize_scalar(lambda t: -penetration(system, t0, z0, [t])[0, 0],
                               bounds=(t0 + 0.9 * u_m, t0 + 1.1 * u_m), method="bounded",
                               options={"xatol": 1e-12 * u_m})
        assert g_m == pytest.approx(-best.fun, rel=1e-13)


def _compare_with_naive(scene, modes, stiffness, eta0, forcing=None, damping=0.0, rtol=1e-6):
    ds = simulate(scene)
    assert ds.status == "ok"
    f = forcing or {}
    ref = naive_penalty(modes, 0.5, stiffness, eta0, np.zeros(modes), scene.solver.t_end,
                        F=f.get("amplitude", 0.0), Omega=f.get("omega", 0.0), zeta=damping)
    # the reference samples g at 2001 points per contact (its maximum low by <= 3e-7), with
    # DOP853's error relative to |eta| ~ 1 (1e-12 of a depth of 1e-6 at K = 1e12): rtol
    assert_contacts_match(ds, ref, scene.solver.t_end, time_tol=1e-10, velocity_atol=1e-9,
                          depth_rtol=rtol)
    return ds


@pytest.mark.parametrize("stiffness", [1e6, 1e9, 1e12])
@pytest.mark.parametrize("modes, damping", [(4, 0.0), (9, 0.0), (9, 0.02)])
def test_forced_contacts_match_brute_force_integration(stiffness, modes, damping):
    forcing = {"amplitude": 72.0, "x": 0.5, "omega": math.pi**2}
    scene = penalty_scene(stiffness, modes, damping, forcing, -1.01, t_end=0.6)
    _compare_with_naive(scene, modes, stiffness, modal.sine_series_to_modal([-1.01], modes),
                        forcing, damping)


def _reference_graze(modes, stiffness, a, damping):
    """The first contact of a free vibration from rest in mode 1 (w(x, 0) = -a sin(pi x)):
    entry by brentq on the closed-form flight; the contact by DOP853 (rtol 1e-12, steps of
    1/8 of the stiff period or of the graze's parabola) on the penalty ODE written for the
    deviation from the entry state, so that its error is relative to the contact's own small
    motion (in absolute coordinates rtol |eta| / v_in would be ~1e-8 in time), to its exit
    event; the deepest point by a bounded search on the dense output.  Returns (start, end,
    v_in, v_out, g_max)."""
    omega = naive.modes(modes)
    p = naive.phi(0.5, modes)
    eta1 = naive.sine_series_to_modal([-a], modes)[0]

    def mode1(t):
        return naive.closed_form_flight(eta1, 0.0, t, omega[0], damping, 0.0, 0.0)

    wd = omega[0] * math.sqrt(1.0 - damping**2)
    start = brentq(lambda t: p[0] * mode1(t)[0] - 1.0, 0.5 * math.pi / wd, math.pi / wd,
                   xtol=1e-16, rtol=1e-15)
    eta0, deta0 = np.zeros(modes), np.zeros(modes)
    eta0[0], deta0[0] = mode1(start)
    g0 = p @ eta0 - 1.0

    def rhs(t, y):                      # y = (xi, nu): eta = eta0 + xi, eta' = deta0 + nu
        xi, nu = y[:modes], y[modes:]
        acc = (-2.0 * damping * omega * (deta0 + nu) - omega**2 * (eta0 + xi)
               - stiffness * (g0 + p @ xi) * p)
        return np.concatenate([deta0 + nu, acc])

    def leave(t, y):
        return g0 + p @ y[:modes]
    leave.terminal, leave.direction = True, -1.0
    period = 2 * math.pi / math.sqrt(omega[-1] ** 2 + stiffness * (p @ p))
    flight = 2.0 * (p @ deta0) / abs(p @ rhs(0.0, np.zeros(2 * modes))[modes:])  # the parabola's
    sol = solve_ivp(rhs, (0.0, 1.0), np.zeros(2 * modes), method="DOP853", rtol=1e-12,
                    atol=1e-30, events=leave, dense_output=True,
                    max_step=min(period, flight) / 8)
    t_exit = sol.t_events[0][0]
    deepest = minimize_scalar(lambda t: -leave(t, sol.sol(t)), bounds=(0.0, t_exit),
                              method="bounded", options={"xatol": 1e-14 * t_exit})
    return (start, start + t_exit, p @ deta0, p @ (deta0 + sol.y_events[0][0][modes:]),
            -deepest.fun)


@pytest.mark.parametrize("stiffness", [1e6, 1e12])
@pytest.mark.parametrize("modes, damping", [(4, 0.0), (9, 0.02)])
def test_grazing_contact_matches_a_closed_form_entry_and_dop853(stiffness, modes, damping):
    """Free vibration from rest that reaches past the stop by 1e-10 only (entry velocity
    ~1e-4; naive_penalty's flight steps over such a contact, the certified engine must not)."""
    a = (1.0 + 1e-10) * math.exp(damping * math.pi / math.sqrt(1.0 - damping**2))
    ds = simulate(penalty_scene(stiffness, modes, damping, displacement=-a, t_end=0.4))
    assert ds.status == "ok" and ds.impact_time.size == 1
    start, end, v_in, v_out, g_max = _reference_graze(modes, stiffness, a, damping)
    assert abs(float(ds.impact_time[0]) - start) < 1e-12
    assert abs(float(ds.impact_time[0] + ds.contact_duration[0]) - end) < 1e-10
    # at a graze the entry time is known to eps / v_in ~ 1e-12 only (both roots are right to
    # that), which moves the velocities by g'' 1e-12 ~ 1e-10
    assert float(ds.velocity_before[0]) == pytest.approx(v_in, abs=1e-9)
    assert float(ds.velocity_before[0]) < 2e-4
    assert float(ds.velocity_after[0]) == pytest.approx(v_out, abs=1e-9)
    assert float(ds.max_penetration[0]) == pytest.approx(g_max, rel=1e-6)


@pytest.mark.parametrize("stiffness", [1e6, 1e12])
def test_chattering_contacts_match_brute_force_integration(stiffness):
    """A slow push (F = 300, Omega = 0.5) into the stop with damping: eleven contacts, the
    later ones 0.02-0.03 apart, each ringing the beam for the next."""
    forcing = {"amplitude": 300.0, "x": 0.5, "omega": 0.5}
    scene = penalty_scene(stiffness, 4, 0.05, forcing, t_end=0.9)
    ds = _compare_with_naive(scene, 4, stiffness, np.zeros(4), forcing, 0.05)
    assert ds.impact_time.size >= 10


def test_fig13_case_takes_one_step_per_contact():
    """K = 1e12, 9 modes (the Fig. 13 case): one certified step per contact, no refinement of
    the deepest point or of the exit on the full state beyond the one propagation."""
    base = {"beam": {"modes": 9}, "solver": {"t_end": 2.0},
            "forcing": {"amplitude": 72.0, "x": 0.5, "omega": math.pi**2}}
    penalty = scene_from_dict({**base, "obstacle": {"law": "penalty", "stiffness": 1e12}})
    impulse = scene_from_dict({**base, "obstacle": {"law": "impulse"}})
    rp = run(prepare(penalty), penalty, 2.0, energy_audit=False)
    ri = run(prepare(impulse), impulse, 2.0, energy_audit=False)
    assert rp.impacts_total == ri.impacts_total == 13
    assert rp.steps <= ri.steps + rp.impacts_total
    assert rp.graze_iterations == 0
