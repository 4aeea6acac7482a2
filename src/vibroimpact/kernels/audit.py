"""The energy audit of the ``exact`` driver: the work of the force and the energy dissipated by
damping over each segment, computed from the segment's start state alone -- never from the
change of energy, so the energy balance checks the propagation and the event logic.

A flight segment is integrated in closed form (``flight_audit``): each modal velocity is
Re(alpha e^{mu h} + gamma e^{i Omega h}) plus, near resonance or on a short segment, the
Duhamel terms J kept whole, and work and dissipation are sums of the integrals of
audit_forms.py.  On the stop (held or penalty contact), or with a mode so close to critical
damping that its two exponentials cancel, the segment is integrated by Gauss-Legendre
quadrature (``_segment_power``), which also serves the tests as the cross-check of the closed
form (``Quadrature.closed_form`` False: quadrature everywhere)."""

import math

import numpy as np

from ._jit import kernel
from .audit_forms import (E_ATOM, J_ATOM, PSI_MAX, RESONANT, forced_integral, h_phi1,
                          quadratic_integral)
from .exact_state import CONTACT, EXIT, HELD, RELEASE, Audit
from .flight import flight_state, forcing_phase
from .stick import stick_propagate, stick_state

NEAR_CRITICAL = 1e-2     # omega_d / omega below which a flight segment uses the quadrature


@kernel
def audit_segment(audit, t_hi, phase, base, t_stop, flight, system, quad, buf, steps_left):
    """Add the segment [audit.done, t_hi] that ends in ``phase`` to the audit; returns the new
    ``Audit``.

    Ending in RELEASE or EXIT (or the run ending while HELD or in CONTACT), the segment is on
    the stop since t_stop; else in flight from ``base``.  Its evaluations count against the
    steps left; a segment over that budget ends the audit (NaN work and dissipation) rather
    than the run."""
    on_stop = phase == RELEASE or phase == EXIT or phase == HELD or phase == CONTACT
    if not on_stop and quad.closed_form and _closed_form_applies(flight):
        if t_hi <= audit.done:
            return audit
        pw, pd = flight_audit(audit.done, t_hi, base, flight, buf)
        return Audit(True, t_hi, audit.evaluations, audit.work + pw, audit.damped + pd)
    pw, pd, evals = _segment_power(audit.done, t_hi, on_stop, base, t_stop, flight, system, quad,
                                   buf, steps_left - audit.evaluations)
    if evals < 0:
        return Audit(False, t_hi, audit.evaluations, math.nan, math.nan)
    return Audit(True, t_hi, audit.evaluations + evals, audit.work + pw, audit.damped + pd)


@kernel
def _closed_form_applies(flight):
    """Whether every mode is far enough from critical damping for the closed form."""
    for j in range(flight.omega.shape[0]):
        if not flight.omega_d[j] >= NEAR_CRITICAL * flight.omega[j]:
            return False
    return True


@kernel
def flight_audit(t_lo, t_hi, base, flight, buf):
    """(work, damped) over the flight segment [t_lo, t_hi] in closed form, from the state at
    t_lo (propagated from the flight base).

    Per mode, eta_j' = Re(A e^{mu h} + c1 J(mu, i Omega) + c2 J(conj mu, i Omega)) with
    mu = -a + i omega_d.  Where both J are far from resonance on this segment they are
    expanded, eta_j' = Re(alpha e^{mu h} + gamma e^{i Omega h}), and the integrals take the
    exponentials of the segment end, e^{mu H} and e^{i Omega H}, multiplied together
    (``_fast_mode``); otherwise the mode's atoms go through the general series
    (``_resonant_mode``)."""
    length = t_hi - t_lo
    eta = buf.scratch_eta
    deta = buf.scratch_deta
    flight_state(t_lo - base.t, base.phase, base.eta, base.deta, flight, eta, deta)
    omega_f = flight.forcing_omega
    phase = forcing_phase(omega_f, t_lo)
    e_w = complex(math.cos(omega_f * length), math.sin(omega_f * length))
    g_2w = h_phi1(2j * omega_f, e_w * e_w, length)
    inner = 0.0 + 0.0j         # sum_j b_j (...): work = Re(-i phase inner) / 2
    work = 0.0
    damped = 0.0
    for j in range(eta.shape[0]):
        a = flight.decay[j]
        wd = flight.omega_d[j]
        om = flight.omega[j]
        mu = complex(-a, wd)
        hom = complex(deta[j], (a * deta[j] + om * om * eta[j]) / wd)
        forced = flight.forced and flight.b[j] != 0.0
        c1 = 0.0j
        c2 = 0.0j
        if forced:
            scale = -0.5 * flight.b[j] / wd
            c1 = scale * phase * mu
            c2 = -scale * phase * mu.conjugate()
        if forced and (flight.dist1[j] * length < RESONANT or
                       flight.dist2[j] * length < RESONANT):
            pw, pd = _resonant_mode(j, hom, c1, c2, mu, phase, length, flight)
            work += pw
            damped += pd
            continue
        alpha = hom
        gamma = 0.0j
        if forced:
            k1 = c1 * flight.inv1[j]
            k2 = c2 * flight.inv2[j]
            alpha = hom + k1 + k2.conjugate()
            gamma = -(k1 + k2)
        e_mu = math.exp(-a * length) * complex(math.cos(wd * length), math.sin(wd * length))
        pw, pd = _fast_mode(alpha, gamma, mu, a, e_mu, e_w, g_2w, omega_f, forced, length)
        inner += flight.b[j] * pw
        damped += pd
    if flight.forced:
        work += 0.5 * (-1j * phase * inner).real
    return work, damped


