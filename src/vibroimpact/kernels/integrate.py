"""The generic compiled driver: fixed-step ``rk4`` and adaptive ``dopri5`` through impacts,
penalty contacts and sticking, as a phase machine.

The methods integrate the modal equations as an ODE (``steppers``: the vector field of each
phase, the steps, the error control) for every impact law.  Events are found the honest ode45
way -- a sign change of the event function between step ends -- located on the step's
interpolant (``dense``) by safeguarded Newton, and the integration restarts from the event
state:

- FLIGHT, impulse/collocation: g up through 0 -> impact map (``impact.apply_impact``);
- FLIGHT, penalty: g up through 0 -> contact entry; CONTACT: g down through 0 -> exit;
- HELD (sticking, R < 1): contact force lam = phi_i . a_free / U down through 0 -> release.

A sign test between step ends can miss two crossings inside one step (grazing); that is the
method's nature and is measured elsewhere (no certification here, unlike ``exact``).

Sticking follows ``decisions``: after an impact, hold the beam on the stop when
``holds_after_impact`` says so or the beam re-enters the stop within one step of leaving it,
and only if lam > 0.  Held, the acceleration is the free one minus its component along phi_i
(g'' = 0), integrated by the same method.

The loop of ``run_integrator``::

    restart?            steppers.restart      f afresh after an event, dopri5's first step
    moving into the stop at the step start    -> an event now (theta = 0)
    else                steppers.take_step    rejected: try again
                        _crossing             sign tests at the step ends (as scipy's
                                              find_active_events)
                        _locate_event         the root on the interpolant (solve_event_equation)
                        no event: _write_samples when due, _accept, steppers.grow_step
    event               _event_state, stall check, one handler (scipy's handle_events):
                        _impact (-> _decide) | _decide | _release | _enter | _exit

Per-scene constants (named tuples built once in Python, ``engine.integrators``):
``steppers.Dynamics`` (the right-hand side; its per-mode constants one array with named
rows), ``Law``, ``steppers.Method``, ``Tolerances``; per call ``Limits`` and ``Output`` (the
buffers written).  Per-run state, scalars only, returned by the phase functions: ``Cursor``
(time, gap, gap rate and held force at the step start; the state vector itself is
``Work.ya``), ``Mode`` (phase and contact-decision state), ``steppers.Control`` (the
step-size controller), ``steppers.Step`` (the accepted step), ``Hold`` (the impacts before
sticking and the held interval), ``Contact`` (the penalty contact in progress) and the next
sample time.  The tallies are written as they happen into ``Output.counters`` through
``records``' named indices (counts as float64, exact below 2^53).

Speed: every array handed to an inlined function (alone or inside a tuple) costs numba a
reference-count update per call, which LLVM cannot remove once the body also calls a
compiled function.  So what runs every step (``take_step``, ``_crossing``, ``_accept``) is
inlined and takes the few arrays it touches one by one (and ``Dynamics``, holding one array
whose rows are indexed in place); what runs at events and samples is compiled on its own and
takes the whole ``Work``.  (A first version passing ``Work`` and seven-array constants
to every phase ran 2-3 times slower than the monolithic loop it replaced.)

Kernels never raise: they return a status code of ``status``.
"""

import math
from collections import namedtuple

import numpy as np

from . import records as rec
from . import status as st
from ._jit import inline_kernel, kernel
from .decisions import (GAP_NOISE, MAX_CONTACT_DECISIONS, accumulation_point,
                        decision_status, holds_after_impact, project_to_stop)
from .dense import Functional, evaluate, interpolate, locate, project, weights
from .flight import modal_energy
from .impact import apply_impact
from .records import write_record, write_stick
from .steppers import (CONTACT, DEC2, FLIGHT, HELD, HOLD_ETA, HOLD_RATE, N_AUX, OMEGA, PHI, RK4,
                       W2, Control, Step, grow_step, restart, rk4_advance, take_step)

_EPS4 = 4.0 * 2.220446049250313e-16

