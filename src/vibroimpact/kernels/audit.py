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
from collections import namedtuple

import numpy as np

from ._jit import inline_kernel, kernel
from .audit_forms import (E_ATOM, J_ATOM, PSI_MAX, RESONANT, exp_dd, forced_integral, h_phi1,
                          h_phi1_inv, pair_integral, quadratic_integral)
from .exact_state import CONTACT, EXIT, HELD, RELEASE, Audit
from .flight import flight_state, forcing_phase
from .stick import stick_propagate, stick_state

NEAR_CRITICAL = 1e-2     # omega_d / omega below which a flight segment uses the quadrature
MAX_MODE_CONDITION = 1e3  # max_k |V e_k|_1 |e_k V^-1|_1 above which the stop uses the quadrature

Atoms = namedtuple("Atoms", ["coef", "kind", "lam", "sig", "owner"])
"""The stop audit's mode-specific atoms: coefficient, kind (E or J), rates l and s, and the
stop mode k whose coordinate z_k they make up."""

TAYLOR_RADIUS = 0.5      # (omega + Omega + a) H below which a near-resonant mode uses Taylor
TAYLOR_TERMS = 17        # 0.5^17 / 17! < 1e-19
_INVERSE = 1.0 / np.arange(1.0, 2.0 * TAYLOR_TERMS)      # _INVERSE[k] = 1 / (k + 1)

AuditTables = namedtuple("AuditTables", ["flight", "free", "stop"])
"""The closed-form audit's per-call constants (``audit_tables``): ``flight`` the per-mode
constants of ``flight_audit`` (no columns: quadrature), ``free`` the same with the touching
modes' force and damping zeroed (the modes that fly on while the beam is on the stop), ``stop``
the touching modes' work vector and dissipation matrices in the stop system's modes (no
columns: quadrature on the stop)."""


@inline_kernel
def audit_to(audit, t_hi, phase, base, t_stop, flight, system, quad, buf, steps_left, tables):
    """Add the segment [audit.done, t_hi] that ends in ``phase`` to the audit; returns the new
    ``Audit``.  A flight segment from the flight base goes straight to the closed form (a call
    with few, small arguments: passing the driver's named tuples costs more than the
    integrals); every other segment to ``audit_segment``."""
    on_stop = phase == RELEASE or phase == EXIT or phase == HELD or phase == CONTACT
    if (not on_stop and audit.done == base.t and quad.closed_form
            and tables.flight.shape[1] == flight.omega.shape[0]):
        if t_hi <= audit.done:
            return audit
        pw, pd = flight_audit(t_hi - base.t, base.phase, base.eta, base.deta, tables.flight,
                              flight.forcing_omega, flight.forced)
        return Audit(True, t_hi, audit.evaluations, audit.work + pw, audit.damped + pd)
    return audit_segment(audit, t_hi, phase, base, t_stop, flight, system, quad, buf,
                         steps_left, tables)


@kernel
def audit_segment(audit, t_hi, phase, base, t_stop, flight, system, quad, buf, steps_left,
                  tables):
    """``audit_to`` for any segment, in closed form from the state at its start where
    ``quad.closed_form`` and the tables (``audit_tables``) allow it: in flight
    (``flight_audit``) or on the stop (``stop_audit``); else by quadrature.

    Ending in RELEASE or EXIT (or the run ending while HELD or in CONTACT), the segment is on
    the stop since t_stop; else in flight from ``base``.  The quadrature's evaluations count
    against the steps left; a segment over that budget ends the audit (NaN work and
    dissipation) rather than the run."""
    on_stop = phase == RELEASE or phase == EXIT or phase == HELD or phase == CONTACT
    t_lo = audit.done
    closed = quad.closed_form and tables.flight.shape[1] == flight.omega.shape[0]
    if on_stop:
        closed = closed and tables.stop.shape[1] == system.d.shape[0]
    if closed:
        if t_hi <= t_lo:
            return audit
        eta = buf.scratch_eta
        deta = buf.scratch_deta
        flight_state(t_lo - base.t, base.phase, base.eta, base.deta, flight, eta, deta)
        phase_lo = forcing_phase(flight.forcing_omega, t_lo)
        if on_stop:
            pw, pd = flight_audit(t_hi - t_lo, phase_lo, eta, deta, tables.free,
                                  flight.forcing_omega, flight.forced)
            z = buf.z_scratch
            stick_propagate(t_lo - t_stop, t_stop, buf.z_base, system, z)
            sw, sd = stop_audit(t_hi - t_lo, phase_lo, z, system, tables.stop)
            pw += sw
            pd += sd
        else:
            pw, pd = flight_audit(t_hi - t_lo, phase_lo, eta, deta, tables.flight,
                                  flight.forcing_omega, flight.forced)
        return Audit(True, t_hi, audit.evaluations, audit.work + pw, audit.damped + pd)
    pw, pd, evals = _segment_power(t_lo, t_hi, on_stop, base, t_stop, flight, system, quad,
                                   buf, steps_left - audit.evaluations)
    if evals < 0:
        return Audit(False, t_hi, audit.evaluations, math.nan, math.nan)
    return Audit(True, t_hi, audit.evaluations + evals, audit.work + pw, audit.damped + pd)


