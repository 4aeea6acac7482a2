"""The ``exact`` and ``scan`` methods: the closed-form driver (kernels/exact.py) behind
``engine.run``.  ``scan`` is the same driver with fixed steps of ``solver.dt`` and only a sign
test at their ends, in place of the certified steps.

This is the one place that turns a Model into the driver's named constants
(kernels/exact_state.py): a swapped pair of floats cannot reach the kernel unnoticed."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..kernels.exact import run_exact
from ..kernels.exact_state import Law, Limits, Output, Quadrature, Stop, Tolerances
from ..kernels.flight import Modes
from ..kernels.stick import PackedSystem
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


def modal_tables(model: Model):
    """(Modes, PackedSystem): the modes and the held-beam or contact system of a Model as the
    kernels take them (the driver, and the tangent dynamics of ``engine.stability``)."""
    sk = model.stick
    return (
        Modes(omega=model.omega, decay=model.decay, omega_d=model.omega_d, b=model.modal_force,
              forcing_omega=float(model.forcing_omega), forced=bool(model.forced)),
        PackedSystem(vectors=sk.vectors, matrices=sk.matrices, touching=sk.touching,
                     basis=sk.basis, eta_star=sk.eta_star, l0=float(sk.l0), beta=float(sk.beta)),
    )


def driver_constants(model: Model, scene: Scene, audit: bool, audit_quadrature: bool = False):
    """(modes, packed, stop, law, tolerances, quadrature): the named tuples ``run_exact``
    takes for a Model and the scene's solver settings (the Model's arrays, shared: kernels
    only read them).  ``audit_quadrature``: the audit's flight segments by Gauss-Legendre
    quadrature instead of in closed form (the tests' cross-check)."""
    solver = scene.solver
    gl_x, gl_w = gauss_legendre_table() if audit else (np.zeros((0, 0)),) * 2
    return (
        *modal_tables(model),
        Stop(phi=model.phi_impact, unit_velocity=float(model.unit_velocity)),
        Law(code=int(model.law_code), restitution=float(model.restitution),
            collocation=model.collocation, penalty=model.penalty,
            stiffness=float(model.stiffness)),
        Tolerances(penetration=float(solver.penetration_tol), time_rtol=float(solver.time_rtol),
                   chatter_velocity=float(solver.chatter_velocity_tol),
                   grazing_window=float(solver.grazing_window),
                   scan_dt=float(solver.dt) if solver.method == "scan" else 0.0),
        Quadrature(nodes=gl_x, weights=gl_w, closed_form=not audit_quadrature),
    )


def run_closed_form(model: Model, scene: Scene, t_end: float, *, eta=None, deta=None,
                    t_start=0.0, t_record=0.0, sample_times=None, max_impacts=None,
                    energy_audit=None, audit_quadrature=False) -> RunResult:
    """Run ``exact`` (or ``scan``) from (eta, deta) at t_start to t_end; see ``engine.run``
    (``audit_quadrature``: see ``driver_constants``)."""
    audit = scene.solver.energy_audit if energy_audit is None else bool(energy_audit)
    modes, packed, stop, law, tolerances, quadrature = driver_constants(model, scene, audit,
                                                                        audit_quadrature)

    def call(e, d, t, times, samples, buf, stick_buf, impacts_left, steps_left, counters):
        limits = Limits(t_start=float(t), t_end=float(t_end), t_record=float(t_record),
                        max_impacts=int(impacts_left), max_steps=int(steps_left))
        out = Output(sample_times=times, samples=samples, impacts=buf, sticks=stick_buf,
                     counters=counters)
        return run_exact(modes, packed, stop, law, tolerances, quadrature, limits, out, e, d)

    return drive(model, scene, call, eta=eta, deta=deta, t_start=t_start,
                 sample_times=sample_times, max_impacts=max_impacts, audit=audit)