# events: none, the step-end signs say one is inside the step, or the one to handle
_EV_NONE = 0
_EV_LOCATE = 1
_EV_IMPACT = 2
_EV_DECISION = 3
_EV_ENTRY = 4
_EV_EXIT = 5
_EV_RELEASE = 6

Law = namedtuple("Law", ("code", "restitution", "collocation", "penalty"))
"""The impact law: its code (``impact.LAW_CODES``), R, the collocation velocity map ((0, 0)
for the other laws) and whether contact is a penalty phase instead of a map."""

Tolerances = namedtuple("Tolerances", ("penetration", "time_rtol", "chatter_velocity"))
"""solver.penetration_tol, time_rtol (event times), chatter_velocity_tol (``decisions``)."""

Limits = namedtuple("Limits", ("t_end", "t_record", "max_impacts", "max_steps"))
"""Where a call stops, from when impacts are recorded, and the impacts and steps it may take."""

Output = namedtuple("Output", ("sample_times", "samples", "impacts", "sticks", "counters"))
"""What a call writes: (eta, eta') at sample_times, the impact/contact and sticking rows
(``records``), the counters (``records.COUNTER_NAMES``)."""

Work = namedtuple("Work", ("V", "ya", "fa", "yb", "fb", "ytmp", "ftmp", "ye", "collision",
                           "wv", "dwv", "proj", "proj2", "zeros"))
"""Scratch of one run: V the step's vectors (rk4: ya, fa, yb, fb, k2, k3, k4; dopri5: ya,
K1..K7), the step ends and their derivatives (views of V; dopri5's yb is its own), stage
scratch, the event state ye, the impact maps' scratch, the interpolant's weights and the
event functionals' projections."""

Cursor = namedtuple("Cursor", ("t", "gap", "rate", "force"))
"""Where the integration stands: time, gap g, its rate g' and (HELD) the contact force lam."""

Mode = namedtuple("Mode", ("phase", "leaving", "decisions"))
"""The phase (steppers.FLIGHT, CONTACT, HELD); ``leaving`` the stop (just after an impact,
decision or release: a new contact within this step is a contact decision, not an impact);
``decisions`` taken in a row without the beam getting clear."""

Hold = namedtuple("Hold", ("last_impact", "impact_before", "start", "force_start"))
"""The last two impact times (for ``accumulation_point``), the reported start and the
contact force at the start of the held interval."""

Contact = namedtuple("Contact", ("start", "velocity", "energy", "impulse", "depth"))
"""The penalty contact in progress: entry time, velocity and energy, Q at entry (the
impulse is its growth), largest penetration so far."""


