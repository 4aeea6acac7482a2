"""The ``rk4`` and ``dopri5`` methods: the generic integrators behind ``engine.run``.

``run_integrator`` has the signature and the semantics of ``engine.run`` (full-mode state
arrays in and out, active modes inside, impact buffer grown on CAPACITY and the run resumed,
samples at ``sample_times``, impacts before ``t_record`` counted but not recorded); the
compiled work is ``kernels.integrate.run_integrator``, one kernel for both methods and every
law (impulse, collocation, penalty with Hertz exponent and Hunt-Crossley damping), called
with the named tuples ``kernel_constants`` builds once per run from the ``Model``.
"""

from __future__ import annotations

import math

import numpy as np

from ..kernels.integrate import Law, Limits, Output, Tolerances
from ..kernels.integrate import run_integrator as _kernel
from ..kernels.steppers import METHOD_CODES, MODE_ROWS, Dynamics, Method
from .drive import drive


def run_integrator(model, scene, t_end: float, *, eta=None, deta=None, t_start=0.0,
                   t_record=0.0, sample_times=None, max_impacts=None, energy_audit=None):
    """Run ``scene.solver.method`` ("rk4" or "dopri5") from (eta, deta) at t_start to t_end.

    Same arguments and result as ``engine.run``; ``rejected_steps`` counts the steps the
    dopri5 error control rejected, ``energy_stored`` is the penalty spring's energy at
    t_reached (nonzero when the run ends inside a contact), ``grazing_margin`` is inf (not
    measured by these methods) and ``graze_iterations`` 0.
    """
    audit_on = scene.solver.energy_audit if energy_audit is None else bool(energy_audit)
    audit = bool(audit_on and (model.forced or model.damped))
    dynamics, law, method, tolerances = kernel_constants(model, scene.solver, audit)
    t_end = float(t_end)
    t_record = float(t_record)

    def call(e, d, t, times, samples, buf, stick_buf, impacts_left, steps_left, counters):
        return _kernel(dynamics, law, method, tolerances,
                       Limits(t_end, t_record, int(impacts_left), int(steps_left)),
                       Output(times, samples, buf, stick_buf, counters), e, d, float(t))

    return drive(model, scene, call, eta=eta, deta=deta, t_start=t_start,
                 sample_times=sample_times, max_impacts=max_impacts, audit=audit_on)


def kernel_constants(model, solver, audit: bool):
    """The per-scene named tuples of the integrator kernel: (Dynamics, Law, Method,
    Tolerances), from the Model (the scene's obstacle is never read here) and solver."""
    omega = np.ascontiguousarray(model.omega, dtype=np.float64)
    phi = np.ascontiguousarray(model.phi_impact, dtype=np.float64)
    force = np.ascontiguousarray(model.modal_force, dtype=np.float64)
    w2 = omega * omega
    dec2 = 2.0 * np.ascontiguousarray(model.decay, dtype=np.float64)
    forced = bool(model.forced)
    phi_force = 0.0
    if forced:
        for p, b in zip(phi.tolist(), force.tolist()):   # summed in order, as the kernels do
            phi_force += p * b
    rows = {"w2": w2, "dec2": dec2, "phi": phi, "modal_force": force, "omega": omega,
            "hold_eta": -w2 * phi, "hold_rate": -dec2 * phi}
    dynamics = Dynamics(
        modes=np.ascontiguousarray(np.stack([rows[name] for name in MODE_ROWS])),
        forced=forced, forcing_omega=float(model.forcing_omega),
        unit_u=float(model.unit_velocity), stiffness=float(model.stiffness),
        exponent=float(model.exponent), contact_damping=float(model.contact_damping),
        audit=bool(audit), phi_force=phi_force, t_scale=float(1.0 / omega.max()))
    law = Law(code=int(model.law_code), restitution=float(model.restitution),
              collocation=np.ascontiguousarray(model.collocation, dtype=np.float64),
              penalty=bool(model.penalty))
    method = Method(code=METHOD_CODES[solver.method],
                    dt=float(solver.dt) if solver.dt is not None else math.nan,
                    rtol=float(solver.rtol), atol=float(solver.atol),
                    max_step=float(solver.max_step) if solver.max_step is not None else math.inf)
    tolerances = Tolerances(penetration=float(solver.penetration_tol),
                            time_rtol=float(solver.time_rtol),
                            chatter_velocity=float(solver.chatter_velocity_tol))
    return dynamics, law, method, tolerances
