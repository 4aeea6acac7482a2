"""Tangent dynamics of the exact method: the Jacobian of the flow between two times, as a
post-pass over a run's recorded impacts.

The state is x = (eta, eta') over the simulated modes (2n).  Between impacts the flow is the
closed-form flight (flight.py), whose Jacobian is each mode's homogeneous 2x2 damped-oscillator
transition (the forcing does not enter it).  At an impact at t_k with normal n = (phi(x_i), 0)
(the gradient of the gap g = phi . eta - 1) the Jacobian jumps by the saltation matrix

    S = M + (f+ - M f-) n^T / (n^T f-),    n^T f- = v- = phi . eta'-,

M the impact map's Jacobian (impulse, Eq. 26: eta'+ = G eta'-, G = I - (1+R) phi phi^T/U;
collocation, Eq. 16: G the collocation matrix; positions unchanged) and f- / f+ the vector
field just before / after, forcing included.  A linear penalty contact has a continuous
vector field at g = 0 (the force K g vanishes there), so its entry and exit saltations are
the identity and the contact contributes its own transition: the contact system's complex
modes (stick.py) on the touching modes, flight on the others.

The state is re-propagated from the given start through the given event times (each a
flight base, so nothing accumulates) and checked against the stop at every event: a gap
further than ``gap`` from zero means the events are not those of this trajectory.
"""

import math
from collections import namedtuple

import numpy as np

from ._jit import kernel
from .flight import flight_state, forcing_phase
from .impact import IMPULSE, PENALTY, apply_impact
from .stick import stick_coordinates, stick_propagate, stick_state

TangentLaw = namedtuple("TangentLaw", ["code", "phi", "unit_velocity", "restitution",
                                       "collocation"])
"""The stop and its law as the tangent pass takes it: law code (impact.LAW_CODES), phi(x_i)
over the simulated modes, U (over all scene modes), R and the collocation matrix ((0, 0)
unless collocation)."""

TangentTolerances = namedtuple("TangentTolerances", ["gap", "velocity"])
"""gap: largest |g| accepted at a recorded event time (else GAP_MISMATCH); velocity: the
smallest impact velocity v- whose saltation (1/v- terms) is accepted (else GRAZING)."""

OK = 0
GRAZING = 1        # an impact at (near) zero velocity: the saltation is not defined
GAP_MISMATCH = 2   # the re-propagated state is not on the stop at a recorded event
NONFINITE = 3
NAMES = {OK: "ok", GRAZING: "grazing", GAP_MISMATCH: "gap_mismatch", NONFINITE: "nonfinite"}
MESSAGES = {
    OK: "",
    GRAZING: "an impact at (near) zero velocity: the saltation matrix (1/v- terms) is not defined",
    GAP_MISMATCH: "the re-propagated state is not on the stop at a recorded impact time",
    NONFINITE: "the Jacobian became non-finite",
}


@kernel
def flight_tangent(h, flight, jac):
    """jac <- T(h) jac, T the block-diagonal homogeneous flight transition (rows j, n + j)."""
    omega = flight.omega
    decay = flight.decay
    omega_d = flight.omega_d
    n = omega.shape[0]
    for j in range(n):
        a = decay[j]
        wd = omega_d[j]
        x = wd * h
        c = math.cos(x)
        s_over = h * (1.0 - x * x / 6.0) if abs(x) < 1e-4 else math.sin(x) / wd
        e = math.exp(-a * h) if a > 0.0 else 1.0
        t11 = e * (c + a * s_over)
        t12 = e * s_over
        t21 = -e * omega[j] * omega[j] * s_over
        t22 = e * (c - a * s_over)
        for k in range(jac.shape[1]):
            p = jac[j, k]
            q = jac[n + j, k]
            jac[j, k] = t11 * p + t12 * q
            jac[n + j, k] = t21 * p + t22 * q


@kernel
def _acceleration(t, eta, deta, flight, out):
    omega = flight.omega
    s = math.sin(flight.forcing_omega * t) if flight.forced else 0.0
    for j in range(omega.shape[0]):
        out[j] = (-2.0 * flight.decay[j] * deta[j] - omega[j] * omega[j] * eta[j]
                  + flight.b[j] * s)