@kernel
def run_integrator(dyn, law, method, tol, limits, out, eta, deta, t_start):
    """Integrate from (eta, deta) at t_start to limits.t_end or a stopping status.  On return
    eta/deta hold the state at counters[T_REACHED]; impacts[:RECORDED] the records
    (IMPACT_FIELDS; penalty: one per contact, an unfinished one included, with impulse =
    -int f dt, the sign convention of the impact laws' (v+ - v-)/U and of exact),
    sticks[:STICKS] the held intervals, samples[:SAMPLES] (eta, eta') at sample_times."""
    w = _workspace(eta.shape[0], method.code)
    V, ya, fa, yb, fb = w.V, w.ya, w.fa, w.yb, w.fb     # the per-step phases take them singly
    counters = out.counters
    cur, mode, contact, next_sample = _start(dyn, law, out, eta, deta, t_start, w)
    ctl = Control(method.dt, False, False, True)
    hold = Hold(-math.inf, -math.inf, t_start, 0.0)
    stall = 0
    t_last_event = -math.inf
    status = st.OK
    while cur.t < limits.t_end:
        if ctl.restart:
            ctl = restart(dyn, method, limits.t_end, cur.t, mode, ctl, ya, fa, w.ytmp, w.ftmp,
                          counters)
        if mode.phase == FLIGHT and cur.gap >= 0.0 and cur.rate > 0.0:
            # touching the stop and moving into it: the event is now
            ev = _EV_ENTRY if law.penalty else _EV_IMPACT
            theta = 0.0
            step = Step(method.code, cur.t, 0.0, cur.t, 0.0)
        else:
            status, accepted, ctl, step = take_step(dyn, method, limits, cur.t, mode, ctl, V,
                                                    yb, fb, w.ytmp, counters)
            if status != st.OK:
                break
            if not accepted:
                continue
            status, ev, end, contact = _crossing(dyn, law.penalty, cur, mode, contact,
                                                 step.t_next, yb)
            if status != st.OK:
                break
            theta = 0.0
            if ev == _EV_LOCATE:
                status, ev, theta, contact = _locate_event(dyn, law, tol, cur, end, mode,
                                                           contact, step, w, counters)
                if status != st.OK:
                    break
            if ev == _EV_NONE:
                if next_sample <= step.t_next:
                    next_sample = _write_samples(out, step, step.t_next, w)
                cur, mode = _accept(dyn, end, mode, ya, fa, yb, fb)
                ctl = grow_step(step, ctl)
                continue
        t_ev, next_sample = _event_state(dyn, theta, step, mode.phase, next_sample, w, out)
        if t_ev <= t_last_event:
            stall += 1
            if stall > MAX_CONTACT_DECISIONS:
                status = st.CHATTER
                break
        else:
            stall = 0
        t_last_event = t_ev
        if ev == _EV_IMPACT:
            status, ev, cur, mode, hold = _impact(dyn, law, tol, limits, cur, mode, hold, t_ev,
                                                  w, out)
        if ev == _EV_DECISION:
            status, cur, mode, hold = _decide(dyn, law, cur, mode, hold, w, out)
        elif ev == _EV_RELEASE:
            cur, mode = _release(dyn, cur, hold, t_ev, w, out)
        elif ev == _EV_ENTRY:
            status, cur, mode, contact = _enter(dyn, limits, cur, mode, contact, t_ev, w, out)
        elif ev == _EV_EXIT:
            status, cur, mode = _exit(dyn, limits, cur, mode, contact, t_ev, w, out)
        if status != st.OK:
            break
        ctl = Control(ctl.h, ctl.last_rejected, ctl.nonfinite, True)
    _finish(dyn, limits.t_record, cur, mode, hold, contact, eta, deta, w, out)
    return status


# --- small pieces of state arithmetic (rows of Dynamics.modes indexed in place)

@inline_kernel
def _dot(modes, row, y, off):
    """sum_j modes[row, j] y[off + j]."""
    s = 0.0
    for j in range(modes.shape[1]):
        s += modes[row, j] * y[off + j]
    return s


@inline_kernel
def _abs_dot(modes, row, y, off):
    s = 0.0
    for j in range(modes.shape[1]):
        s += abs(modes[row, j] * y[off + j])
    return s


@inline_kernel
def _free_gap_acc(t, y, dyn):
    """phi . a_free(t, y) (the gap curvature in flight; U times the held contact force)."""
    modes = dyn.modes
    n = modes.shape[1]
    s = 0.0
    for j in range(n):
        s -= modes[PHI, j] * (modes[DEC2, j] * y[n + j] + modes[W2, j] * y[j])
    if dyn.forced:
        s += dyn.phi_force * math.sin(dyn.forcing_omega * t)
    return s


@inline_kernel
def _energy(y, modes):
    n = modes.shape[1]
    return modal_energy(y[:n], y[n:2 * n], modes[OMEGA])


@inline_kernel
def _copy(src, dst):
    for i in range(dst.shape[0]):
        dst[i] = src[i]


# --- start, end and samples

@inline_kernel
def _workspace(n, method):
    m = 2 * n + N_AUX
    V = np.zeros((8, m))
    yb = V[2] if method == RK4 else np.zeros(m)
    fb = V[3] if method == RK4 else V[7]
    return Work(V, V[0], V[1], yb, fb, np.zeros(m), np.zeros(m), np.zeros(m), np.zeros(n),
                np.zeros(8), np.zeros(8), np.zeros(8), np.zeros(8), np.zeros(n))


