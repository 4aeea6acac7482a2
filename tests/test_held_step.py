"""The held beam's certified step (kernels/held_phase.py ``_step_end``, stick.py
``stick_band_bound``): the band bound is a lower bound of the contact force, every step keeps
the force above -allowance, and where the held modes ring about the load the band makes the
steps several times longer than the Taylor bound's -- all checked on the diagonal held
system in closed form with numpy (each mode's textbook steady forced response plus its free
part), sampled densely over the step."""

import math

import numpy as np
import pytest

from vibroimpact.engine import prepare
from vibroimpact.engine.closed_form import modal_tables
from vibroimpact.kernels.events import quadratic_step
from vibroimpact.kernels.exact_state import Tolerances
from vibroimpact.kernels.held_phase import _step_end
from vibroimpact.kernels.stick import (stick_band_bound, stick_force, stick_force_bound,
                                       stick_model)
from vibroimpact.scene import scene_from_dict

PENETRATION_TOL = 1e-12



def held_system(modes, damping, x_force, omega):
    scene = scene_from_dict({"beam": {"modes": modes, "damping": damping},
                             "obstacle": {"x": 0.5, "restitution": 0.8},
                             "forcing": {"amplitude": 200.0, "x": x_force, "omega": omega}})
    model = prepare(scene)
    table, packed = modal_tables(model)
    return stick_model(packed, table.forcing_omega, table.forced)


def force_at(system, t0, z0, u):
    """lam(t0 + u) from z0 at t0: y = z + g0/d is y_p + e^{d u} (y(t0) - y_p(t0)) with the
    steady response y_p = g1 (-d sin - W cos) / (d^2 + W^2) of y' = d y + g1 sin(W t)."""
    d, g0, g1, c = system.d, system.g0, system.g1, system.c
    w = system.forcing_omega

    def steady(t):
        return g1 * (-d * np.sin(w * t) - w * np.cos(w * t)) / (d * d + w * w)

    t = t0 + np.asarray(u)[:, None]
    y = steady(t) + np.exp(d * (t - t0)) * (z0 + g0 / d - steady(t0))
    return system.l0 + system.beta * np.sin(w * t[:, 0]) + ((y - g0 / d) @ c).real


def held_state(rng, system, t0, size):
    """z of the held beam ringing about its load at t0: the static equilibrium (y = 0) plus
    the steady forced response plus free oscillations, the slowest of ~size times the
    largest static offset, the others smaller as 1/|d|^2 (as a bounce's impulse leaves them)."""
    d, g0, g1, w = system.d, system.g0, system.g1, system.forcing_omega
    steady = g1 * (-d * math.sin(w * t0) - w * math.cos(w * t0)) / (d * d + w * w)
    ring = rng.normal(size=d.shape[0]) + 1j * rng.normal(size=d.shape[0])
    ring *= size * np.abs(g0 / d).max() * (np.abs(d).min() / np.abs(d)) ** 2
    return -g0 / d + steady + ring


@pytest.mark.parametrize("modes, damping, x_force, omega", [
    (4, 0.0, 0.5, 1.0),            # the slow push: one held mode, force at the stop
    (9, 0.02, 0.3, 1.3),           # four held modes, damped, forced off the stop
    (16, 0.0, 0.3, 2.0)])
def test_band_bound_and_held_step_keep_the_force_up(modes, damping, x_force, omega):
    system = held_system(modes, damping, x_force, omega)
    rng = np.random.default_rng(modes)
    tol = Tolerances(PENETRATION_TOL, 1e-15, 1e-9, 1e-2, 0.0)
    allowance = PENETRATION_TOL * (abs(system.l0) + abs(system.beta) + 1.0)
    held = longer = 0
    for trial in range(150):
        t0 = rng.uniform(0.0, 6.0)
        z = held_state(rng, system, t0, 10.0 ** rng.uniform(-3, -1))
        lam, dlam = stick_force(t0, z, system)
        if not lam > 0.0:
            continue
        held += 1
        horizon = 10.0 ** rng.uniform(-2, 0)
        u = np.linspace(0.0, horizon, 2001)
        exact = force_at(system, t0, z, u)
        scale = 1e-12 * (abs(system.l0) + abs(system.beta) + np.abs(system.c) @ np.abs(z))
        lam0, lam1, m2 = stick_band_bound(t0, z, system, horizon, lam, dlam)
        assert np.all(exact >= lam0 + lam1 * u - 0.5 * m2 * u * u - scale), trial
        t_b = _step_end(t0, lam, dlam, 0.5 * horizon, t0 + 10.0, system, tol, z)
        assert t0 < t_b <= t0 + horizon
        over = force_at(system, t0, z, np.linspace(0.0, t_b - t0, 2001))
        assert over.min() >= -allowance - scale, (trial, over.min())
        taylor = quadratic_step(-lam, -dlam, stick_force_bound(z, system, horizon), allowance,
                                horizon)
        assert t_b >= t0 + taylor
        longer += t_b - t0 >= 3.0 * taylor
    assert held >= 40 and longer >= held // 4, (held, longer)
