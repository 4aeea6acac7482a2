"""The ``exact`` and ``scan`` methods: the closed-form driver (kernels/exact.py) behind
``engine.run``.  ``scan`` is the same driver with fixed steps of ``solver.dt`` and only a sign
test at their ends, in place of the certified steps."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..kernels.exact import run_exact
from ..kernels.impact import PENALTY
from ..scene import Scene
from .drive import RunResult, drive
from .model import Model

GAUSS_LEGENDRE_MAX_NODES = 48


@lru_cache(maxsize=1)
def gauss_legendre_table(n_max=GAUSS_LEGENDRE_MAX_NODES):
    """Row n-1: the n Gauss-Legendre nodes and weights on [0, 1] (zero padded)."""
    x = np.zeros((n_max, n_max))
    w = np.zeros((n_max, n_max))
    for n in range(1, n_max + 1):
        xg, wg = np.polynomial.legendre.leggauss(n)
        x[n - 1, :n] = 0.5 * (xg + 1.0)
        w[n - 1, :n] = 0.5 * wg
    return x, w


def run_closed_form(model: Model, scene: Scene, t_end: float, *, eta=None, deta=None,
                    t_start=0.0, t_record=0.0, sample_times=None, max_impacts=None,
                    energy_audit=None) -> RunResult:
    """Run ``exact`` (or ``scan``) from (eta, deta) at t_start to t_end; see ``engine.run``."""
    solver = scene.solver
    scan_dt = float(solver.dt) if solver.method == "scan" else 0.0
    audit = solver.energy_audit if energy_audit is None else bool(energy_audit)
    gl_x, gl_w = gauss_legendre_table() if audit else (np.zeros((0, 0)),) * 2
    sk = model.stick

    def call(e, d, t, times, samples, buf, stick_buf, impacts_left, steps_left, counters):
        return run_exact(
            model.omega, model.decay, model.omega_d, model.phi_impact, model.modal_force,
            model.forcing_omega, model.forced, model.law_code, model.restitution,
            model.collocation, model.unit_velocity, sk.touching, sk.basis, sk.eta_star,
            sk.vectors, sk.matrices, sk.l0, sk.beta, model.law_code == PENALTY, model.stiffness,
            e, d, t, float(t_end), float(t_record), times, samples, buf, stick_buf,
            solver.penetration_tol, solver.time_rtol, solver.chatter_velocity_tol,
            solver.grazing_window, scan_dt, impacts_left, steps_left, gl_x, gl_w, counters)

    return drive(model, scene, call, eta=eta, deta=deta, t_start=t_start,
                 sample_times=sample_times, max_impacts=max_impacts, audit=audit)