@inline_kernel
def _open_contact(t, gap, rate, y, modes, counters):
    """A penalty contact starts at (t, y): counted as an impact, its entry values kept."""
    q = 2 * modes.shape[1]
    contact = Contact(t, rate, _energy(y, modes), y[q + 2], max(gap, 0.0))
    counters[rec.IMPACTS] += 1
    counters[rec.MIN_IMPACT_VELOCITY] = min(counters[rec.MIN_IMPACT_VELOCITY], rate)
    return contact


@inline_kernel
def _next_sample(out):
    k = int(out.counters[rec.SAMPLES])
    return out.sample_times[k] if k < out.sample_times.shape[0] else math.inf


@kernel
def _start(dyn, law, out, eta, deta, t_start, w):
    """Counters reset, the state loaded, the samples at or before t_start written; a penalty
    run that starts inside the stop (resumed or continued) starts in a contact.  Returns the
    state and the next sample time."""
    counters = out.counters
    for i in range(rec.N_COUNTERS):
        counters[i] = rec.COUNTER_DEFAULTS[i]
    modes = dyn.modes
    n = eta.shape[0]
    ya = w.ya
    for j in range(n):
        ya[j] = eta[j]
        ya[n + j] = deta[j]
    gap = _dot(modes, PHI, ya, 0) - 1.0
    rate = _dot(modes, PHI, ya, n)
    k = 0
    times = out.sample_times
    while k < times.shape[0] and times[k] <= t_start:
        for i in range(2 * n):
            out.samples[k, i] = ya[i]
        k += 1
    counters[rec.SAMPLES] = k
    contact = Contact(0.0, 0.0, 0.0, 0.0, 0.0)
    mode = Mode(FLIGHT, False, 0)
    if law.penalty and gap > GAP_NOISE * (1.0 + _abs_dot(modes, PHI, ya, 0)):
        contact = _open_contact(t_start, gap, rate, ya, modes, counters)
        mode = Mode(CONTACT, False, 0)
    return Cursor(t_start, gap, rate, 0.0), mode, contact, _next_sample(out)


@kernel
def _write_samples(out, step, t, w):
    """(eta, eta') on the step's interpolant at the sample times up to t; returns the next
    sample time (inf when none is left)."""
    counters = out.counters
    times = out.sample_times
    n2 = 2 * w.zeros.shape[0]
    k = int(counters[rec.SAMPLES])
    while k < times.shape[0] and times[k] <= t:
        nv = weights(step.method, (times[k] - step.t) / step.h, step.h, w.wv, w.dwv)
        interpolate(w.V, nv, w.wv, out.samples[k], n2)
        k += 1
    counters[rec.SAMPLES] = k
    return _next_sample(out)


@kernel
def _finish(dyn, t_record, cur, mode, hold, contact, eta, deta, w, out):
    """The state and counters at cur.t; an unfinished contact is recorded with the state
    reached (its slot was reserved at entry), a held interval still open with stick_end =
    t_reached and its positive force."""
    counters = out.counters
    modes = dyn.modes
    ya = w.ya
    n = eta.shape[0]
    q = 2 * n
    stored = 0.0
    if mode.phase == CONTACT:
        g_e = _dot(modes, PHI, ya, 0) - 1.0
        row = int(counters[rec.RECORDED])
        if contact.start >= t_record and row < out.impacts.shape[0]:
            write_record(out.impacts, row, contact.start, contact.velocity,
                         _dot(modes, PHI, ya, n), contact.energy, _energy(ya, modes),
                         contact.impulse - ya[q + 2], cur.t - contact.start,
                         max(contact.depth, g_e))
            counters[rec.RECORDED] = row + 1
        if g_e > 0.0:
            expo = dyn.exponent
            stored = dyn.stiffness * g_e ** (expo + 1.0) / (expo + 1.0)
    elif mode.phase == HELD and counters[rec.STICKS] < out.sticks.shape[0]:
        row = int(counters[rec.STICKS])
        write_stick(out.sticks, row, hold.start, cur.t, hold.force_start, cur.force)
        counters[rec.STICKS] = row + 1
    for j in range(n):
        eta[j] = ya[j]
        deta[j] = ya[n + j]
    counters[rec.T_REACHED] = cur.t
    counters[rec.ENERGY_LOST] += ya[q + 3]
    counters[rec.WORK_FORCE] = ya[q]
    counters[rec.ENERGY_DAMPED] = ya[q + 1]
    counters[rec.ENERGY_STORED] = stored