AUDIT_ROWS = 10   # flight_table rows: omega, a, omega_d, b, inv1, inv2, dist1, dist2 (Flight's),
                  # 1/(2 mu), 1/(-2a) (0 undamped)


@kernel
def audit_tables(flight, system, quad):
    """The ``AuditTables`` of a call; without an audit (``quad`` None) tables with no columns,
    and none of the tables' code compiled (the test of the argument is pruned by type)."""
    if quad is None:
        return AuditTables(np.zeros((AUDIT_ROWS, 0), dtype=np.complex128),
                           np.zeros((AUDIT_ROWS, 0), dtype=np.complex128),
                           np.zeros((1, 0), dtype=np.complex128))
    table = flight_table(flight)
    free = table.copy()
    for j in range(free.shape[1]):
        if system.touching[j] != 0.0:
            free[1, j] = 0.0
            free[3, j] = 0.0
    return AuditTables(table, free, _stop_table(flight, system))


@kernel
def flight_table(flight):
    """The per-mode constants of ``flight_audit`` as one complex (AUDIT_ROWS, n) array (one
    array to pass, not eight); no columns where a mode is so close to critical damping
    (omega_d < NEAR_CRITICAL omega) that its two exponentials cancel: quadrature then."""
    n = flight.omega.shape[0]
    for j in range(n):
        if not flight.omega_d[j] >= NEAR_CRITICAL * flight.omega[j]:
            return np.zeros((AUDIT_ROWS, 0), dtype=np.complex128)
    table = np.empty((AUDIT_ROWS, n), dtype=np.complex128)
    for j in range(n):
        table[0, j] = flight.omega[j]
        table[1, j] = flight.decay[j]
        table[2, j] = flight.omega_d[j]
        table[3, j] = flight.b[j]
        table[4, j] = flight.inv1[j]
        table[5, j] = flight.inv2[j]
        table[6, j] = flight.dist1[j]
        table[7, j] = flight.dist2[j]
        mu = complex(-flight.decay[j], flight.omega_d[j])
        table[8, j] = 1.0 / (2.0 * mu)
        table[9, j] = -0.5 / flight.decay[j] if flight.decay[j] > 0.0 else 0.0
    return table


@kernel
def _stop_table(flight, system):
    """Row 0: w_k = sum_j b_j W_jk; rows 1..r: D1_kl = sum_j 2 a_j W_jk W_jl; rows r+1..2r:
    D2_kl = sum_j 2 a_j W_jk conj(W_jl), where eta_j' = Re(sum_k W_jk z_k) on the touching
    modes (W = Q V[m:, :]).  No columns where V is so ill conditioned that the products of
    its modes would cancel beyond what the quadrature of their sum loses."""
    v = system.v
    vinv = system.vinv
    basis = system.basis
    r = system.d.shape[0]
    m = basis.shape[1]
    n = basis.shape[0]
    for k in range(r):
        if np.sum(np.abs(v[:, k])) * np.sum(np.abs(vinv[k, :])) > MAX_MODE_CONDITION:
            return np.zeros((1, 0), dtype=np.complex128)
    w = np.zeros((n, r), dtype=np.complex128)
    for j in range(n):
        if system.touching[j] != 0.0:
            for k in range(r):
                acc = 0.0j
                for q in range(m):
                    acc += basis[j, q] * v[m + q, k]
                w[j, k] = acc
    table = np.zeros((2 * r + 1, r), dtype=np.complex128)
    for j in range(n):
        weight = 2.0 * flight.decay[j]
        for k in range(r):
            if flight.forced:
                table[0, k] += flight.b[j] * w[j, k]
            for q in range(r):
                table[1 + k, q] += weight * w[j, k] * w[j, q]
                table[1 + r + k, q] += weight * w[j, k] * w[j, q].conjugate()
    return table


