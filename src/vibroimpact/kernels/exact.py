"""The ``exact`` method: closed-form flight and sticking, certified events, impact maps.

The driver is a phase machine; ``run_exact`` only dispatches on the phase (exact_state.py):

    FLIGHT   -> FLIGHT (no event in the step) | EVENT (the gap reaches the stop)
                | DECISION (back into the stop within one step of leaving it)
    EVENT    -> FLIGHT (impact, bouncing on) | DECISION (impact; the force would now hold)
                | CONTACT (penalty law: a contact begins)
    DECISION -> HELD (the force that holds the beam on the stop is positive) | FLIGHT
    HELD     -> HELD | RELEASE (the force falls to zero)          RELEASE -> FLIGHT
    CONTACT  -> CONTACT | EXIT (the penetration falls to zero)    EXIT    -> FLIGHT

FLIGHT, HELD and CONTACT each take one certified step (flight_phase.py, held_phase.py); the
others act at the stop (stop_events.py).  Accumulating impacts (chatter) hand over to sticking
when the contact force would hold the beam: at a contact with R = 0, when the pre-impact
velocity falls below ``chatter_velocity_tol`` times the velocity scale, when the next bounce
would be shallower than ``penetration_tol``, or when the beam returns into the stop within one
certified step of leaving it.  The state is always propagated from the start of the current
segment (the flight base, and the on-stop phase's start), so no error accumulates inside one.
The loop, not the phases, writes the samples and runs the energy audit (audit.py), once per
segment, before the segment's base changes.

Conventions.  The constants are named tuples built in Python (engine/closed_form.py):
``Modes``, ``PackedSystem``, ``Stop``, ``Law``, ``Tolerances``, ``Quadrature``, ``Limits`` and
``Output``; from the first two the driver derives ``Flight`` and ``StopSystem`` once per call.
Per-run state is named tuples that phase functions take and return (``FlightBase``,
``Point``, ``Held``, ``Contact``, ``Bounces``, ``Audit``) with the ``Buffers`` arrays written
in place; phases add their tallies to ``Output.counters`` through the ``records`` indices
(``records.COUNTER_NAMES``), the loop owns the step and sample counts.  The phases see
borrowed views of all arrays (borrowed.py), so passing them costs no reference counting; the
step phases and the stop events are inlined into the loop (``inline_kernel``), where a call
would copy their named tuples (a few hundred machine words) every step or event.

The driver is resumable: it stops with a status, leaves the state where it stopped, and the
caller may call it again from there (``CAPACITY`` when the impact buffer is full, and
``t_end`` reached for chunked runs).
"""

import math

import numpy as np

from . import records as rec
from . import status as st
from ._jit import inline_kernel, kernel
from .audit import audit_tables, audit_to
from .borrowed import borrowed
from .decisions import at_rest_on_stop, decision_status, dot
from .events import gap_curvature
from .exact_state import (CONTACT, DECISION, EVENT, FLIGHT, HELD, RELEASE, Audit, Bounces,
                          Buffers, Contact, Held, Point, on_stop_state)
from .flight import FlightBase, flight_model, forcing_phase
from .flight_phase import flight_step, samples_due, write_flight_samples
from .held_phase import contact_step, held_step, write_stop_samples
from .stick import stick_model
from .stop_events import decide_contact, enter_contact, impact, leave_contact, release