# --- after a step: sign tests, location, acceptance, the event state

@inline_kernel
def _crossing(dyn, penalty, cur, mode, contact, t_b, yb):
    """The sign tests of the phase's event functions at the step ends; returns (status,
    event, cursor at the step end, contact): _EV_LOCATE for a root inside the step, an event
    at the step start (FLIGHT re-entering the stop: entry or contact decision), or none.  A
    non-finite end state is a status."""
    modes = dyn.modes
    n = modes.shape[1]
    g_b = _dot(modes, PHI, yb, 0) - 1.0
    dg_b = _dot(modes, PHI, yb, n)
    if not (math.isfinite(g_b) and math.isfinite(dg_b) and math.isfinite(_energy(yb, modes))):
        return st.NONFINITE, _EV_NONE, cur, contact
    lam_b = 0.0
    ev = _EV_NONE
    if mode.phase == FLIGHT:
        rigid = not penalty
        into = g_b > 0.0
        if rigid and mode.leaving and g_b <= GAP_NOISE * (1.0 + _abs_dot(modes, PHI, yb, 0)):
            into = False           # rounding just after an impact, not a new one
        if into and cur.gap < 0.0 and not (rigid and mode.leaving):
            ev = _EV_LOCATE
        elif into:
            # at the step start (theta = 0): a penalty contact re-entered at once, or a rigid
            # stop re-entered within one step of leaving it (contact decision)
            ev = _EV_ENTRY if penalty else _EV_DECISION
    elif mode.phase == CONTACT:
        if g_b <= 0.0 or (cur.rate > 0.0 and dg_b <= 0.0):
            ev = _EV_LOCATE        # the exit, or the deepest point (g' down through 0)
        elif g_b > contact.depth:
            contact = Contact(contact.start, contact.velocity, contact.energy,
                              contact.impulse, g_b)
    else:  # HELD
        lam_b = _free_gap_acc(t_b, yb, dyn) / dyn.unit_u
        if lam_b <= 0.0:
            ev = _EV_LOCATE
    return st.OK, ev, Cursor(t_b, g_b, dg_b, lam_b), contact


@kernel
def _locate_event(dyn, law, tol, cur, end, mode, contact, step, w, counters):
    """The event of the phase inside the step whose end signs changed, on the interpolant;
    returns (status, event, theta, contact with its depth updated)."""
    modes = dyn.modes
    n = modes.shape[1]
    noise_g = GAP_NOISE * (1.0 + _abs_dot(modes, PHI, w.ya, 0))
    xtol = max(tol.time_rtol * (abs(cur.t) + dyn.t_scale) / step.h, _EPS4)
    if mode.phase == FLIGHT:
        nv = weights(step.method, 0.0, step.h, w.wv, w.dwv)
        project(w.V, nv, modes[PHI], w.zeros, n, w.proj)
        theta, its, ok = locate(0.0, 1.0, cur.gap, end.gap, step,
                                Functional(w.proj, 0.0, -1.0, dyn.forcing_omega), noise_g,
                                xtol, w.wv, w.dwv)
        counters[rec.ROOT_ITERATIONS] += its
        if not ok:
            return st.ROOT_FAILED, _EV_NONE, theta, contact
        return st.OK, _EV_ENTRY if law.penalty else _EV_IMPACT, theta, contact
    if mode.phase == CONTACT:
        status, ev, theta, depth = _locate_exit(dyn, cur, end, contact.depth, step, noise_g,
                                                xtol, w, counters)
        return status, ev, theta, Contact(contact.start, contact.velocity, contact.energy,
                                          contact.impulse, depth)
    # HELD: the contact force down through 0
    pb = dyn.phi_force
    nv = weights(step.method, 0.0, step.h, w.wv, w.dwv)
    project(w.V, nv, modes[HOLD_ETA], modes[HOLD_RATE], n, w.proj)
    noise_l = GAP_NOISE * (_abs_dot(modes, HOLD_ETA, w.ya, 0)
                           + _abs_dot(modes, HOLD_RATE, w.ya, n) + abs(pb))
    unit_u = dyn.unit_u
    theta, its, ok = locate(0.0, 1.0, cur.force * unit_u, end.force * unit_u, step,
                            Functional(w.proj, pb if dyn.forced else 0.0, 0.0,
                                       dyn.forcing_omega),
                            noise_l, xtol, w.wv, w.dwv)
    counters[rec.ROOT_ITERATIONS] += its
    if not ok:
        return st.ROOT_FAILED, _EV_NONE, theta, contact
    return st.OK, _EV_RELEASE, theta, contact


