"""The ``exact`` method: closed-form flight and sticking, certified events, impact maps.

One driver loop composes the pieces of ``flight``, ``stick``, ``events`` and ``impact``.
It alternates two linear phases: flight (until the gap reaches the stop) and sticking (the
beam held on the stop until the contact force falls to zero).  Accumulating impacts
(chatter) hand over to sticking when the contact force would hold the beam: at a contact
with R = 0, when the pre-impact velocity falls below ``chatter_velocity_tol`` times the
velocity scale, when the next bounce would be shallower than ``penetration_tol``, or when the
beam returns into the stop within one certified step of leaving it.  The state is
always propagated from the start of the current flight segment (the last impact), so no
error accumulates inside a segment.  The driver is resumable: it stops with a status, leaves
the state where it stopped, and the caller may call it again from there (``CAPACITY`` when
the impact buffer is full, and ``t_end`` reached for chunked runs).

counters (float64, written): see ``records.COUNTER_NAMES``.
"""

import math

import numpy as np

from . import status as st
from ._jit import inline_kernel, kernel
from .events import _quadratic_step, certified_step, newton_bisect_step
from .flight import flight_model, flight_state, forcing_phase, modal_acceleration, modal_energy
from .decisions import (GAP_NOISE, MAX_CONTACT_DECISIONS, accumulation_point,
                        holds_after_impact, project_to_stop)
from .impact import apply_impact
from . import records as rec
from .records import write_record, write_stick
from .stick import (stick_coordinates, stick_force, stick_force_bound, stick_force_integral,
                    stick_force_noise, stick_force_rates, stick_model, stick_propagate,
                    stick_state)

MAX_ROOT_ITERATIONS = 200
MAX_GRAZE_ITERATIONS = 40


@inline_kernel
def _dot(a, b):
    s = 0.0
    for j in range(a.shape[0]):
        s += a[j] * b[j]
    return s


@inline_kernel
def _abs_dot(a, b):
    s = 0.0
    for j in range(a.shape[0]):
        s += abs(a[j] * b[j])
    return s


@inline_kernel
def _gap_curvature(t, eta, deta, fm, phi_i):
    s = 0.0
    for j in range(phi_i.shape[0]):
        s += phi_i[j] * modal_acceleration(t, eta, deta, fm, j)
    return s


@kernel
def _emit_samples(k, t_limit, sample_times, samples, t0, ph0, eta0, deta0, fm):
    """Write every sample with time <= t_limit (from the segment base); return next index."""
    n = eta0.shape[0]
    while k < sample_times.shape[0] and sample_times[k] <= t_limit:
        flight_state(sample_times[k] - t0, ph0, eta0, deta0, fm, samples[k, :n], samples[k, n:])
        k += 1
    return k


@kernel
def _refine_gap_root(lo, hi, g_lo, g_hi, t0, ph0, eta0, deta0, fm, phi_i, time_rtol,
                     t_scale, eb, db):
    """Root of g in [lo, hi] (g_lo < 0 < g_hi) into (eb, db); returns (time, ok, iterations).

    Stops when Newton's step is below time_rtol, or when |g| is at its own rounding level
    (g sums modal terms of size ~ sum |phi_j eta_j|, so it is known to ~16 eps times that).
    """
    x = hi - g_hi * (hi - lo) / (g_hi - g_lo)
    for it in range(MAX_ROOT_ITERATIONS):
        flight_state(x - t0, ph0, eta0, deta0, fm, eb, db)
        g = _dot(phi_i, eb) - 1.0
        if abs(g) <= GAP_NOISE * (1.0 + _abs_dot(phi_i, eb)):
            return x, True, it + 1     # at the rounding level of g itself
        if g < 0.0:
            lo = x
        else:
            hi = x
        dg = _dot(phi_i, db)
        xtol = time_rtol * (abs(x) + t_scale)
        if dg > 0.0 and abs(g) <= xtol * dg:
            return x, True, it + 1     # Newton's own step is below the tolerance
        xn = newton_bisect_step(x, g, dg, lo, hi)
        if hi - lo <= xtol:
            flight_state(xn - t0, ph0, eta0, deta0, fm, eb, db)
            return xn, True, it + 2
        x = xn
    return x, False, MAX_ROOT_ITERATIONS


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
def _segment_power(t_lo, t_hi, holding, t0, ph0, eta0, deta0, fm, t_s, z0, sm, touching,
                   eta_star, basis, bandwidth, gl_x, gl_w, zt, ec, dc, budget):
    """Work of the force and energy dissipated by damping over [t_lo, t_hi], in flight (from
    the flight base) or held (the contact force does no work: the beam is still at x_i).

    Returns (work, damped, evaluations); evaluations = -1 (nothing integrated) when the
    quadrature would need more than ``budget`` evaluations (a huge forcing frequency or
    horizon): the caller then gives up the audit rather than the run."""
    b = fm[3]
    decay = fm[1]
    forcing_omega = fm[4]
    forced = fm[5]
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
            if holding:
                _held_state(t, t0, ph0, eta0, deta0, fm, t_s, z0, sm, forced, touching,
                            eta_star, basis, zt, ec, dc)
            else:
                flight_state(t - t0, ph0, eta0, deta0, fm, ec, dc)
            pw = 0.0
            pd = 0.0
            for j in range(dc.shape[0]):
                pw += b[j] * dc[j]
                pd += 2.0 * decay[j] * dc[j] * dc[j]
            if forced:
                work += w * pw * math.sin(forcing_omega * t)
            damped += w * pd
    return work, damped, pieces * nodes