@kernel
def run_exact(modes, packed_held, packed_contact, stop, law, tol, quad, limits, out, eta, deta):
    """Simulate from (eta, deta) at limits.t_start up to limits.t_end or a stopping status.

    On return ``eta``/``deta`` hold the state at the time reached (``counters[T_REACHED]``),
    ``impacts[:counters[RECORDED]]`` the recorded impacts (those at t >= t_record; under the
    penalty law one row per contact), ``sticks[:counters[STICKS]]`` the sticking intervals
    and ``samples[:counters[SAMPLES]]`` the modal state (eta, eta') at ``sample_times``.
    ``packed_held`` is the held-beam system of the impulse and collocation laws,
    ``packed_contact`` the contact system of the penalty law; the other one is None.  With a
    ``Quadrature`` in ``quad`` it also integrates the work of the force and the damping
    dissipation (the energy audit); None: no audit.  ``tol.scan_dt > 0`` replaces the
    certified flight and on-stop steps by fixed steps of that length with only a sign test at
    their ends (the ``scan`` method).
    """
    owned = _setup(modes, packed_held, packed_contact, quad, eta, deta)
    flight, system, buf, tables = borrowed(owned)
    stop = borrowed(stop)
    law = borrowed(law)
    gl = borrowed(quad)      # a new name: the tests below must see the argument itself
    out = borrowed(out)
    counters = out.counters
    for i in range(rec.N_COUNTERS):
        counters[i] = rec.COUNTER_DEFAULTS[i]
    t_start = limits.t_start
    t_end = limits.t_end
    base = FlightBase(t_start, forcing_phase(flight.forcing_omega, t_start), buf.base_eta,
                      buf.base_deta)
    point = Point(t_start, dot(stop.phi, buf.eta) - 1.0, dot(stop.phi, buf.deta),
                  flight.reset_step, False, 0)
    held = Held(t_start, 0.0, 0.0, 0.0, t_start)
    contact = Contact(t_start, 0.0, 0.0, 0.0, 0.0, 0.0)
    bounces = Bounces(-math.inf, -math.inf)
    audit = Audit(False, t_start, 0, 0.0, 0.0)
    if quad is not None:
        audit = Audit(flight.forced or flight.decay.max() > 0.0, t_start, 0, 0.0, 0.0)
    # k and phase typed int64 from the start (a literal start value would have the
    # functions they are passed to compiled twice, once for the literal)
    k = write_flight_samples(np.int64(0), t_start, base, flight, out)
    steps = 0
    status = st.OK
    phase = np.int64(FLIGHT)
    t_event = t_start          # where the last phase ended (event, release, exit)
    y_event = 0.0              # the on-stop phase's force or penetration there
    if packed_held is not None and _starts_on_stop(t_start, point, flight, stop, buf):
        phase = np.int64(EVENT)
    while True:
        if phase == FLIGHT or phase == HELD or phase == CONTACT:     # a step begins
            if not point.t < t_end:
                break
            if steps >= limits.max_steps:
                status = st.MAX_STEPS
                break
            steps += 1
        if phase == FLIGHT:
            point, t_event, phase, status = flight_step(flight, stop, law, tol, t_end, buf,
                                                        counters, base, point)
            if phase == FLIGHT and status == st.OK and samples_due(k, point.t, out):
                k = write_flight_samples(k, point.t, base, flight, out)
        elif phase == EVENT:
            if t_event >= limits.t_record and counters[rec.RECORDED] >= out.impacts.shape[0]:
                status = st.CAPACITY
                break
            if samples_due(k, t_event, out):
                k = write_flight_samples(k, t_event, base, flight, out)
            if quad is not None and audit.on:
                audit = audit_to(audit, t_event, phase, base, t_event, flight, system,
                                 gl, buf, limits.max_steps - steps, tables)
            if packed_held is not None:
                base, point, bounces, phase, status = impact(flight, stop, law, tol, limits,
                                                             buf, out, point, bounces, t_event)
            if packed_contact is not None:
                base, point, contact = enter_contact(flight, stop, system, buf, out, point,
                                                     t_event)
                phase = CONTACT
        elif packed_held is not None:          # on the stop, impulse or collocation law
            if phase == DECISION:
                decisions = point.decisions + 1
                status = decision_status(decisions, counters[rec.STICKS], out.sticks.shape[0])
                if status != st.OK:
                    break
                if quad is not None and audit.on:
                    audit = audit_to(audit, point.t, phase, base, point.t, flight, system,
                                     gl, buf, limits.max_steps - steps, tables)
                base, point, held, phase = decide_contact(flight, stop, law, system, buf, out,
                                                          point, bounces, held, decisions)
            elif phase == HELD:
                point, held, t_event, y_event, phase, status = held_step(
                    system, tol, flight.time_scale, t_end, buf, counters, point, held)
                if status == st.OK and samples_due(k, t_event, out):
                    k = write_stop_samples(k, t_event, base, flight, system, held.start, buf,
                                           out)
            else:              # RELEASE
                if quad is not None and audit.on:
                    audit = audit_to(audit, t_event, phase, base, held.start, flight, system,
                                     gl, buf, limits.max_steps - steps, tables)
                base, point, phase = release(flight, stop, system, t_end, buf, out, base,
                                             point, held, t_event, y_event)
        elif packed_contact is not None:       # on the stop, penalty law
            if phase == CONTACT:
                point, contact, t_event, y_event, phase, status = contact_step(
                    system, tol, flight.time_scale, t_end, buf, counters, point, contact)
                if status == st.OK and samples_due(k, t_event, out):
                    k = write_stop_samples(k, t_event, base, flight, system, contact.start,
                                           buf, out)
            else:              # EXIT
                if quad is not None and audit.on:
                    audit = audit_to(audit, t_event, phase, base, contact.start, flight,
                                     system, gl, buf, limits.max_steps - steps, tables)
                base, point, phase, status = leave_contact(flight, stop, law, system, limits,
                                                           buf, out, base, point, contact,
                                                           t_event, y_event)
        if status != st.OK:
            break

    on_stop = phase == HELD or phase == CONTACT
    t_stop = contact.start if law.penalty else held.start
    t_a = point.t
    if on_stop and t_a < t_end:
        # stopped early while on the stop: report the state there
        on_stop_state(t_a, base, flight, system, t_stop, buf.z_base, buf.z_trial, buf.eta,
                      buf.deta)
    if quad is not None and audit.on and t_a > audit.done:
        audit = audit_to(audit, t_a, phase, base, t_stop, flight, system, gl, buf,
                         limits.max_steps - steps, tables)
    stored = 0.0
    if packed_contact is not None and on_stop:
        pen = dot(stop.phi, buf.eta) - 1.0
        stored = 0.5 * law.stiffness * pen * pen if pen > 0.0 else 0.0
    final = owned[2]        # ``owned`` in use up to here: the borrowed views live as long
    for j in range(eta.shape[0]):
        eta[j] = final.eta[j]
        deta[j] = final.deta[j]
    counters[rec.T_REACHED] = t_a
    counters[rec.SAMPLES] = k
    counters[rec.STEPS] = steps
    counters[rec.WORK_FORCE] = audit.work
    counters[rec.ENERGY_DAMPED] = audit.damped
    counters[rec.ENERGY_STORED] = stored
    return status