@inline_kernel
def _locate_exit(dyn, cur, end, depth, step, noise, xtol, w, counters):
    """CONTACT: the deepest point (g' down through 0) raises the depth; g down through 0 is
    the exit, after the deepest point when the contact was entered at the step start."""
    modes = dyn.modes
    n = modes.shape[1]
    phi = modes[PHI]
    om = dyn.forcing_omega
    g_a = cur.gap
    dg_a = cur.rate
    g_b = end.gap
    exiting = g_b <= 0.0
    th_lo = 0.0
    g_lo = g_a
    if dg_a > 0.0 and end.rate <= 0.0:
        nv = weights(step.method, 0.0, step.h, w.wv, w.dwv)
        project(w.V, nv, w.zeros, phi, n, w.proj2)
        project(w.V, nv, phi, w.zeros, n, w.proj)
        noise_d = GAP_NOISE * (abs(dg_a) + _abs_dot(modes, PHI, w.ya, n))
        th_m, its, ok = locate(0.0, 1.0, dg_a, end.rate, step,
                               Functional(w.proj2, 0.0, 0.0, om), noise_d, xtol, w.wv, w.dwv)
        counters[rec.ROOT_ITERATIONS] += its
        g_m, _ = evaluate(th_m, step, Functional(w.proj, 0.0, -1.0, om), w.wv, w.dwv)
        if g_m > depth:
            depth = g_m
        if exiting and g_a <= 0.0:
            th_lo = th_m       # entered at the step start: exit after the deepest
            g_lo = g_m
    if not exiting:
        if g_b > depth:
            depth = g_b
        return st.OK, _EV_NONE, 0.0, depth
    theta = 0.0
    if g_lo > 0.0:
        nv = weights(step.method, 0.0, step.h, w.wv, w.dwv)
        project(w.V, nv, phi, w.zeros, n, w.proj)
        theta, its, ok = locate(th_lo, 1.0, g_lo, g_b, step, Functional(w.proj, 0.0, -1.0, om),
                                noise, xtol, w.wv, w.dwv)
        counters[rec.ROOT_ITERATIONS] += its
        if not ok:
            return st.ROOT_FAILED, _EV_NONE, theta, depth
    # else: never inside the stop on this step: the exit is at its start
    return st.OK, _EV_EXIT, theta, depth


@inline_kernel
def _accept(dyn, end, mode, ya, fa, yb, fb):
    """Move to the step end, (ya, fa) = (yb, fb); clear of the stop after leaving it, the
    contact decisions start over."""
    for i in range(ya.shape[0]):
        ya[i] = yb[i]
        fa[i] = fb[i]
    if (mode.phase == FLIGHT and mode.leaving
            and end.gap < -GAP_NOISE * (1.0 + _abs_dot(dyn.modes, PHI, ya, 0))):
        mode = Mode(mode.phase, False, 0)
    return end, mode


