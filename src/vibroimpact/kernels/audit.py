"""The energy audit of the ``exact`` driver: the work of the force and the energy dissipated by
damping, integrated by Gauss-Legendre quadrature over each segment (flight or on the stop)
independently of the closed-form propagation, so the energy balance checks it."""

import math

from ._jit import kernel
from .exact_state import CONTACT, EXIT, HELD, RELEASE, Audit
from .flight import flight_state
from .stick import stick_propagate, stick_state


@kernel
def audit_segment(audit, t_hi, phase, base, t_stop, flight, system, quad, buf, steps_left):
    """Add the segment [audit.done, t_hi] that ends in ``phase`` to the audit; returns the new
    ``Audit``.

    Ending in RELEASE or EXIT (or the run ending while HELD or in CONTACT), the segment is on
    the stop since t_stop; else in flight from ``base``.  Its evaluations count against the
    steps left; a segment over that budget ends the audit (NaN work and dissipation) rather
    than the run."""
    on_stop = phase == RELEASE or phase == EXIT or phase == HELD or phase == CONTACT
    pw, pd, evals = _segment_power(audit.done, t_hi, on_stop, base, t_stop, flight, system, quad,
                                   buf, steps_left - audit.evaluations)
    if evals < 0:
        return Audit(False, t_hi, audit.evaluations, math.nan, math.nan)
    return Audit(True, t_hi, audit.evaluations + evals, audit.work + pw, audit.damped + pd)


@kernel
def _quadrature_plan(bandwidth, length, n_max):
    """(pieces, nodes per piece) for Gauss-Legendre on an integrand of the given bandwidth:
    about 0.9 nodes per radian plus 10 keeps the error near 1e-16 (GL converges like
    (e w L / 8n)^2n for e^{i w t})."""
    need = 0.9 * bandwidth * length + 10.0
    pieces = int(math.ceil(need / n_max))
    nodes = min(n_max, int(math.ceil(need / pieces)))
    return pieces, nodes


@kernel
def _segment_power(t_lo, t_hi, on_stop, base, t_stop, flight, system, quad, buf, budget):
    """Work of the force and energy dissipated by damping over [t_lo, t_hi], in flight (from
    the flight base) or on the stop (the contact force does no work: the beam is still at
    x_i).

    Returns (work, damped, evaluations); evaluations = -1 (nothing integrated) when the
    quadrature would need more than ``budget`` evaluations (a huge forcing frequency or
    horizon): the caller then gives up the audit rather than the run."""
    b = flight.b
    decay = flight.decay
    forcing_omega = flight.forcing_omega
    forced = flight.forced
    gl_x = quad.nodes
    gl_w = quad.weights
    bandwidth = flight.bandwidth
    ec = buf.scratch_eta
    dc = buf.scratch_deta
    z_base = buf.z_base
    zs = buf.z_scratch
    work = 0.0
    damped = 0.0
    if t_hi <= t_lo:
        return work, damped, 0
    need = 0.9 * bandwidth * (t_hi - t_lo) + 10.0
    if not need <= budget:
        return work, damped, -1
    pieces, nodes = _quadrature_plan(bandwidth, t_hi - t_lo, gl_x.shape[0])
    width = (t_hi - t_lo) / pieces
    for p in range(pieces):
        for q in range(nodes):
            t = t_lo + width * (p + gl_x[nodes - 1, q])
            w = width * gl_w[nodes - 1, q]
            # the state at t (exact_state.on_stop_state, spelled out: no call in this loop)
            flight_state(t - base.t, base.phase, base.eta, base.deta, flight, ec, dc)
            if on_stop:
                stick_propagate(t - t_stop, t_stop, z_base, system, zs)
                stick_state(zs, system, ec, dc)
            pw = 0.0
            pd = 0.0
            for j in range(dc.shape[0]):
                pw += b[j] * dc[j]
                pd += 2.0 * decay[j] * dc[j] * dc[j]
            if forced:
                work += w * pw * math.sin(forcing_omega * t)
            damped += w * pd
    return work, damped, pieces * nodes