@kernel
def _starts_on_stop(t, point, flight, stop, buf):
    """Whether a run from ``point`` begins with a contact: resumed from a held state, on the
    stop and at rest to rounding (``decisions.at_rest_on_stop``), as flight_step's first test
    says of a state exactly on it and moving in; the event state (buf.trial_eta,
    buf.trial_deta) is then the point's.  (A compiled call: inlined, these few lines cost
    the driver ~4 s of compile time.)"""
    if not at_rest_on_stop(point.gap, point.rate,
                           gap_curvature(t, buf.eta, buf.deta, flight, stop.phi), stop.phi,
                           buf.eta, buf.deta):
        return False
    for j in range(buf.eta.shape[0]):
        buf.trial_eta[j] = buf.eta[j]
        buf.trial_deta[j] = buf.deta[j]
    return True


@inline_kernel
def _setup(modes, packed_held, packed_contact, quad, eta, deta):
    """(Flight, StopSystem, Buffers, AuditTables) of a call starting from (eta, deta)."""
    flight = flight_model(modes)
    if packed_held is not None:
        system = stick_model(packed_held, modes.forcing_omega, modes.forced)
    if packed_contact is not None:
        system = stick_model(packed_contact, modes.forcing_omega, modes.forced)
    n = eta.shape[0]
    m = system.d.shape[0]
    buf = Buffers(eta.copy(), deta.copy(), eta.copy(), deta.copy(), np.empty(n), np.empty(n),
                  np.empty(n), np.empty(n), np.empty(n), np.zeros(m, dtype=np.complex128),
                  np.zeros(m, dtype=np.complex128), np.zeros(m, dtype=np.complex128),
                  np.zeros(m, dtype=np.complex128))
    return flight, system, buf, audit_tables(flight, system, quad)
