"""The closed-form energy audit (kernels/audit.py, audit_forms.py): its pieces against plain
numpy quadrature of naive closed forms (tests/naive.py), whole runs against hand-derived work and dissipation, and
every regime against the Gauss-Legendre audit it replaced (``audit_quadrature=True``)."""

import math

import numpy as np
import pytest

from naive import closed_form_flight, resonant_flight
from vibroimpact import simulate
from vibroimpact.engine import prepare
from vibroimpact.engine.closed_form import run_closed_form
from vibroimpact.kernels.audit import flight_audit, flight_table
from vibroimpact.kernels.audit_forms import E_ATOM, J_ATOM, PSI_MAX, pair_integral, psi_table
from vibroimpact.kernels.flight import Modes, flight_model
from vibroimpact.scene import scene_from_dict

W1 = math.pi**2


def integral(f, a, b, panels=64, nodes=40):
    """int_a^b f (vectorised, real or complex) by composite Gauss-Legendre from numpy: exact to
    rounding for these smooth integrands (64 panels of 40 nodes resolve ~40 oscillations per
    panel), and independent of the kernel's table."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    edges = np.linspace(a, b, panels + 1)
    mid = 0.5 * (edges[1:] + edges[:-1])[:, None]
    half = 0.5 * (edges[1:] - edges[:-1])[:, None]
    return np.sum(w * f(mid + half * x) * half)


def naive_atom(kind, lam, sig, h):
    """e^{lam h}, or J = (e^{lam h} - e^{sig h}) / (lam - sig) with its series where lam ~ sig."""
    if kind == E_ATOM:
        return np.exp(lam * h)
    d = (lam - sig) * h
    if np.max(np.abs(d)) < 0.5:
        series = sum(d**n / math.factorial(n + 1) for n in range(30))
        return h * np.exp(sig * h) * series
    return (np.exp(lam * h) - np.exp(sig * h)) / (lam - sig)


@pytest.mark.parametrize("x", [0.0, 1e-9j, 0.1 - 0.2j, 3.0j, -2.0 + 7.5j, 15.3j, -40.0 + 3.0j,
                               -600.0, 250.0j])
def test_psi_table_matches_quadrature(x):
    out = np.empty(PSI_MAX + 1, dtype=np.complex128)
    psi_table(complex(x), out, PSI_MAX)
    for p in range(PSI_MAX + 1):
        ref = integral(lambda u: u**p * np.exp(x * u), 0.0, 1.0)
        assert abs(out[p] - ref) <= 5e-14 * abs(ref), (p, out[p], ref)


W = 1j * 1.63 * W1
ATOM_CASES = [
    # (kind1, l1, s1, kind2, l2, s2, H): resonance exact, near, damped by 1e-9, and far
    (E_ATOM, W, 0, J_ATOM, W, W, 0.7),                         # secular term, x = 2iW H
    (E_ATOM, -W, 0, J_ATOM, W, W, 0.7),                        # x = 0
    (E_ATOM, -W, 0, J_ATOM, W * (1 + 1e-12), W, 3.1),
    (E_ATOM, complex(-0.3, 9.0), 0, J_ATOM, complex(-1e-9 * 16, W.imag), W, 0.2),
    (E_ATOM, W, 0, J_ATOM, complex(-0.1, 2 * W.imag), W, 0.01),  # short segment
    (J_ATOM, W, W, J_ATOM, W, W, 0.5),
    (J_ATOM, W, W, J_ATOM, -W, -W, 0.5),                       # J conj(J): x = 0
    (J_ATOM, complex(-1e-9, W.imag), W, J_ATOM, complex(-1e-9, -W.imag), -W, 0.015),
    (J_ATOM, complex(-0.5, W.imag), W, J_ATOM, complex(-0.5, 3 * W.imag), W, 0.004),
    (E_ATOM, complex(-0.2, 5.0), 0, E_ATOM, complex(-0.2, -5.0 + 1e-13), 0, 2.0),
]


@pytest.mark.parametrize("case", ATOM_CASES)
def test_pair_integral_matches_quadrature(case):
    k1, l1, s1, k2, l2, s2, length = case
    psi = np.empty(PSI_MAX + 1, dtype=np.complex128)
    got = pair_integral(k1, complex(l1), complex(s1), k2, complex(l2), complex(s2), length, psi)
    ref = integral(lambda h: naive_atom(k1, l1, s1, h) * naive_atom(k2, l2, s2, h), 0.0, length)
    assert abs(got - ref) <= 5e-14 * abs(ref), (got, ref)


def one_mode_audit(eta0, deta0, length, omega, zeta, b, forcing):
    """flight_audit on one mode from t0 = 0 (forcing phase 1)."""
    modes = Modes(omega=np.array([omega]), decay=np.array([zeta * omega]),
                  omega_d=np.array([omega * math.sqrt(1 - zeta**2)]), b=np.array([b]),
                  forcing_omega=float(forcing), forced=b != 0.0)
    table = flight_table(flight_model(modes))
    return flight_audit(length, 1.0 + 0.0j, np.array([eta0]), np.array([deta0]), table,
                        float(forcing), b != 0.0)


@pytest.mark.parametrize("zeta, ratio, length", [
    (0.0, 1.63, 0.4), (0.0, 1.63, 0.02), (0.02, 1.63, 3.0), (0.3, 0.5, 1.7),
    (1e-9, 1.0 + 1e-3, 0.9), (0.01, 1.0, 2.0), (0.01, 1.0, 0.005), (0.5, 3.0, 0.3),
    (0.0, 1.0, 0.01), (0.2, 1.63, 1e-5)])
def test_flight_audit_matches_quadrature_of_the_naive_closed_form(zeta, ratio, length):
    omega, b, e0, v0 = W1, 50.0, 0.3, -2.0
    forcing = ratio * omega

    def velocity(t):
        if zeta == 0.0 and forcing == omega:        # the textbook form divides by zero there
            return resonant_flight(e0, v0, t, omega, b)[1]
        return closed_form_flight(e0, v0, t, omega, zeta, b, forcing)[1]

    work, damped = one_mode_audit(e0, v0, length, omega, zeta, b, forcing)
    ref_work = integral(lambda t: b * np.sin(forcing * t) * velocity(t), 0, length)
    ref_damped = integral(lambda t: 2 * zeta * omega * velocity(t) ** 2, 0, length)
    scale = 0.5 * (v0**2 + omega**2 * e0**2) + abs(ref_work)
    assert abs(work - ref_work) < 5e-14 * scale
    assert abs(damped - ref_damped) < 5e-14 * scale + 1e-13 * ref_damped


@pytest.mark.parametrize("length", [1e-4, 0.01, 0.3, 5.0, 40.0])
def test_exact_resonance_work_is_the_energy_gained(length):
    """zeta = 0, Omega = omega, from (e0, v0): the work of the force is E(t) - E(0), with the
    state from the naive resonant solution."""
    omega, b, e0, v0 = 4 * W1, 3.0, 0.01, 0.5
    work, damped = one_mode_audit(e0, v0, length, omega, 0.0, b, omega)
    eta, deta = resonant_flight(e0, v0, length, omega, b)
    gained = 0.5 * (deta**2 + omega**2 * eta**2) - 0.5 * (v0**2 + omega**2 * e0**2)
    assert damped == 0.0
    assert abs(work - gained) < 2e-15 * (0.5 * (deta**2 + omega**2 * eta**2) + abs(gained))


def free_mode(displacement, zeta, t_end, **forcing):
    data = {"beam": {"modes": 1, "damping": zeta}, "initial": {"modal_displacement": [displacement]},
            "solver": {"t_end": t_end}}
    if forcing:
        data["forcing"] = forcing
    return scene_from_dict(data)


def resonant_work_from_rest(b, omega, t):
    """int_0^t b sin(wt) eta' dt with eta' = (b t / 2) sin(w t) (from rest, by hand)."""
    return 0.5 * b * b * (t * t / 4 - t * math.sin(2 * omega * t) / (4 * omega)
                          - (math.cos(2 * omega * t) - 1) / (8 * omega**2))


@pytest.mark.parametrize("t_end", [0.3, 7.0, 60.0])
def test_simulated_resonance_from_rest_does_the_hand_derived_work(t_end):
    """One undamped mode forced at exactly omega_1, far below the stop: the whole run's
    work_force against the hand integral, and the energy it ends with."""
    force = 1e-3
    ds = simulate(free_mode(0.0, 0.0, t_end, amplitude=force, x=0.5, omega=W1))
    b = force * math.sqrt(2.0)
    ref = resonant_work_from_rest(b, W1, t_end)
    assert ds.impact_time.size == 0
    assert ds.attrs["work_force"] == pytest.approx(ref, rel=1e-13)
    assert ds.attrs["energy_final"] == pytest.approx(ref, rel=1e-12)


@pytest.mark.parametrize("offset", [1e-12, -1e-12])
def test_near_resonance_agrees_with_resonance_and_the_quadrature(offset):
    force, t_end = 1e-3, 20.0
    scene = free_mode(0.0, 0.0, t_end, amplitude=force, x=0.5, omega=W1 * (1 + offset))
    model = prepare(scene)
    closed = run_closed_form(model, scene, t_end)
    gl = run_closed_form(model, scene, t_end, audit_quadrature=True)
    ref = resonant_work_from_rest(force * math.sqrt(2.0), W1, t_end)
    assert closed.work_force == pytest.approx(ref, rel=1e-9)        # 1e-12 W t of detuning
    assert closed.work_force == pytest.approx(gl.work_force, rel=1e-13)


@pytest.mark.parametrize("zeta", [1e-9, 0.05, 0.3, 0.9])
def test_damped_free_mode_dissipates_what_it_loses(zeta):
    """One damped mode from a displacement, no force, no impact: energy_damped = E(0) - E(t),
    E(t) from the hand solution e^{-at} (e0 cos + (a e0 / wd) sin)."""
    e0, t_end = 0.3, 3.0
    ds = simulate(free_mode(e0, zeta, t_end))
    a = zeta * W1
    wd = W1 * math.sqrt(1 - zeta**2)
    decay = math.exp(-a * t_end)
    eta = decay * (e0 * math.cos(wd * t_end) + a * e0 / wd * math.sin(wd * t_end))
    deta = -decay * e0 * W1**2 / wd * math.sin(wd * t_end)
    e_start = 0.5 * W1**2 * e0**2
    lost = e_start - 0.5 * (deta**2 + W1**2 * eta**2)
    assert ds.impact_time.size == 0
    assert abs(ds.attrs["energy_lost_damping"] - lost) < 1e-14 * e_start + 1e-12 * lost


def scene(**tables):
    data = {"beam": {"modes": 4}, "obstacle": {"x": 0.5, "restitution": 0.8},
            "forcing": {"amplitude": 72.0, "x": 0.5, "omega": 1.63 * W1},
            "solver": {"t_end": 20.0}}
    for table, values in tables.items():
        data.setdefault(table, {}).update(values)
    return scene_from_dict(data)


REGIMES = {
    "free, damped": scene(beam={"damping": 0.02}, forcing={"amplitude": 0.0},
                          initial={"displacement": [-1.3]}),
    "forced": scene(),
    "forced, damped, off-centre": scene(beam={"damping": 0.03}, obstacle={"x": 0.3},
                                        forcing={"x": 0.7}),
    "resonant": scene(forcing={"amplitude": 5.0, "omega": W1}),
    "resonant, zeta 1e-9": scene(beam={"damping": 1e-9}, forcing={"amplitude": 5.0, "omega": W1}),
    "near resonance": scene(beam={"damping": 0.01},
                            forcing={"amplitude": 5.0, "omega": W1 * (1 - 1e-12)}),
    "chatter and sticking": scene(beam={"damping": 0.01},
                                  forcing={"amplitude": 200.0, "omega": 1.0},
                                  solver={"t_end": 2 * math.pi}),
    "sticking, R = 0": scene(obstacle={"restitution": 0.0}, beam={"damping": 0.02},
                             solver={"t_end": 5.0}),
    "held off-centre, pushed at the middle": scene(
        obstacle={"x": 0.3, "restitution": 0.0}, beam={"damping": 0.05},
        forcing={"amplitude": 200.0, "omega": 1.0}, solver={"t_end": 3.0}),
    "penalty": scene(obstacle={"law": "penalty", "stiffness": 1e4}, beam={"damping": 0.02},
                     solver={"t_end": 5.0}),
    "scan": scene(beam={"damping": 0.01}, solver={"method": "scan", "dt": 1e-3, "t_end": 5.0}),
}


@pytest.mark.parametrize("name", list(REGIMES))
def test_closed_form_audit_matches_the_quadrature_in_every_regime(name):
    sc = REGIMES[name]
    model = prepare(sc)
    t_end = sc.solver.t_end
    closed = run_closed_form(model, sc, t_end)
    gl = run_closed_form(model, sc, t_end, audit_quadrature=True)
    assert closed.t_reached == gl.t_reached == t_end
    np.testing.assert_array_equal(closed.impacts, gl.impacts)     # the audit changes no event
    ds = simulate(sc)
    scale = max(ds.attrs["energy_initial"], ds.attrs["energy_final"], abs(gl.work_force),
                gl.energy_damped)
    assert abs(closed.work_force - gl.work_force) < 1e-13 * scale
    assert abs(closed.energy_damped - gl.energy_damped) < 1e-13 * scale
    assert abs(ds.attrs["energy_residual"]) < 1e-12
    assert ds.attrs["work_force"] == closed.work_force
