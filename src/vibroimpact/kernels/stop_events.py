"""What the ``exact`` driver does where a phase ends at the stop (see exact.py): the impact
map, the start of a penalty contact, the contact decision (held or flying on), the release of
the held beam and the end of a penalty contact.  Each returns the new flight base, accepted
point and next phase; impact and sticking rows and counters are written on the way."""

from . import records as rec
from . import status as st
from ._jit import inline_kernel
from .decisions import accumulation_point, dot, holds_after_impact, project_to_stop
from .events import gap_curvature
from .exact_state import (CONTACT, DECISION, FLIGHT, HELD, Bounces, Contact, Held, Point,
                          enter_stop_phase, on_stop_state, set_flight_base)
from .flight import flight_state, modal_energy
from .impact import apply_impact
from .records import write_record, write_stick
from .stick import stick_force_integral, stick_state


@inline_kernel
def impact(flight, stop, law, tol, limits, buf, out, point, bounces, t_star):
    """The impact map at t_star on the event state (buf.trial_eta, buf.trial_deta), recorded
    if t_star >= t_record; the state after it becomes the flight base and the accepted point.

    Returns (base, point, bounces, phase, status): DECISION when the contact force should now
    hold the beam (``decisions.holds_after_impact``), else FLIGHT.
    """
    eb = buf.trial_eta
    db = buf.trial_deta
    phi = stop.phi
    omega = flight.omega
    counters = out.counters
    counters[rec.IMPACTS] += 1
    v_minus = dot(phi, db)
    e_minus = modal_energy(eb, db, omega)
    p = apply_impact(law.code, db, phi, stop.unit_velocity, law.restitution, law.collocation,
                     buf.map_work, v_minus)
    v_plus = dot(phi, db)
    e_plus = modal_energy(eb, db, omega)
    if t_star >= limits.t_record:
        write_record(out.impacts, int(counters[rec.RECORDED]), t_star, v_minus, v_plus, e_minus,
                     e_plus, p, 0.0, 0.0)
        counters[rec.RECORDED] += 1
    bounces = Bounces(t_star, bounces.last)
    counters[rec.ENERGY_LOST] += e_minus - e_plus
    counters[rec.MIN_IMPACT_VELOCITY] = min(counters[rec.MIN_IMPACT_VELOCITY], v_minus)
    base = set_flight_base(t_star, eb, db, buf.base_eta, buf.base_deta, flight.forcing_omega)
    _copy(eb, db, buf.eta, buf.deta)
    g_a = dot(phi, buf.eta) - 1.0
    step = max(point.step, flight.reset_step)
    if counters[rec.IMPACTS] >= limits.max_impacts:
        return (base, Point(t_star, g_a, v_plus, step, True, point.decisions), bounces, FLIGHT,
                st.MAX_IMPACTS)
    curvature = abs(gap_curvature(t_star, buf.eta, buf.deta, flight, phi))
    if holds_after_impact(law.restitution, v_minus, e_minus, curvature, stop.unit_velocity,
                          tol.chatter_velocity, tol.penetration):
        return (base, Point(t_star, g_a, v_plus, step, True, point.decisions), bounces, DECISION,
                st.OK)
    return base, Point(t_star, g_a, v_plus, step, True, 0), bounces, FLIGHT, st.OK


@inline_kernel
def enter_contact(flight, stop, system, buf, out, point, t_star):
    """A penalty contact begins at t_star with the event state (buf.trial_eta,
    buf.trial_deta): it becomes the flight base (for the free modes) and the contact's start.
    Returns (base, point, contact)."""
    eb = buf.trial_eta
    db = buf.trial_deta
    counters = out.counters
    counters[rec.IMPACTS] += 1
    velocity = dot(stop.phi, db)
    energy = modal_energy(eb, db, flight.omega)
    counters[rec.MIN_IMPACT_VELOCITY] = min(counters[rec.MIN_IMPACT_VELOCITY], velocity)
    base = set_flight_base(t_star, eb, db, buf.base_eta, buf.base_deta, flight.forcing_omega)
    _copy(eb, db, buf.eta, buf.deta)
    depth, rate = enter_stop_phase(t_star, system, buf)
    return (base,
            Point(t_star, point.gap, point.rate, flight.reset_step, False, point.decisions),
            Contact(t_star, depth, rate, max(depth, 0.0), velocity, energy))


