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

Sticking (impulse and collocation laws) is the complete-chattering limit map as the engine
takes it (stop_events.py): at the impact where the engine decides to hold the beam (the
chatter rule ``decisions.holds_after_impact``, or back on the stop within one certified step
of it) the state after the map is put on the stop (``project_to_stop``: eta'+ <- P eta'+,
P = I - phi phi^T / U) and the held phase starts *at that impact's time* t_k, from that state;
the accumulation point is only reported (``stick_start``), the dynamics never uses it.  So

  * the entry is the impact's saltation with the velocity map P G instead of G and f+ the
    vector field at the projected state: S = M + (f+ - M f-) n^T / v-.  The held phase that
    follows annihilates every component along (phi, 0) and (0, phi) -- these are the
    constrained directions, the gap and gap rate at x_i, collapsed -- so S's correction is
    taken without them; what is left of (f+ - M f-) / v- has no 1/v- part for the impulse law
    (P (G - I) = 0, a+ - a- = -2 zeta omega (eta'+ - eta'-) is O(v-)): the chatter limit is
    smooth, as Nordmark & Piiroinen's limit map is;
  * the held phase is linear: s = (Q^T (eta - eta*), Q^T eta') obeys s' = A s + forcing, so
    its transition is Re(V e^{d h} V^-1) in the held system's complex modes on the touching
    modes (Q^T rows), flight on the others -- ``contact_tangent`` with the held system;
  * the release at t_r where the contact force lam = phi . a_free / U falls to zero depends
    on the state (dt_r = -grad(lam) . dx / lam'), but its saltation
    I + (f_free - f_held) grad(lam)^T / lam' is the identity: f_free - f_held = (0, phi lam)
    vanishes at lam = 0 (and the engine's projection at release acts on a held state, already
    on the stop, as the identity).

An impact where the engine decides but the force would not hold (lam <= 0 at the projected
state) flies on from the projected state: the same entry saltation without the collapse.  The
pass replays the engine's decision at every impact (the same rule, tolerances and state to
rounding) and refuses (DECISION_MISMATCH) where it disagrees with the given held durations;
a held phase whose recomputed release force is not zero is not this trajectory's
(RELEASE_MISMATCH).

The state is re-propagated from the given start through the given event times (each a
flight base, so nothing accumulates) and checked against the stop at every event: a gap
further than ``gap`` from zero means the events are not those of this trajectory.
"""

import math
from collections import namedtuple

import numpy as np

from ._jit import inline_kernel, kernel
from .borrowed import borrowed
from .decisions import holds_after_impact, project_to_stop
from .events import gap_curvature
from .flight import flight_state, forcing_phase, modal_energy
from .impact import IMPULSE, PENALTY, apply_impact
from .stick import stick_coordinates, stick_force, stick_propagate, stick_state

TangentLaw = namedtuple("TangentLaw", ["code", "phi", "unit_velocity", "restitution",
                                       "collocation"])
"""The stop and its law as the tangent pass takes it: law code (impact.LAW_CODES), phi(x_i)
over the simulated modes, U (over all scene modes), R and the collocation matrix ((0, 0)
unless collocation)."""

TangentTolerances = namedtuple("TangentTolerances", ["gap", "velocity", "force",
                                                     "chatter_velocity", "penetration"])
"""gap: largest |g| accepted at a recorded event time (else GAP_MISMATCH); velocity: the
smallest impact velocity v- whose saltation (1/v- terms) is accepted (else GRAZING); force:
largest |lam| / (|l0| + |beta| + 1) accepted at a recorded release (else RELEASE_MISMATCH);
chatter_velocity, penetration: the solver's tolerances, to replay the engine's decisions."""

OK = 0
GRAZING = 1        # an impact at (near) zero velocity: the saltation is not defined
GAP_MISMATCH = 2   # the re-propagated state is not on the stop at a recorded event
NONFINITE = 3
DECISION_MISMATCH = 4  # the replayed contact decision disagrees with the recorded sticking
RELEASE_MISMATCH = 5   # the held beam's force is not zero at the recorded release
NAMES = {OK: "ok", GRAZING: "grazing", GAP_MISMATCH: "gap_mismatch", NONFINITE: "nonfinite",
         DECISION_MISMATCH: "decision_mismatch", RELEASE_MISMATCH: "release_mismatch"}
MESSAGES = {
    OK: "",
    GRAZING: "an impact at (near) zero velocity: the saltation matrix (1/v- terms) is not defined",
    GAP_MISMATCH: "the re-propagated state is not on the stop at a recorded impact time",
    NONFINITE: "the Jacobian became non-finite",
    DECISION_MISMATCH: ("the engine's contact decision, replayed at a recorded impact, "
                        "disagrees with the recorded sticking (a decision at its threshold)"),
    RELEASE_MISMATCH: ("the re-propagated held beam's contact force is not zero at the "
                       "recorded release"),
}

MAP = 0       # an impact: the law's map
PROJECT = 1   # the map, then the state put on the stop (a decision that flies on)
HOLD = 2      # PROJECT, and the held phase follows (the constrained directions collapse)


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
def _drop_along(phi, scale, rows):
    """rows <- rows - phi (phi . rows) / scale, column by column."""
    for k in range(rows.shape[1]):
        acc = 0.0
        for j in range(phi.shape[0]):
            acc += phi[j] * rows[j, k]
        for j in range(phi.shape[0]):
            rows[j, k] -= phi[j] * acc / scale


@kernel
def impact_tangent(t, eta, deta_minus, deta_plus, flight, law, rule, jac, work):
    """jac <- S jac at an impact at t (state eta, velocities before/after); work: (3, n).

    ``rule``: MAP (the law's velocity map G), PROJECT (P G, the state then put on the stop;
    deta_plus the projected velocity), HOLD (PROJECT, and the components of S's correction
    along phi dropped: the held phase that follows annihilates them, and they carry the
    1/v- size that would otherwise be cancelled only to rounding)."""
    n = eta.shape[0]
    phi = law.phi
    acc_m = work[0]
    _acceleration(t, eta, deta_minus, flight, acc_m)
    v_minus = 0.0
    for j in range(n):
        v_minus += phi[j] * deta_minus[j]
    ga = np.empty((n, 1))
    for j in range(n):
        ga[j, 0] = acc_m[j]
    _velocity_map(law, ga, work[2])
    if rule != MAP:
        _drop_along(phi, law.unit_velocity, ga)
    # f+ - M f- = (eta'+ - eta'-, a+ - M a-), a+ - a- = -2 decay (eta'+ - eta'-) exactly
    # (same positions and time): written so, a small v- is not lost to cancellation
    w = np.empty((2 * n, 1))
    for j in range(n):
        w[j, 0] = deta_plus[j] - deta_minus[j]
        w[n + j, 0] = acc_m[j] - ga[j, 0] - 2.0 * flight.decay[j] * w[j, 0]
    if rule == HOLD:
        size = 0.0
        for j in range(n):
            size += phi[j] * phi[j]
        _drop_along(phi, size, w[:n])
        _drop_along(phi, size, w[n:])
    ncols = jac.shape[1]
    r = np.empty(ncols)
    for k in range(ncols):
        acc = 0.0
        for j in range(n):
            acc += phi[j] * jac[j, k]
        r[k] = acc / v_minus
    _velocity_map(law, jac[n:], work[2])
    if rule != MAP:
        _drop_along(phi, law.unit_velocity, jac[n:])
    for a in range(2 * n):
        for k in range(ncols):
            jac[a, k] += w[a, 0] * r[k]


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

    ``events`` (m, 2): event time in (t0, t1] and the time then spent on the stop (penalty:
    the contact's duration; impulse and collocation: the held phase that the impact begins,
    0 where it flies on).  Writes ``bases`` (m + 1, 1 + 2n): time and state at the start of
    each flight (t0, then after each event).  (eta, deta) end at t1.  Returns a status code
    (OK, GRAZING, GAP_MISMATCH, NONFINITE, DECISION_MISMATCH, RELEASE_MISMATCH).

    The constants are handed on as borrowed views (borrowed.py: no reference counting per
    call), valid because the caller's tuples outlive this call and no view is returned.
    """
    flight = borrowed(flight)
    law = borrowed(law)
    system = borrowed(system)
    n = eta.shape[0]
    work = np.zeros((6, n))
    e1 = work[3]
    d1 = work[4]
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
        code = _at_stop(t, events[i, 1], flight, law, system, tol, eta, deta, jac, work)
        if code != OK:
            return code
        t += events[i, 1]
    for a in range(jac.shape[0]):
        for k in range(jac.shape[1]):
            if not math.isfinite(jac[a, k]):
                return NONFINITE
    return OK


@inline_kernel
def _at_stop(t, duration, flight, law, system, tol, eta, deta, jac, work):
    """The event at t (state on the stop, moving into it) and the time ``duration`` then spent
    on it: (eta, deta) <- the state at t + duration, jac <- its Jacobian.  work: (6, n)."""
    if law.code == PENALTY:
        _on_stop(t, duration, flight, system, eta, deta, jac, work)
        if abs(_gap(law.phi, eta)) > tol.gap:
            return GAP_MISMATCH
        return OK
    d_plus = work[5]
    d_plus[:] = deta
    v_minus = 0.0
    for j in range(eta.shape[0]):
        v_minus += law.phi[j] * deta[j]
    apply_impact(law.code, d_plus, law.phi, law.unit_velocity, law.restitution,
                 law.collocation, work[2], v_minus)
    rule = _decision(t, eta, deta, d_plus, flight, law, tol, duration > 0.0)
    if rule < 0:
        return DECISION_MISMATCH
    if rule != MAP:
        project_to_stop(eta, d_plus, law.phi, law.unit_velocity, flight.omega)
    impact_tangent(t, eta, deta, d_plus, flight, law, rule, jac, work)
    deta[:] = d_plus
    if rule != HOLD:
        return OK
    lam = _on_stop(t, duration, flight, system, eta, deta, jac, work)
    if not abs(lam) <= tol.force * (abs(system.l0) + abs(system.beta) + 1.0):
        return RELEASE_MISMATCH
    project_to_stop(eta, deta, law.phi, law.unit_velocity, flight.omega)   # as the engine
    return OK


@inline_kernel
def _decision(t, eta, deta_minus, deta_plus, flight, law, tol, held):
    """The engine's contact decision at an impact, replayed: MAP (it bounces on), PROJECT (it
    decides, and the force at the state put on the stop would not hold it: it flies on),
    HOLD, or -1 where the replay disagrees with ``held`` (whether a held phase follows).

    The engine decides at the impact (``holds_after_impact`` on v-, the energy before and
    the gap's curvature after) or, after flying on, back on the stop within one certified
    step: then from the same post-impact state, which ``held`` tells."""
    phi = law.phi
    u = law.unit_velocity
    v_minus = 0.0
    v_plus = 0.0
    gap = -1.0
    for j in range(phi.shape[0]):
        v_minus += phi[j] * deta_minus[j]
        v_plus += phi[j] * deta_plus[j]
        gap += phi[j] * eta[j]
    curvature = abs(gap_curvature(t, eta, deta_plus, flight, phi))
    decides = holds_after_impact(law.restitution, v_minus,
                                 modal_energy(eta, deta_minus, flight.omega), curvature, u,
                                 tol.chatter_velocity, tol.penetration)
    if not (decides or held):
        return MAP
    e = eta - phi * (gap / u)
    d = deta_plus - phi * (v_plus / u)
    holds = gap_curvature(t, e, d, flight, phi) / u > 0.0
    if holds != held:
        return -1
    return HOLD if held else PROJECT


@kernel
def _on_stop(t, duration, flight, system, eta, deta, jac, work):
    """(eta, deta) from t to t + duration on the stop (held beam or penalty contact: the
    touching modes in the stop system's modes, the others in flight), jac <- its transition;
    returns the stop system's output (contact force or penetration) at the end."""
    z0 = np.zeros(system.d.shape[0], dtype=np.complex128)
    z1 = np.zeros(system.d.shape[0], dtype=np.complex128)
    e1 = work[3]
    d1 = work[4]
    stick_coordinates(eta, deta, system, z0)
    stick_propagate(duration, t, z0, system, z1)
    flight_state(duration, forcing_phase(flight.forcing_omega, t), eta, deta, flight, e1, d1)
    stick_state(z1, system, e1, d1)
    contact_tangent(duration, flight, system, jac)
    eta[:] = e1
    deta[:] = d1
    return stick_force(t + duration, z1, system)[0]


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
