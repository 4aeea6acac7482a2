"""The ``rk4`` and ``dopri5`` methods: the generic integrators behind ``engine.run``.

``run_integrator`` has the signature and the semantics of ``engine.run`` (full-mode state
arrays in and out, active modes inside, impact buffer grown on CAPACITY and the run resumed,
samples at ``sample_times``, impacts before ``t_record`` counted but not recorded); the
compiled work is ``kernels.integrate.run_integrator``, one kernel for both methods and every
law (impulse, collocation, penalty with Hertz exponent and Hunt-Crossley damping).
"""

from __future__ import annotations

import math

from ..kernels.integrate import METHOD_CODES
from ..kernels.integrate import run_integrator as _kernel
from .drive import drive


def run_integrator(model, scene, t_end: float, *, eta=None, deta=None, t_start=0.0,
                   t_record=0.0, sample_times=None, max_impacts=None, energy_audit=None):
    """Run ``scene.solver.method`` ("rk4" or "dopri5") from (eta, deta) at t_start to t_end.

    Same arguments and result as ``engine.run``; ``rejected_steps`` counts the steps the
    dopri5 error control rejected, ``energy_stored`` is the penalty spring's energy at
    t_reached (nonzero when the run ends inside a contact), ``grazing_margin`` is inf (not
    measured by these methods) and ``graze_iterations`` 0.
    """
    solver = scene.solver
    method = METHOD_CODES[solver.method]
    audit_on = solver.energy_audit if energy_audit is None else bool(energy_audit)
    audit = bool(audit_on and (model.forced or model.decay.max() > 0.0))
    dt = float(solver.dt) if solver.dt is not None else math.nan
    max_step = float(solver.max_step) if solver.max_step is not None else math.inf

    def call(e, d, t, times, samples, buf, stick_buf, impacts_left, steps_left, counters):
        return _kernel(
            method, model.omega, model.decay, model.phi_impact, model.modal_force,
            float(model.forcing_omega), bool(model.forced), int(model.law_code),
            float(model.restitution),
            model.collocation, float(model.unit_velocity), model.stiffness,
            model.exponent, model.contact_damping, e, d, t, float(t_end),
            float(t_record), times, samples, buf, stick_buf, dt,
            float(solver.rtol), float(solver.atol), max_step, float(solver.penetration_tol),
            float(solver.time_rtol), float(solver.chatter_velocity_tol), impacts_left,
            steps_left, audit, counters)

    return drive(model, scene, call, eta=eta, deta=deta, t_start=t_start,
                 sample_times=sample_times, max_impacts=max_impacts, audit=audit_on)