@kernel
def stop_audit(length, phase, z0, system, table):
    """(work, damped) of the touching modes over a segment on the stop of the given length,
    from the stop coordinates z0 at its start (forcing phase ``phase`` there).

    z_k(h) = e^{d_k h} z0_k + g0_k J(d_k, 0) + g1_k (phase J(d_k, iW) - conj(phase) J(d_k, -iW))
    / 2i.  Duhamel terms far from resonance are expanded: their e^{d_k h} parts join the
    mode's exponential, the rest the three shared atoms E(0), E(iW), E(-iW) (coefficient
    vectors ``shared`` over the modes); the others stay J atoms of their mode."""
    r = system.d.shape[0]
    w = 1j * system.forcing_omega
    consts = system.duhamel
    coef = np.zeros(4 * r + 3, dtype=np.complex128)
    kind = np.zeros(4 * r + 3, dtype=np.int64)
    lam = np.zeros(4 * r + 3, dtype=np.complex128)
    sig = np.zeros(4 * r + 3, dtype=np.complex128)
    owner = np.zeros(4 * r + 3, dtype=np.int64)
    shared = np.zeros((3, r), dtype=np.complex128)
    rates = np.array([0.0j, w, -w])
    count = 0
    for k in range(r):
        d = system.d[k]
        alpha = z0[k]
        sources = np.zeros(3, dtype=np.complex128)
        sources[0] = system.g0[k]
        if system.forced:
            sources[1] = system.g1[k] * phase / 2j
            sources[2] = -system.g1[k] * phase.conjugate() / 2j
        for s in range(3):
            if sources[s] == 0.0:
                continue
            if consts[2 * s + 1, k].real * length < RESONANT:
                coef[count], kind[count], lam[count], sig[count] = sources[s], J_ATOM, d, rates[s]
                owner[count] = k
                count += 1
            else:
                part = sources[s] * consts[2 * s, k]      # 1 / (d - rate)
                alpha += part
                shared[s, k] -= part
        coef[count], kind[count], lam[count], owner[count] = alpha, E_ATOM, d, k
        count += 1
    psi = np.empty(PSI_MAX + 1, dtype=np.complex128)
    atoms = Atoms(coef, kind, lam, sig, owner)
    work = 0.0
    if system.forced:
        work = _stop_work(atoms, count, shared, rates, table, phase, system.forcing_omega,
                          length, psi)
    return work, _stop_damping(atoms, count, shared, rates, table, length, psi)


@kernel
def _stop_work(atoms, count, shared, rates, table, phase, omega, length, psi):
    """int sin(W t) Re(sum_k w_k z_k): the atoms with their coefficients times w."""
    coef, kind, lam, sig, owner = atoms
    r = shared.shape[1]
    total = count + 3
    c = np.zeros(total, dtype=np.complex128)
    kd = np.zeros(total, dtype=np.int64)
    lm = np.zeros(total, dtype=np.complex128)
    sg = np.zeros(total, dtype=np.complex128)
    for a in range(count):
        c[a], kd[a], lm[a], sg[a] = table[0, owner[a]] * coef[a], kind[a], lam[a], sig[a]
    for s in range(3):
        acc = 0.0j
        for k in range(r):
            acc += table[0, k] * shared[s, k]
        c[count + s], kd[count + s], lm[count + s] = acc, E_ATOM, rates[s]
    return forced_integral(c, kd, lm, sg, total, phase, omega, length, psi)