@kernel
def _fast_mode(alpha, gamma, mu, a, e_mu, e_w, g_2w, omega_f, forced, length):
    """(work integrand's complex sum, dissipation) of one mode with velocity
    Re(alpha e^{mu h} + gamma e^{i Omega h}) on [0, H]:
    int sin . v = Re(-i phase [alpha G(mu + iW) + gamma G(2iW) + conj(alpha) G(conj mu + iW)
    + conj(gamma) H]) / 2 and 2a int v^2 = a Re(V^2 + V conj V) integrated, G(z) = int e^{zh}."""
    pw = 0.0j
    pd = 0.0
    if forced:
        g_mw = h_phi1(mu + 1j * omega_f, e_mu * e_w, length)
        g_bw = h_phi1(mu.conjugate() + 1j * omega_f, e_mu.conjugate() * e_w, length)
        pw = alpha * g_mw + gamma * g_2w + alpha.conjugate() * g_bw + gamma.conjugate() * length
    if a > 0.0:
        g_2mu = h_phi1(2.0 * mu, e_mu * e_mu, length)
        g_re = h_phi1(complex(-2.0 * a, 0.0), complex(abs(e_mu) ** 2, 0.0), length)
        acc = alpha * alpha * g_2mu + alpha * alpha.conjugate() * g_re
        if forced:
            acc += (2.0 * alpha * gamma * g_mw + gamma * gamma * g_2w
                    + 2.0 * alpha * gamma.conjugate() * g_bw.conjugate()
                    + gamma * gamma.conjugate() * length)
        pd = a * acc.real
    return pw, pd


@kernel
def _resonant_mode(j, hom, c1, c2, mu, phase, length, flight):
    """(work, dissipation) of mode j when a Duhamel term is near resonance on this segment:
    that term stays a J atom, the others are expanded into exponentials."""
    coef = np.zeros(5, dtype=np.complex128)
    kind = np.zeros(5, dtype=np.int64)
    lam = np.zeros(5, dtype=np.complex128)
    sig = np.zeros(5, dtype=np.complex128)
    psi = np.empty(PSI_MAX + 1, dtype=np.complex128)
    w = 1j * flight.forcing_omega
    coef[0] = hom
    lam[0] = mu
    lam[1] = mu.conjugate()
    lam[2] = w
    count = 3
    for c, rate, inv, dist in ((c1, mu, flight.inv1[j], flight.dist1[j]),
                               (c2, mu.conjugate(), flight.inv2[j], flight.dist2[j])):
        if dist * length < RESONANT:
            coef[count] = c
            kind[count] = J_ATOM
            lam[count] = rate
            sig[count] = w
            count += 1
        else:
            k = 0 if rate == mu else 1
            coef[k] += c * inv
            coef[2] -= c * inv
    work = flight.b[j] * forced_integral(coef, kind, lam, sig, count, phase,
                                         flight.forcing_omega, length, psi)
    damped = 0.0
    if flight.decay[j] > 0.0:
        damped = quadratic_integral(coef, kind, lam, sig, count, 2.0 * flight.decay[j], length,
                                    psi)
    return work, damped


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