@kernel
def _audit_segment(t_lo, t_hi, holding, t0, ph0, eta0, deta0, fm, t_s, z0, sm, touching,
                   eta_star, basis, bandwidth, gl_x, gl_w, zt, ec, dc, steps_left, work, damped,
                   evals_done):
    """Add one segment to the audit: returns (work, damped, audit still on, evaluations so far).

    Its evaluations count against the steps left; a segment over that budget ends the
    audit (NaN work and dissipation) rather than the run."""
    pw, pd, evals = _segment_power(t_lo, t_hi, holding, t0, ph0, eta0, deta0, fm, t_s, z0, sm,
                                   touching, eta_star, basis, bandwidth, gl_x, gl_w, zt, ec, dc,
                                   steps_left - evals_done)
    if evals < 0:
        return math.nan, math.nan, False, evals_done
    return work + pw, damped + pd, True, evals_done + evals


@inline_kernel
def _new_flight_base(t, e, d, eta0, deta0, ea, da, forcing_omega):
    """(e, d) at t becomes the flight base and the accepted point; returns the forcing phase."""
    for j in range(e.shape[0]):
        eta0[j] = e[j]
        deta0[j] = d[j]
        ea[j] = e[j]
        da[j] = d[j]
    return forcing_phase(forcing_omega, t)


@inline_kernel
def _enter_phase(t, e, d, touching, eta_star, basis, sm, l0, beta, forcing_omega, z0, za):
    """Start the held or penalty-contact phase at t from (e, d): its coordinates into z0
    (the phase base) and za (the accepted point); returns its 'force' and rate there."""
    stick_coordinates(e, d, touching, eta_star, basis, sm, z0)
    for q in range(z0.shape[0]):
        za[q] = z0[q]
    return stick_force(t, z0, sm, l0, beta, forcing_omega)


@kernel
def _rebase_at_stop(t, e, d, eta0, deta0, phi_i, unit_u, omega, forcing_omega):
    """Project (e, d) onto the stop and make it the flight base at t; returns the energy
    removed and the forcing phase at t."""
    lost = project_to_stop(e, d, phi_i, unit_u, omega)
    for j in range(e.shape[0]):
        eta0[j] = e[j]
        deta0[j] = d[j]
    return lost, forcing_phase(forcing_omega, t)


@kernel
def _held_state(t, t0, ph0, eta0, deta0, fm, t_s, z0, sm, forced, touching, eta_star, basis,
                zt, e_out, d_out):
    """Full state while sticking: free modes fly from the flight base, touching ones from z."""
    flight_state(t - t0, ph0, eta0, deta0, fm, e_out, d_out)
    stick_propagate(t - t_s, t_s, z0, sm, fm[4], forced, zt)
    stick_state(zt, sm, touching, eta_star, basis, e_out, d_out)