@inline_kernel
def decide_contact(flight, stop, law, system, buf, out, point, bounces, held, decisions):
    """The contact decision at point.t, on the stop with the accepted state: put it exactly on
    the stop (the new flight base); held if the contact force lam = g'' / U that would keep it
    there is positive, else it flies on (with shorter steps after repeated decisions).

    Returns (base, point, held, phase): HELD with a new held phase, or FLIGHT."""
    t = point.t
    out.counters[rec.ENERGY_LOST] += project_to_stop(buf.eta, buf.deta, stop.phi,
                                                     stop.unit_velocity, flight.omega)
    base = set_flight_base(t, buf.eta, buf.deta, buf.base_eta, buf.base_deta,
                           flight.forcing_omega)
    lam = gap_curvature(t, buf.eta, buf.deta, flight, stop.phi) / stop.unit_velocity
    if lam > 0.0:
        force, rate = enter_stop_phase(t, system, buf)
        reported = accumulation_point(t, bounces.last, bounces.before, law.restitution)
        return (base, Point(t, 0.0, 0.0, point.step, True, decisions),
                Held(t, force, rate, force, reported), HELD)
    step = point.step
    if decisions >= 2:
        step *= 0.25       # re-entered the stop at once: creep forward with shorter steps
    return base, Point(t, 0.0, 0.0, step, True, decisions), held, FLIGHT


@inline_kernel
def release(flight, stop, system, t_end, buf, out, base, point, held, t_hit, lam):
    """The held phase ends at t_hit with contact force lam (zero, or >= 0 at the end of the
    run): the sticking interval is written, the state put on the stop becomes the flight base.
    Returns (base, point, phase): HELD when the run ends while held, else FLIGHT."""
    on_stop_state(t_hit, base, flight, system, held.start, buf.z_base, buf.z_trial, buf.eta,
                  buf.deta)
    counters = out.counters
    write_stick(out.sticks, int(counters[rec.STICKS]), held.reported_start, t_hit,
                held.force_start, lam)
    counters[rec.STICKS] += 1
    if t_hit >= t_end and lam >= 0.0:
        return (base, Point(t_hit, point.gap, point.rate, point.step, point.leaving,
                            point.decisions), HELD)
    counters[rec.ENERGY_LOST] += project_to_stop(buf.eta, buf.deta, stop.phi,
                                                 stop.unit_velocity, flight.omega)
    base = set_flight_base(t_hit, buf.eta, buf.deta, buf.base_eta, buf.base_deta,
                           flight.forcing_omega)
    return base, Point(t_hit, 0.0, 0.0, flight.reset_step, True, 0), FLIGHT


@inline_kernel
def leave_contact(flight, stop, law, system, limits, buf, out, base, point, contact, t_hit, g):
    """A penalty contact ends at t_hit with penetration g (zero, or >= 0 at the end of the
    run): its record is written (start, entry and exit velocity and energy, impulse
    -K int g dt, duration, deepest penetration) and the state becomes the flight base.
    buf.z_trial holds the contact's coordinates at t_hit (contact_step's EXIT leaves them
    there; nothing between writes z_trial).

    Returns (base, point, phase, status): CONTACT when the run ends in contact, else FLIGHT."""
    eta = buf.eta
    deta = buf.deta
    flight_state(t_hit - base.t, base.phase, base.eta, base.deta, flight, eta, deta)
    stick_state(buf.z_trial, system, eta, deta)
    counters = out.counters
    if contact.start >= limits.t_record:
        impulse = -law.stiffness * stick_force_integral(contact.start, t_hit, buf.z_base,
                                                        buf.z_trial, system)
        write_record(out.impacts, int(counters[rec.RECORDED]), contact.start, contact.velocity,
                     dot(stop.phi, deta), contact.energy, modal_energy(eta, deta, flight.omega),
                     impulse, t_hit - contact.start, contact.deepest)
        counters[rec.RECORDED] += 1
    if t_hit >= limits.t_end and g >= 0.0:
        return (base, Point(t_hit, point.gap, point.rate, point.step, point.leaving,
                            point.decisions), CONTACT, st.OK)
    base = set_flight_base(t_hit, eta, deta, buf.base_eta, buf.base_deta, flight.forcing_omega)
    after = Point(t_hit, dot(stop.phi, eta) - 1.0, dot(stop.phi, deta), flight.reset_step, True,
                  point.decisions)
    if counters[rec.IMPACTS] >= limits.max_impacts:
        return base, after, FLIGHT, st.MAX_IMPACTS
    return base, after, FLIGHT, st.OK


@inline_kernel
def _copy(eta, deta, eta_out, deta_out):
    for j in range(eta.shape[0]):
        eta_out[j] = eta[j]
        deta_out[j] = deta[j]