@kernel
def _event_state(dyn, theta, step, phase, next_sample, w, out):
    """The state at the event, t + theta h, into w.ye (theta = 0: the step start), with the
    samples up to it; returns its time and the next sample time.  rk4's event state is an
    RK4 state: one step of the shortened length."""
    t_a = step.t
    h = step.h
    if theta <= 0.0:
        _copy(w.ya, w.ye)
        return t_a, next_sample
    t_ev = t_a + theta * h
    if next_sample <= t_ev:
        next_sample = _write_samples(out, step, t_ev, w)
    if step.method == RK4:
        V = w.V
        rk4_advance(t_a, theta * h, w.ya, w.fa, V[4], V[5], V[6], w.ytmp, w.ye, phase, dyn)
        out.counters[rec.EVALUATIONS] += 3
    else:
        nv = weights(step.method, theta, h, w.wv, w.dwv)
        interpolate(w.V, nv, w.wv, w.ye, w.ye.shape[0])
    return t_ev, next_sample


# --- the event handlers

@kernel
def _impact(dyn, law, tol, limits, cur, mode, hold, t_ev, w, out):
    """FLIGHT, rigid stop: the impact map at the event state (recorded from t_record on);
    returns (status, next event, ...): a contact decision when ``holds_after_impact`` says
    the beam should stay (or it touched without approach velocity), else none."""
    counters = out.counters
    modes = dyn.modes
    n = modes.shape[1]
    ya = w.ya
    ye = w.ye
    v_minus = _dot(modes, PHI, ye, n)
    if not v_minus > 0.0:
        # touching without approach velocity: no impact, decide
        _copy(ye, ya)
        return st.OK, _EV_DECISION, Cursor(t_ev, cur.gap, cur.rate, cur.force), mode, hold
    row = int(counters[rec.RECORDED])
    if t_ev >= limits.t_record and row >= out.impacts.shape[0]:
        _copy(ye, ya)
        return st.CAPACITY, _EV_NONE, Cursor(t_ev, cur.gap, cur.rate, cur.force), mode, hold
    unit_u = dyn.unit_u
    e_minus = _energy(ye, modes)
    p = apply_impact(law.code, ye[n:2 * n], modes[PHI], unit_u, law.restitution,
                     law.collocation, w.collision, v_minus)
    v_plus = _dot(modes, PHI, ye, n)
    e_plus = _energy(ye, modes)
    if t_ev >= limits.t_record:
        write_record(out.impacts, row, t_ev, v_minus, v_plus, e_minus, e_plus, p, 0.0, 0.0)
        counters[rec.RECORDED] = row + 1
    counters[rec.IMPACTS] += 1
    hold = Hold(t_ev, hold.last_impact, hold.start, hold.force_start)
    counters[rec.ENERGY_LOST] += e_minus - e_plus
    counters[rec.MIN_IMPACT_VELOCITY] = min(counters[rec.MIN_IMPACT_VELOCITY], v_minus)
    _copy(ye, ya)
    cur = Cursor(t_ev, _dot(modes, PHI, ya, 0) - 1.0, v_plus, cur.force)
    mode = Mode(mode.phase, True, mode.decisions)
    if counters[rec.IMPACTS] >= limits.max_impacts:
        return st.MAX_IMPACTS, _EV_NONE, cur, mode, hold
    curv = abs(_free_gap_acc(t_ev, ya, dyn))
    if not holds_after_impact(law.restitution, v_minus, e_minus, curv, unit_u,
                              tol.chatter_velocity, tol.penetration):
        return st.OK, _EV_NONE, cur, Mode(mode.phase, True, 0), hold
    return st.OK, _EV_DECISION, cur, mode, hold