@kernel
def _velocity_map(law, rows, work):
    """rows <- G rows (each column of the (n, k) block ``rows``), G the impact map's velocity
    Jacobian."""
    n = rows.shape[0]
    if law.code == IMPULSE:     # G = I - (1 + R) phi phi^T / U
        scale = (1.0 + law.restitution) / law.unit_velocity
        for k in range(rows.shape[1]):
            acc = 0.0
            for j in range(n):
                acc += law.phi[j] * rows[j, k]
            for j in range(n):
                rows[j, k] -= scale * acc * law.phi[j]
        return
    colloc = law.collocation
    for k in range(rows.shape[1]):
        for r in range(n):
            acc = 0.0
            for c in range(n):
                acc += colloc[r, c] * rows[c, k]
            work[r] = acc
        for r in range(n):
            rows[r, k] = work[r]


@kernel
def impact_tangent(t, eta, deta_minus, deta_plus, flight, law, jac, work):
    """jac <- S jac at an impact at t (state eta, velocities before/after); work: (3, n)."""
    n = eta.shape[0]
    phi = law.phi
    acc_m = work[0]
    acc_p = work[1]
    _acceleration(t, eta, deta_minus, flight, acc_m)
    _acceleration(t, eta, deta_plus, flight, acc_p)
    v_minus = 0.0
    for j in range(n):
        v_minus += phi[j] * deta_minus[j]
    # f+ - M f- = (eta'+ - eta'-, a+ - G a-)
    ga = np.empty((n, 1))
    for j in range(n):
        ga[j, 0] = acc_m[j]
    _velocity_map(law, ga, work[2])
    ncols = jac.shape[1]
    r = np.empty(ncols)
    for k in range(ncols):
        acc = 0.0
        for j in range(n):
            acc += phi[j] * jac[j, k]
        r[k] = acc / v_minus
    _velocity_map(law, jac[n:], work[2])
    for j in range(n):
        w_pos = deta_plus[j] - deta_minus[j]
        w_vel = acc_p[j] - ga[j, 0]
        for k in range(ncols):
            jac[j, k] += w_pos * r[k]
            jac[n + j, k] += w_vel * r[k]


@kernel
def contact_tangent(h, flight, system, jac):
    """jac <- Phi(h) jac over a linear penalty contact of duration h: the contact system's
    homogeneous transition Re(V e^{d h} V^-1) on the touching modes (in their coordinates
    s = (Q^T eta, Q^T eta')), flight on the others."""
    n = flight.omega.shape[0]
    basis = system.basis
    touching = system.touching
    m = basis.shape[1]
    v = system.v
    vinv = system.vinv
    d = system.d
    r = d.shape[0]
    phis = np.zeros((2 * m, 2 * m))
    for k in range(r):
        e = np.exp(d[k] * h)
        for a in range(2 * m):
            va = v[a, k] * e
            for b in range(2 * m):
                phis[a, b] += (va * vinv[k, b]).real
    # the touching rows in s-coordinates: s = B^T x, B = blockdiag(Q, Q) on the touching modes
    ncols = jac.shape[1]
    s = np.zeros((2 * m, ncols))
    for a in range(m):
        for j in range(n):
            if touching[j] != 0.0:
                for k in range(ncols):
                    s[a, k] += basis[j, a] * jac[j, k]
                    s[m + a, k] += basis[j, a] * jac[n + j, k]
    s2 = phis @ s
    free = jac.copy()
    flight_tangent(h, flight, free)
    for j in range(n):
        if touching[j] != 0.0:
            for k in range(ncols):
                pe = 0.0
                pv = 0.0
                for a in range(m):
                    pe += basis[j, a] * s2[a, k]
                    pv += basis[j, a] * s2[m + a, k]
                jac[j, k] = pe
                jac[n + j, k] = pv
        else:
            for k in range(ncols):
                jac[j, k] = free[j, k]
                jac[n + j, k] = free[n + j, k]


@kernel
def _gap(phi, eta):
    g = -1.0
    for j in range(phi.shape[0]):
        g += phi[j] * eta[j]
    return g