@kernel
def run_exact(omega, decay, omega_d, phi_i, b, forcing_omega, forced,
              law, restitution, colloc, unit_u,
              touching, stick_basis, stick_eta_star, stick_vectors, stick_matrices,
              stick_l0, stick_beta, penalty, stiffness,
              eta, deta, t_start, t_end, t_record,
              sample_times, samples, impacts, sticks,
              penetration_tol, time_rtol, chatter_velocity_tol, grazing_window, scan_dt,
              max_impacts, max_steps, gl_x, gl_w, counters):
    """Simulate from (eta, deta) at t_start up to t_end or a stopping status.

    On return ``eta``/``deta`` hold the state at ``counters[0]`` (the time reached),
    ``impacts[:counters[2]]`` the recorded impacts (those at t >= t_record),
    ``sticks[:counters[9]]`` the sticking intervals (STICK_FIELDS; an interval still open at
    the end has stick_end = t_reached and a positive release force) and
    ``samples[:counters[3]]`` the modal state (eta, eta') at ``sample_times``.
    With a Gauss-Legendre table (gl_x, gl_w: row n-1 holds n nodes on [0, 1]) it also
    integrates the work of the force and the damping dissipation (the energy audit); pass
    0 x 0 tables to skip it.

    Penalty law (``penalty``): the stick arrays hold the contact phase instead (see
    contact.py): its 'force' is the penetration g, a contact lasts while g > 0, and each
    contact is one record (start, entry/exit velocity and energy, impulse -K int g dt,
    duration, largest penetration).  ``scan_dt > 0`` replaces the certified steps by fixed
    steps of that length with only a sign test at their ends (the ``scan`` method).
    """
    n = omega.shape[0]
    cap = impacts.shape[0]
    stick_cap = sticks.shape[0]
    n_samples = sample_times.shape[0]
    abs_b = np.abs(b) if forced else np.zeros(n)
    wfac = omega + 2.0 * decay
    t_scale = 1.0 / omega.max()
    fm = flight_model(omega, decay, omega_d, b, forcing_omega, forced)
    sm = stick_model(stick_vectors, stick_matrices, forcing_omega)
    m2 = stick_vectors.shape[1]
    lam_allow = penetration_tol * (abs(stick_l0) + abs(stick_beta) + 1.0)

    eta0 = eta.copy()          # flight base (state at the last impact / phase change)
    deta0 = deta.copy()
    ea = eta.copy()            # accepted point
    da = deta.copy()
    eb = np.empty(n)           # trial point
    db = np.empty(n)
    ec = np.empty(n)           # scratch
    dc = np.empty(n)
    work = np.empty(n)
    z0 = np.zeros(m2, dtype=np.complex128)     # stick base (at t_s)
    za = np.zeros(m2, dtype=np.complex128)
    zb = np.zeros(m2, dtype=np.complex128)
    zt = np.zeros(m2, dtype=np.complex128)     # scratch (samples)

    t0 = t_start
    ph0 = forcing_phase(forcing_omega, t0)
    t_a = t_start
    g_a = _dot(phi_i, ea) - 1.0
    dg_a = _dot(phi_i, da)
    # horizon after a phase change: a step found near a root is no guide to the next flight
    h_reset = 0.5 / omega.min()
    h_prev = h_reset
    holding = False
    t_s = t_start
    lam_a = 0.0
    dlam_a = 0.0
    lam_start = 0.0
    stick_reported = t_start   # stick_start as reported: the accumulation point when known
    decisions = 0
    leaving = False            # just left the stop (impact, release, decision): g ~ 0 is no root
    t_imp1 = -math.inf         # the last two impact times (accumulation extrapolation)
    t_imp2 = -math.inf
    c_time = t_start           # the open penalty contact: entry time, velocity, energy
    c_vel = 0.0
    c_energy = 0.0
    pen_max = 0.0              # and its largest penetration so far

    n_impacts = 0
    n_rec = 0
    n_stick = 0
    steps = 0
    root_iters = 0
    graze_iters = 0
    min_v = math.inf
    margin = math.inf
    lost = 0.0
    audit = gl_x.shape[0] > 0 and (forced or decay.max() > 0.0)
    bandwidth = omega.max() + (forcing_omega if forced else 0.0)
    if decay.max() > 0.0:
        bandwidth = max(bandwidth, 2.0 * omega.max())
    work_force = 0.0
    damped = 0.0
    t_done = t_start           # the audit has integrated the power up to here
    audit_evals = 0            # its evaluations count against max_steps
    status = st.OK
    k = _emit_samples(0, t_a, sample_times, samples, t0, ph0, eta0, deta0, fm)

    while t_a < t_end:
        if steps >= max_steps:
            status = st.MAX_STEPS
            break
        steps += 1
        if holding:
            horizon = min(2.0 * h_prev, t_end - t_a)
            if scan_dt > 0.0:
                h = scan_dt
            else:
                bound = stick_force_bound(za, sm, stick_beta, forcing_omega, horizon)
                h = _quadratic_step(-lam_a, -dlam_a, bound, lam_allow, horizon)
                if lam_a > 0.0 and dlam_a < 0.0:
                    # Step just past the tangent's root to bracket the release at once.  Past
                    # the certified h, lam'' <= bound allows a hidden dip below zero of at most
                    # bound L^2 / 8 over the extra length L: accept only if that is below the
                    # tolerance, so the certificate is kept.
                    h_try = min(1.02 * lam_a / -dlam_a, horizon)
                    extra = h_try - h
                    if extra > 0.0 and bound * extra * extra <= 8.0 * lam_allow:
                        h = h_try
            t_b = t_end if h >= t_end - t_a else t_a + h
            if t_b <= t_a:
                t_b = np.nextafter(t_a, math.inf)
            stick_propagate(t_b - t_s, t_s, z0, sm, forcing_omega, forced, zb)
            lam_b, dlam_b = stick_force(t_b, zb, sm, stick_l0, stick_beta, forcing_omega)
            if not math.isfinite(lam_b):
                status = st.NONFINITE
                break
            t_hit = t_b
            lo = t_a
            lam_lo = lam_a
            if penalty and dlam_a > 0.0 and (dlam_b <= 0.0 or lam_b < 0.0):
                # the deepest point of the contact lies in [t_a, t_b]
                t_m, g_m, its = _refine_contact_maximum(t_a, t_b, dlam_a, dlam_b, t_s, z0, sm,
                                                        stick_l0, forcing_omega, forced, zt)
                graze_iters += its
                pen_max = max(pen_max, g_m)
                lo = t_m
                lam_lo = g_m
            if lam_b < 0.0 and lam_lo <= 0.0:
                # a contact shallower than rounding: it ends at its deepest point
                stick_propagate(lo - t_s, t_s, z0, sm, forcing_omega, forced, zb)
                t_hit = lo
                lam_b, dlam_b = stick_force(lo, zb, sm, stick_l0, stick_beta, forcing_omega)
            elif lam_b < 0.0:
                # release inside [lo, t_b]: safeguarded Newton on lam
                hi = t_b
                x = lo + lam_lo * (hi - lo) / (lam_lo - lam_b)
                lam = lam_lo
                dlam = dlam_a
                noise = stick_force_noise(zb, sm, stick_l0)
                for it in range(MAX_ROOT_ITERATIONS):
                    root_iters += 1
                    stick_propagate(x - t_s, t_s, z0, sm, forcing_omega, forced, zb)
                    lam, dlam = stick_force(x, zb, sm, stick_l0, stick_beta, forcing_omega)
                    if abs(lam) <= noise:
                        break              # at the rounding level of lam itself
                    if lam > 0.0:
                        lo = x
                    else:
                        hi = x
                    xtol = time_rtol * (abs(x) + t_scale)
                    if abs(lam) <= xtol * abs(dlam):
                        break              # Newton's own step is below the tolerance
                    xn = newton_bisect_step(x, lam, dlam, lo, hi)
                    if lam == 0.0 or abs(xn - x) <= xtol or hi - lo <= xtol:
                        break
                    x = xn
                t_hit = x
                lam_b = lam
                dlam_b = dlam
            if penalty:
                pen_max = max(pen_max, lam_b)
            while k < sample_times.shape[0] and sample_times[k] <= t_hit:
                _held_state(sample_times[k], t0, ph0, eta0, deta0, fm, t_s, z0, sm, forced,
                            touching, stick_eta_star, stick_basis, zt, samples[k, :n],
                            samples[k, n:])
                k += 1
            if lam_b >= 0.0 and t_hit == t_b and not (t_b >= t_end):
                h_prev = t_b - t_a
                t_a = t_b
                lam_a = lam_b
                dlam_a = dlam_b
                for q in range(m2):
                    za[q] = zb[q]
                continue
            # release at t_hit (or the end of the run while still held)
            _held_state(t_hit, t0, ph0, eta0, deta0, fm, t_s, z0, sm, forced, touching,
                        stick_eta_star, stick_basis, zb, ea, da)
            if audit:
                work_force, damped, audit, audit_evals = _audit_segment(
                    t_done, t_hit, True, t0, ph0, eta0, deta0, fm, t_s, z0, sm, touching,
                    stick_eta_star, stick_basis, bandwidth, gl_x, gl_w, zt, ec, dc,
                    max_steps - steps, work_force, damped, audit_evals)
                t_done = t_hit
            if penalty:
                # the contact ends at t_hit (or the run ends inside it): record it
                if c_time >= t_record:
                    impulse = -stiffness * stick_force_integral(
                        t_s, t_hit, z0, zb, sm, stick_l0, stick_beta, forcing_omega)
                    write_record(impacts, n_rec, c_time, c_vel, _dot(phi_i, da), c_energy,
                                 modal_energy(ea, da, omega), impulse, t_hit - c_time, pen_max)
                    n_rec += 1
                t_a = t_hit
                if t_hit >= t_end and lam_b >= 0.0:
                    break
                holding = False
                t0 = t_hit
                ph0 = _new_flight_base(t_hit, ea, da, eta0, deta0, ea, da, forcing_omega)
                g_a = _dot(phi_i, ea) - 1.0
                dg_a = _dot(phi_i, da)
                leaving = True
                h_prev = h_reset
                if n_impacts >= max_impacts:
                    status = st.MAX_IMPACTS
                    break
                continue
            write_stick(sticks, n_stick, stick_reported, t_hit, lam_start, lam_b)
            n_stick += 1
            t_a = t_hit
            if t_hit >= t_end and lam_b >= 0.0:
                break
            dl, ph0 = _rebase_at_stop(t_hit, ea, da, eta0, deta0, phi_i, unit_u, omega,
                                      forcing_omega)
            lost += dl
            holding = False
            t0 = t_hit
            g_a = 0.0
            dg_a = 0.0
            decisions = 0
            leaving = True
            h_prev = h_reset
            continue

        contact = False        # decide between sticking and flying at (t_a, ea, da)?
        if (g_a >= 0.0 and dg_a > 0.0) or (penalty and g_a > 0.0 and not leaving):
            # touching the stop and moving into it: the impact is now
            t_star = t_a
            for j in range(n):
                eb[j] = ea[j]
                db[j] = da[j]
        else:
            horizon = min(2.0 * h_prev, t_end - t_a)
            if scan_dt > 0.0:
                h = scan_dt
            else:
                h = certified_step(g_a, dg_a, ea, da, phi_i, omega, abs_b, wfac,
                                   penetration_tol, horizon, grazing_window)
            t_b = t_end if h >= t_end - t_a else t_a + h
            if t_b <= t_a:
                t_b = np.nextafter(t_a, math.inf)
            flight_state(t_b - t0, ph0, eta0, deta0, fm, eb, db)
            g_b = _dot(phi_i, eb) - 1.0
            dg_b = _dot(phi_i, db)
            if not (math.isfinite(g_b) and math.isfinite(dg_b)):
                status = st.NONFINITE
                break
            noise_b = GAP_NOISE * (1.0 + _abs_dot(phi_i, eb))
            if g_b <= 0.0 or (leaving and g_b <= noise_b):
                if k < n_samples and sample_times[k] <= t_b:
                    k = _emit_samples(k, t_b, sample_times, samples, t0, ph0, eta0, deta0, fm)
                if (scan_dt <= 0.0 and dg_a > 0.0 and dg_b <= 0.0
                        and max(g_a, g_b) > -min(margin, grazing_window)):
                    g_max, its = _refine_maximum(t_a, t_b, dg_a, dg_b, t0, ph0, eta0, deta0,
                                                 fm, phi_i, ec, dc)
                    margin = min(margin, -g_max)
                    graze_iters += its
                h_prev = t_b - t_a
                t_a = t_b
                g_a = g_b
                dg_a = dg_b
                for j in range(n):
                    ea[j] = eb[j]
                    da[j] = db[j]
                if g_a < -noise_b:
                    decisions = 0
                    leaving = False
                continue
            if leaving and not penalty:
                # back into the stop within one certified step of leaving it
                contact = True
                t_star = t_a
            elif g_a >= 0.0:
                # left the spring at rounding level above the stop and is back in at once
                t_star = t_a
                for j in range(n):
                    eb[j] = ea[j]
                    db[j] = da[j]
            else:
                t_star, ok, its = _refine_gap_root(t_a, t_b, g_a, g_b, t0, ph0, eta0, deta0,
                                                   fm, phi_i, time_rtol, t_scale, eb, db)
                root_iters += its
                if not ok:
                    status = st.ROOT_FAILED
                    break
        if not contact:
            # an event at t_star with the state (eb, db): a penalty contact starts, or an impact
            if t_star >= t_record and n_rec >= cap:
                status = st.CAPACITY
                break
            if k < n_samples and sample_times[k] <= t_star:
                k = _emit_samples(k, t_star, sample_times, samples, t0, ph0, eta0, deta0, fm)
            if audit:
                work_force, damped, audit, audit_evals = _audit_segment(
                    t_done, t_star, False, t0, ph0, eta0, deta0, fm, t_s, z0, sm, touching,
                    stick_eta_star, stick_basis, bandwidth, gl_x, gl_w, zt, ec, dc,
                    max_steps - steps, work_force, damped, audit_evals)
                t_done = t_star
            n_impacts += 1
            if penalty:
                c_time = t_star
                c_vel = _dot(phi_i, db)
                c_energy = modal_energy(eb, db, omega)
                min_v = min(min_v, c_vel)
                t0 = t_star
                t_a = t_star
                t_s = t_star
                ph0 = _new_flight_base(t_star, eb, db, eta0, deta0, ea, da, forcing_omega)
                lam_a, dlam_a = _enter_phase(t_s, ea, da, touching, stick_eta_star, stick_basis,
                                             sm, stick_l0, stick_beta, forcing_omega, z0, za)
                pen_max = max(lam_a, 0.0)
                holding = True
                leaving = False
                h_prev = h_reset
                continue
            v_minus = _dot(phi_i, db)
            e_minus = modal_energy(eb, db, omega)
            p = apply_impact(law, db, phi_i, unit_u, restitution, colloc, work, v_minus)
            v_plus = _dot(phi_i, db)
            e_plus = modal_energy(eb, db, omega)
            if t_star >= t_record:
                write_record(impacts, n_rec, t_star, v_minus, v_plus, e_minus, e_plus, p,
                             0.0, 0.0)
                n_rec += 1
            t_imp2 = t_imp1
            t_imp1 = t_star
            lost += e_minus - e_plus
            min_v = min(min_v, v_minus)
            t0 = t_star
            t_a = t_star
            ph0 = _new_flight_base(t_star, eb, db, eta0, deta0, ea, da, forcing_omega)
            g_a = _dot(phi_i, ea) - 1.0
            dg_a = v_plus
            leaving = True
            h_prev = max(h_prev, h_reset)
            if n_impacts >= max_impacts:
                status = st.MAX_IMPACTS
                break
            curvature = abs(_gap_curvature(t_star, ea, da, fm, phi_i))
            contact = holds_after_impact(restitution, v_minus, e_minus, curvature, unit_u,
                                         chatter_velocity_tol, penetration_tol)
            if not contact:
                decisions = 0
                continue
        # contact decision at t_star with the state (ea, da) there
        decisions += 1
        if decisions > MAX_CONTACT_DECISIONS:
            status = st.CHATTER
            break
        if n_stick >= stick_cap:
            status = st.CAPACITY
            break
        if audit:
            work_force, damped, audit, audit_evals = _audit_segment(
                t_done, t_star, False, t0, ph0, eta0, deta0, fm, t_s, z0, sm, touching,
                stick_eta_star, stick_basis, bandwidth, gl_x, gl_w, zt, ec, dc,
                max_steps - steps, work_force, damped, audit_evals)
            t_done = t_star
        dl, ph0 = _rebase_at_stop(t_star, ea, da, eta0, deta0, phi_i, unit_u, omega,
                                  forcing_omega)
        lost += dl
        t0 = t_star
        g_a = 0.0
        dg_a = 0.0
        leaving = True
        lam = _gap_curvature(t_star, ea, da, fm, phi_i) / unit_u
        if lam > 0.0:
            holding = True
            t_s = t_star
            lam_a, dlam_a = _enter_phase(t_s, ea, da, touching, stick_eta_star, stick_basis,
                                         sm, stick_l0, stick_beta, forcing_omega, z0, za)
            lam_start = lam_a
            stick_reported = accumulation_point(t_star, t_imp1, t_imp2, restitution)
        elif decisions >= 2:
            h_prev *= 0.25     # re-entered the stop at once: creep forward with shorter steps

    if holding and t_a < t_end:
        # stopped early while held: report the held state
        _held_state(t_a, t0, ph0, eta0, deta0, fm, t_s, z0, sm, forced, touching,
                    stick_eta_star, stick_basis, zb, ea, da)
    if audit and t_a > t_done:
        work_force, damped, audit, audit_evals = _audit_segment(
            t_done, t_a, holding, t0, ph0, eta0, deta0, fm, t_s, z0, sm, touching,
            stick_eta_star, stick_basis, bandwidth, gl_x, gl_w, zt, ec, dc,
            max_steps - steps, work_force, damped, audit_evals)
    stored = 0.0
    if penalty and holding:
        pen = _dot(phi_i, ea) - 1.0
        stored = 0.5 * stiffness * pen * pen if pen > 0.0 else 0.0
    for j in range(n):
        eta[j] = ea[j]
        deta[j] = da[j]
    counters[rec.T_REACHED] = t_a
    counters[rec.IMPACTS] = n_impacts
    counters[rec.RECORDED] = n_rec
    counters[rec.SAMPLES] = k
    counters[rec.STEPS] = steps
    counters[rec.MIN_IMPACT_VELOCITY] = min_v
    counters[rec.GRAZING_MARGIN] = margin
    counters[rec.ENERGY_LOST] = lost
    counters[rec.ROOT_ITERATIONS] = root_iters
    counters[rec.STICKS] = n_stick
    counters[rec.GRAZE_ITERATIONS] = graze_iters
    counters[rec.WORK_FORCE] = work_force
    counters[rec.ENERGY_DAMPED] = damped
    counters[rec.ENERGY_STORED] = stored
    return status