@kernel
def _decide(dyn, law, cur, mode, hold, w, out):
    """Contact decision at (cur.t, w.ya): put the beam on the stop; HELD from here if the
    contact force is positive (the reported start at the bounces' accumulation point), else
    on in flight, leaving the stop.  CHATTER after too many in a row (``decision_status``)."""
    counters = out.counters
    decisions = mode.decisions + 1
    status = decision_status(decisions, int(counters[rec.STICKS]), out.sticks.shape[0])
    if status != st.OK:
        return status, cur, Mode(mode.phase, mode.leaving, decisions), hold
    modes = dyn.modes
    n = modes.shape[1]
    ya = w.ya
    counters[rec.ENERGY_LOST] += project_to_stop(ya[:n], ya[n:2 * n], modes[PHI], dyn.unit_u,
                                                 modes[OMEGA])
    lam = _free_gap_acc(cur.t, ya, dyn) / dyn.unit_u
    if lam > 0.0:
        start = accumulation_point(cur.t, hold.last_impact, hold.impact_before,
                                   law.restitution)
        return (st.OK, Cursor(cur.t, 0.0, 0.0, lam), Mode(HELD, True, decisions),
                Hold(hold.last_impact, hold.impact_before, start, lam))
    return st.OK, Cursor(cur.t, 0.0, 0.0, cur.force), Mode(mode.phase, True, decisions), hold


@kernel
def _release(dyn, cur, hold, t_ev, w, out):
    """HELD -> FLIGHT at the event state: the held interval recorded, the state put on the
    stop, leaving it."""
    counters = out.counters
    modes = dyn.modes
    n = modes.shape[1]
    ya = w.ya
    lam_rel = _free_gap_acc(t_ev, w.ye, dyn) / dyn.unit_u
    row = int(counters[rec.STICKS])
    write_stick(out.sticks, row, hold.start, t_ev, hold.force_start, lam_rel)
    counters[rec.STICKS] = row + 1
    _copy(w.ye, ya)
    counters[rec.ENERGY_LOST] += project_to_stop(ya[:n], ya[n:2 * n], modes[PHI], dyn.unit_u,
                                                 modes[OMEGA])
    return Cursor(t_ev, 0.0, 0.0, cur.force), Mode(FLIGHT, True, 0)


@kernel
def _enter(dyn, limits, cur, mode, contact, t_ev, w, out):
    """FLIGHT -> CONTACT (penalty) at the event state; its record's slot is reserved here
    (CAPACITY when there is none)."""
    counters = out.counters
    modes = dyn.modes
    n = modes.shape[1]
    ya = w.ya
    _copy(w.ye, ya)
    if t_ev >= limits.t_record and counters[rec.RECORDED] >= out.impacts.shape[0]:
        return st.CAPACITY, Cursor(t_ev, cur.gap, cur.rate, cur.force), mode, contact
    gap = _dot(modes, PHI, ya, 0) - 1.0
    rate = _dot(modes, PHI, ya, n)
    contact = _open_contact(t_ev, gap, rate, ya, modes, counters)
    return (st.OK, Cursor(t_ev, gap, rate, cur.force), Mode(CONTACT, mode.leaving,
                                                            mode.decisions), contact)


@kernel
def _exit(dyn, limits, cur, mode, contact, t_ev, w, out):
    """CONTACT -> FLIGHT at the event state: the contact recorded (from t_record on)."""
    counters = out.counters
    modes = dyn.modes
    n = modes.shape[1]
    ya = w.ya
    _copy(w.ye, ya)
    gap = _dot(modes, PHI, ya, 0) - 1.0
    rate = _dot(modes, PHI, ya, n)
    if contact.start >= limits.t_record:
        row = int(counters[rec.RECORDED])
        write_record(out.impacts, row, contact.start, contact.velocity, rate, contact.energy,
                     _energy(ya, modes), contact.impulse - ya[2 * n + 2],
                     t_ev - contact.start, contact.depth)
        counters[rec.RECORDED] = row + 1
    cur = Cursor(t_ev, gap, rate, cur.force)
    mode = Mode(FLIGHT, mode.leaving, mode.decisions)
    if counters[rec.IMPACTS] >= limits.max_impacts:
        return st.MAX_IMPACTS, cur, mode
    return st.OK, cur, mode
