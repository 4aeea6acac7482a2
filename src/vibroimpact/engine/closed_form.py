"""The ``exact`` and ``scan`` methods: the closed-form driver (kernels/exact.py) behind
``engine.run``.  ``scan`` is the same driver with fixed steps of ``solver.dt`` and only a sign
test at their ends, in place of the certified steps.

This is the one place that turns a Model into the driver's named constants
(kernels/exact_state.py): a swapped pair of floats cannot reach the kernel unnoticed."""

from __future__ import annotations

import weakref
from functools import lru_cache

import numpy as np

from ..kernels.exact import run_exact
from ..kernels.exact_state import Law, Limits, Output, Quadrature, Stop, Tolerances
from ..kernels.flight import flight_model
from ..kernels.impact import PENALTY
from ..kernels.stick import stick_model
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


def driver_constants(model: Model, scene: Scene, audit: bool):
    """(flight, system, stop, law, tolerances, quadrature): the named tuples of ``run_exact``,
    built once per Model and solver settings (a Model is immutable and its arrays are only
    read, so they are shared by every run of it)."""
    solver = scene.solver
    settings = (solver.method, solver.dt, solver.penetration_tol, solver.time_rtol,
                solver.chatter_velocity_tol, solver.grazing_window, bool(audit))
    key = id(model)
    entry = _CONSTANTS.get(key)
    if entry is None or entry[0]() is not model:
        entry = (weakref.ref(model, lambda _: _CONSTANTS.pop(key, None)), _model_constants(model),
                 {})
        _CONSTANTS[key] = entry
    per_solver = entry[2]
    if settings not in per_solver:
        per_solver[settings] = _solver_constants(model, solver, audit)
    return entry[1] + per_solver[settings]


_CONSTANTS: dict = {}
"""id(Model) -> (weak reference to it, its model constants, {solver settings: tolerances and
quadrature}); an entry goes with its Model."""


def _model_constants(model: Model):
    """(flight, system, stop, law): what depends on the Model only."""
    sk = model.stick
    omega, decay = model.omega, model.decay
    forcing_omega, forced = float(model.forcing_omega), bool(model.forced)
    return (
        flight_model(omega, decay, model.omega_d, model.modal_force, forcing_omega, forced),
        stick_model(sk.vectors, sk.matrices, sk.touching, sk.basis, sk.eta_star, float(sk.l0),
                    float(sk.beta), forcing_omega, forced),
        Stop(phi=model.phi_impact, unit_velocity=float(model.unit_velocity),
             abs_b=np.abs(model.modal_force) if forced else np.zeros(omega.size),
             step_rate=omega + 2.0 * decay, reset_step=0.5 / omega.min()),
        Law(code=int(model.law_code), restitution=float(model.restitution),
            collocation=model.collocation, penalty=bool(model.law_code == PENALTY),
            stiffness=float(model.stiffness)),
    )


def _solver_constants(model: Model, solver, audit: bool):
    """(tolerances, quadrature): what the solver settings add."""
    sk = model.stick
    omega, decay = model.omega, model.decay
    penetration_tol = float(solver.penetration_tol)
    tolerances = Tolerances(
        penetration=penetration_tol, time_rtol=float(solver.time_rtol),
        time_scale=1.0 / omega.max(), chatter_velocity=float(solver.chatter_velocity_tol),
        grazing_window=float(solver.grazing_window),
        scan_dt=float(solver.dt) if solver.method == "scan" else 0.0,
        force_allowance=penetration_tol * (abs(sk.l0) + abs(sk.beta) + 1.0))
    gl_x, gl_w = gauss_legendre_table() if audit else (np.zeros((0, 0)),) * 2
    bandwidth = omega.max() + (model.forcing_omega if model.forced else 0.0)
    if decay.max() > 0.0:
        bandwidth = max(bandwidth, 2.0 * omega.max())
    return tolerances, Quadrature(nodes=gl_x, weights=gl_w, bandwidth=float(bandwidth))


def run_closed_form(model: Model, scene: Scene, t_end: float, *, eta=None, deta=None,
                    t_start=0.0, t_record=0.0, sample_times=None, max_impacts=None,
                    energy_audit=None) -> RunResult:
    """Run ``exact`` (or ``scan``) from (eta, deta) at t_start to t_end; see ``engine.run``."""
    audit = scene.solver.energy_audit if energy_audit is None else bool(energy_audit)
    flight, system, stop, law, tolerances, quadrature = driver_constants(model, scene, audit)

    def call(e, d, t, times, samples, buf, stick_buf, impacts_left, steps_left, counters):
        limits = Limits(t_start=float(t), t_end=float(t_end), t_record=float(t_record),
                        max_impacts=int(impacts_left), max_steps=int(steps_left))
        out = Output(sample_times=times, samples=samples, impacts=buf, sticks=stick_buf,
                     counters=counters)
        return run_exact(flight, system, stop, law, tolerances, quadrature, limits, out, e, d)

    return drive(model, scene, call, eta=eta, deta=deta, t_start=t_start,
                 sample_times=sample_times, max_impacts=max_impacts, audit=audit)