@kernel
def _refine_contact_maximum(lo, hi, dg_lo, dg_hi, t_s, z0, sm, l0, forcing_omega, forced, zt):
    """Deepest penetration in [lo, hi] of a contact whose g' > 0 at lo (Newton on g' with
    bisection; g' <= 0 at hi or g < 0 there); returns (time, g there, evaluations).

    g near its maximum is flat: a time error dt changes it by g'' dt^2 / 2, so stopping at
    dt = 1e-8 (hi - lo) leaves ~1e-16 of g_max."""
    x = lo - dg_lo * (hi - lo) / (dg_hi - dg_lo) if dg_hi < 0.0 else 0.5 * (lo + hi)
    xtol = 1e-8 * (hi - lo)
    g = -math.inf
    for it in range(MAX_GRAZE_ITERATIONS):
        stick_propagate(x - t_s, t_s, z0, sm, forcing_omega, forced, zt)
        g, dg, ddg = stick_force_rates(x, zt, sm, l0, 0.0, forcing_omega)
        if dg > 0.0:
            lo = x
        else:
            hi = x
        if abs(dg) <= xtol * abs(ddg):
            return x, g, it + 1        # Newton's own step is below the tolerance
        xn = newton_bisect_step(x, dg, ddg, lo, hi)
        if abs(xn - x) <= xtol or hi - lo <= xtol:
            return x, g, it + 1
        x = xn
    return x, g, MAX_GRAZE_ITERATIONS


@kernel
def _refine_maximum(t_a, t_b, dg_a, dg_b, t0, ph0, eta0, deta0, fm, phi_i, ec, dc):
    """Largest g on [t_a, t_b] where g' goes from > 0 to <= 0 (safeguarded Newton on g');
    returns (g_max, evaluations)."""
    lo = t_a
    hi = t_b
    x = lo - dg_a * (hi - lo) / (dg_b - dg_a)
    g = -math.inf
    for it in range(MAX_GRAZE_ITERATIONS):
        flight_state(x - t0, ph0, eta0, deta0, fm, ec, dc)
        g = _dot(phi_i, ec) - 1.0
        dg = _dot(phi_i, dc)
        if dg > 0.0:
            lo = x
        else:
            hi = x
        ddg = _gap_curvature(x, ec, dc, fm, phi_i)
        xn = newton_bisect_step(x, dg, ddg, lo, hi)
        if abs(xn - x) <= 1e-12 * (abs(x) + 1.0) or hi - lo <= 1e-12 * (abs(x) + 1.0):
            return g, it + 1
        x = xn
    return g, MAX_GRAZE_ITERATIONS