@kernel
def tangent_run(flight, law, system, tol, t0, t1, eta, deta, events, jac, bases):
    """Propagate (eta, deta) from t0 to t1 through the events and jac <- D(flow) jac.

    ``events`` (m, 2): event time and contact duration (0 for an impact; penalty: the
    contact's duration) in (t0, t1].  Writes ``bases`` (m + 1, 1 + 2n): time and state at the
    start of each flight (t0, then after each event).  (eta, deta) end at t1.  Returns a
    status code (OK, GRAZING, GAP_MISMATCH, NONFINITE).
    """
    n = eta.shape[0]
    e1 = np.empty(n)
    d1 = np.empty(n)
    d_plus = np.empty(n)
    work = np.zeros((3, n))
    z0 = np.zeros(system.d.shape[0], dtype=np.complex128)
    z1 = np.zeros(system.d.shape[0], dtype=np.complex128)
    t = t0
    m = events.shape[0]
    for i in range(m + 1):
        bases[i, 0] = t
        bases[i, 1:n + 1] = eta
        bases[i, n + 1:] = deta
        t_next = events[i, 0] if i < m else t1
        h = t_next - t
        flight_state(h, forcing_phase(flight.forcing_omega, t), eta, deta, flight, e1, d1)
        flight_tangent(h, flight, jac)
        eta[:] = e1
        deta[:] = d1
        t = t_next
        if i == m:
            break
        if abs(_gap(law.phi, eta)) > tol.gap:
            return GAP_MISMATCH
        v_minus = 0.0
        for j in range(n):
            v_minus += law.phi[j] * deta[j]
        if not v_minus > tol.velocity:
            return GRAZING
        if law.code == PENALTY:
            duration = events[i, 1]
            stick_coordinates(eta, deta, system, z0)
            stick_propagate(duration, t, z0, system, z1)
            flight_state(duration, forcing_phase(flight.forcing_omega, t), eta, deta, flight,
                         e1, d1)
            stick_state(z1, system, e1, d1)
            contact_tangent(duration, flight, system, jac)
            eta[:] = e1
            deta[:] = d1
            t += duration
            if abs(_gap(law.phi, eta)) > tol.gap:
                return GAP_MISMATCH
        else:
            d_plus[:] = deta
            apply_impact(law.code, d_plus, law.phi, law.unit_velocity, law.restitution,
                         law.collocation, work[2], v_minus)
            impact_tangent(t, eta, deta, d_plus, flight, law, jac, work)
            deta[:] = d_plus
    for a in range(jac.shape[0]):
        for k in range(jac.shape[1]):
            if not math.isfinite(jac[a, k]):
                return NONFINITE
    return OK


@kernel
def flight_gaps(flight, phi, t0, eta0, deta0, times, out):
    """g = phi . eta - 1 at ``times`` of the flight that starts at (eta0, deta0) at t0."""
    n = eta0.shape[0]
    e = np.empty(n)
    d = np.empty(n)
    ph0 = forcing_phase(flight.forcing_omega, t0)
    for i in range(times.shape[0]):
        flight_state(times[i] - t0, ph0, eta0, deta0, flight, e, d)
        out[i] = _gap(phi, e)


@kernel
def tangent_periods(flight, law, system, tol, t_first, period, states, events, vector, logs):
    """Carry one tangent vector over consecutive forcing periods, renormalised each period.

    Period i starts from the run's own state ``states[i]`` (eta then eta') at
    t_first + i period, so re-propagation errors never accumulate; ``events`` (m, 2) as in
    ``tangent_run``, sorted, over all periods.  ``vector`` (2n, 1) is updated in place
    (unit norm); logs[i] = ln of its growth over period i.  Returns a status code.
    """
    n = states.shape[1] // 2
    m = events.shape[0]
    first = 0
    eta = np.empty(n)
    deta = np.empty(n)
    for i in range(states.shape[0] - 1):
        t0 = t_first + i * period
        t1 = t0 + period
        while first < m and events[first, 0] <= t0:
            first += 1
        last = first
        while last < m and events[last, 0] <= t1:
            last += 1
        eta[:] = states[i, :n]
        deta[:] = states[i, n:]
        bases = np.empty((last - first + 1, 1 + 2 * n))
        code = tangent_run(flight, law, system, tol, t0, t1, eta, deta, events[first:last],
                           vector, bases)
        if code != OK:
            return code
        size = 0.0
        for a in range(2 * n):
            size += vector[a, 0] * vector[a, 0]
        size = math.sqrt(size)
        if not (size > 0.0 and math.isfinite(size)):
            return NONFINITE
        logs[i] = math.log(size)
        for a in range(2 * n):
            vector[a, 0] /= size
        first = last
    return OK