@kernel
def _stop_damping(atoms, count, shared, rates, table, length, psi):
    """sum_j 2 a_j int (Re sum_k W_jk z_k)^2 = (1/2) Re sum_{k,l} [D1_kl int z_k z_l
    + D2_kl int z_k conj(z_l)], by atom pairs: a mode's own atoms, its atoms against the
    shared ones (twice: both orders give the same real part), shared against shared."""
    coef, kind, lam, sig, owner = atoms
    r = shared.shape[1]
    d1 = table[1:1 + r]
    d2 = table[1 + r:1 + 2 * r]
    if np.all(d1 == 0.0):
        return 0.0
    total = 0.0
    for a in range(count):
        k = owner[a]
        for b in range(count):
            q = owner[b]
            same = pair_integral(kind[a], lam[a], sig[a], kind[b], lam[b], sig[b], length, psi)
            cross = pair_integral(kind[a], lam[a], sig[a], kind[b], lam[b].conjugate(),
                                  sig[b].conjugate(), length, psi)
            total += (d1[k, q] * coef[a] * coef[b] * same
                      + d2[k, q] * coef[a] * coef[b].conjugate() * cross).real
        for s in range(3):
            v1 = 0.0j
            v2 = 0.0j
            for q in range(r):
                v1 += d1[k, q] * shared[s, q]
                v2 += d2[k, q] * shared[s, q].conjugate()
            same = pair_integral(kind[a], lam[a], sig[a], E_ATOM, rates[s], rates[s], length,
                                 psi)
            cross = pair_integral(kind[a], lam[a], sig[a], E_ATOM, rates[s].conjugate(),
                                  rates[s].conjugate(), length, psi)
            total += 2.0 * (coef[a] * (v1 * same + v2 * cross)).real
    for s in range(3):
        for s2 in range(3):
            q1 = 0.0j
            q2 = 0.0j
            for k in range(r):
                for q in range(r):
                    q1 += shared[s, k] * d1[k, q] * shared[s2, q]
                    q2 += shared[s, k] * d2[k, q] * shared[s2, q].conjugate()
            z1 = rates[s] + rates[s2]
            z2 = rates[s] + rates[s2].conjugate()
            total += (q1 * h_phi1(z1, np.exp(z1 * length), length)
                      + q2 * h_phi1(z2, np.exp(z2 * length), length)).real
    return 0.5 * total


@kernel
def flight_audit(length, phase, eta, deta, table, omega_f, forced_beam):
    """(work, damped) over a flight segment of the given length in closed form, from the
    state (eta, eta') at its start and the forcing phase e^{i Omega t0} there.

    Per mode, eta_j' = Re(A e^{mu h} + c1 J(mu, i Omega) + c2 J(conj mu, i Omega)) with
    mu = -a + i omega_d.  A Duhamel term far from resonance on this segment (|d| H >=
    RESONANT, d = mu - i Omega or conj mu - i Omega) is expanded into its exponentials, so that
    eta_j' = Re(alpha e^{mu h} + gamma e^{i Omega h}) plus the J kept whole; the integrals of
    exponentials take e^{mu H} and e^{i Omega H} multiplied together."""
    w = 1j * omega_f
    e_w = complex(math.cos(omega_f * length), math.sin(omega_f * length))
    # 1 / (2 i Omega) = -i / (2 Omega): no complex division
    g_2w = h_phi1_inv(2.0 * w, e_w * e_w, complex(0.0, -0.5 / omega_f) if omega_f > 0.0
                      else 0.0j, 2.0 * omega_f, length)
    inner = 0.0 + 0.0j         # sum_j b_j (...): work = Re(-i phase inner) / 2
    work_short = 0.0           # from the modes taken by their Taylor series
    damped = 0.0
    for j in range(eta.shape[0]):
        a = table[1, j].real
        wd = table[2, j].real
        om = table[0, j].real
        b = table[3, j].real
        inv1 = table[4, j]
        inv2 = table[5, j]
        dist1 = table[6, j].real
        dist2 = table[7, j].real
        mu = complex(-a, wd)
        mub = mu.conjugate()
        alpha = complex(deta[j], (a * deta[j] + om * om * eta[j]) / wd)
        gamma = 0.0j
        c1 = 0.0j
        c2 = 0.0j
        forced = forced_beam and b != 0.0
        if forced:
            scale = -0.5 * b / wd
            c1 = scale * phase * mu
            c2 = -scale * phase * mub
        res1 = forced and dist1 * length < RESONANT
        res2 = forced and dist2 * length < RESONANT
        if forced and not res1:
            k1 = c1 * inv1
            alpha += k1
            gamma -= k1
        if forced and not res2:
            k2 = c2 * inv2
            alpha += k2.conjugate()
            gamma -= k2
        if (res1 or res2) and (om + omega_f + a) * length <= TAYLOR_RADIUS:
            pw, pd = _short_mode(eta[j], deta[j], a, om, b, phase, omega_f, length)
            work_short += pw
            damped += pd
            continue
        e_mu = complex(math.cos(wd * length), math.sin(wd * length))
        if a > 0.0:
            e_mu *= math.exp(-a * length)
        # 1/(mu + iW) = conj(inv2), 1/(conj mu + iW) = conj(inv1): no division here
        g_mw = h_phi1_inv(mu + w, e_mu * e_w, inv2.conjugate(), dist2, length)
        g_bw = h_phi1_inv(mub + w, e_mu.conjugate() * e_w, inv1.conjugate(), dist1, length)
        if forced:
            # int e^{i W h} against each atom and its conjugate; J(l, s) conj is J(conj l, -s)
            pw = (alpha * g_mw + gamma * g_2w + alpha.conjugate() * g_bw
                  + gamma.conjugate() * length)
            hh = length * length
            if res1:
                pw += hh * (c1 * exp_dd(2.0 * w, mu - w, length)
                            + c1.conjugate() * exp_dd(0.0j, mub + w, length))
            if res2:
                pw += hh * (c2 * exp_dd(2.0 * w, mub - w, length)
                            + c2.conjugate() * exp_dd(0.0j, mu + w, length))
            inner += b * pw
        if a > 0.0:
            if res1 or res2:
                damped += _resonant_damping(alpha, gamma, c1, c2, res1, res2, mu, w, a, length)
            else:
                g_2mu = h_phi1_inv(2.0 * mu, e_mu * e_mu, table[8, j], 2.0 * abs(mu), length)
                g_re = h_phi1_inv(complex(-2.0 * a, 0.0), complex(abs(e_mu) ** 2, 0.0),
                                  table[9, j], 2.0 * a, length)
                damped += _fast_damping(alpha, gamma, a, g_2mu, g_re, g_mw, g_bw, g_2w, length)
    if not forced_beam:
        return 0.0, damped
    return 0.5 * (-1j * phase * inner).real + work_short, damped


@kernel
def _short_mode(e0, v0, a, om, b, phase, omega_f, length):
    """(work, damped) of one mode on a segment short against all its rates ((omega + Omega
    + a) H <= TAYLOR_RADIUS, where near-resonant Duhamel terms would need the long series):
    the Taylor series of eta' and of the force in h / H from the equation of motion,
    eta'' = -2a eta' - omega^2 eta + b sin(Omega (t0 + h)), integrated term by term."""
    vel = np.empty(TAYLOR_TERMS)
    force = np.empty(TAYLOR_TERMS)
    p = phase                  # phase (i Omega H)^k / k!: Im is sin's k-th coefficient
    step = 1j * omega_f * length
    eta_k = e0
    vel_k = v0
    for k in range(TAYLOR_TERMS):
        vel[k] = vel_k
        force[k] = p.imag
        # products with 1/(k + 1), not divisions: these are dependent chains
        eta_next = length * vel_k * _INVERSE[k]
        vel_k = length * (-2.0 * a * vel_k - om * om * eta_k + b * force[k]) * _INVERSE[k]
        eta_k = eta_next
        p = p * (step * _INVERSE[k])
    work = 0.0
    damped = 0.0
    for k in range(TAYLOR_TERMS):
        for q in range(TAYLOR_TERMS):
            inv = _INVERSE[k + q]
            work += force[k] * vel[q] * inv
            damped += vel[k] * vel[q] * inv
    return b * length * work, 2.0 * a * length * damped


@inline_kernel
def _fast_damping(alpha, gamma, a, g_2mu, g_re, g_mw, g_bw, g_2w, length):
    """2a int v^2 for v = Re(V), V = alpha e^{mu h} + gamma e^{i W h}: a Re(int V^2 + V conj V),
    with G(z) = int_0^H e^{zh} given for 2 mu, -2a, mu + iW (g_mw), conj mu + iW (g_bw) and
    2iW (g_2w)."""
    acc = (alpha * alpha * g_2mu + 2.0 * alpha * gamma * g_mw + gamma * gamma * g_2w
           + alpha * alpha.conjugate() * g_re + 2.0 * alpha * gamma.conjugate() * g_bw.conjugate()
           + gamma * gamma.conjugate() * length)
    return a * acc.real


@kernel
def _resonant_damping(alpha, gamma, c1, c2, res1, res2, mu, w, a, length):
    """2a int v^2 for v = Re(alpha e^{mu h} + gamma e^{i W h} + c1 J(mu, iW) + c2 J(conj mu, iW))
    with the J kept whole where resonant (res1, res2): the general atom integrals."""
    coef = np.zeros(4, dtype=np.complex128)
    kind = np.zeros(4, dtype=np.int64)
    lam = np.zeros(4, dtype=np.complex128)
    sig = np.zeros(4, dtype=np.complex128)
    psi = np.empty(PSI_MAX + 1, dtype=np.complex128)
    coef[0] = alpha
    lam[0] = mu
    coef[1] = gamma
    lam[1] = w
    count = 2
    if res1:
        coef[count], kind[count], lam[count], sig[count] = c1, J_ATOM, mu, w
        count += 1
    if res2:
        coef[count], kind[count], lam[count], sig[count] = c2, J_ATOM, mu.conjugate(), w
        count += 1
    return quadratic_integral(coef, kind, lam, sig, count, 2.0 * a, length, psi)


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
