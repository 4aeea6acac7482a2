"""The on-stop phases of the ``exact`` driver: one certified step of the held beam (until the
contact force lam falls to zero) or of a penalty contact (until the penetration g does), and
the samples written meanwhile (see exact.py).  Both propagate the closed-form system of
stick.py from the phase's start and locate where its output crosses zero."""

import math

import numpy as np

from . import records as rec
from . import status as st
from ._jit import inline_kernel, kernel
from .events import MAX_GRAZE_ITERATIONS, MAX_ROOT_ITERATIONS, newton_bisect_step, quadratic_step
from .exact_state import CONTACT, EXIT, HELD, RELEASE, Contact, Held, Point, on_stop_state
from .stiff_contact import stiff_step
from .stick import (stick_band_bound, stick_force, stick_force_bound, stick_force_noise,
                    stick_force_rates, stick_propagate)


@inline_kernel
def held_step(system, tol, time_scale, t_end, buf, counters, point, held):
    """One certified step of the held beam from the accepted point (point.t, buf.z); returns
    (point, held, t_event, lam there, phase, status).

    HELD: the force stays positive over the step, point and held advanced to its end.
    RELEASE: the force falls to zero at t_event (or the run ends there), buf.z_trial at t_event.
    """
    t_a = point.t
    t_b = _step_end(t_a, held.force, held.rate, point.step, t_end, system, tol, buf.z)
    lam_b, dlam_b, status = _propagate(t_b, held.start, system, buf)
    if status != st.OK:
        return point, held, t_a, lam_b, HELD, status
    t_hit, lam_b, dlam_b, its = _zero_crossing(t_a, held.force, held.rate, t_b, lam_b, dlam_b,
                                               held.start, system, tol, time_scale, buf)
    counters[rec.ROOT_ITERATIONS] += its
    if lam_b >= 0.0 and t_hit == t_b and not (t_b >= t_end):
        _accept(buf)
        return (Point(t_b, point.gap, point.rate, t_b - t_a, point.leaving, point.decisions),
                Held(held.start, lam_b, dlam_b, held.force_start, held.reported_start),
                t_hit, lam_b, HELD, st.OK)
    return point, held, t_hit, lam_b, RELEASE, st.OK


@inline_kernel
def contact_step(system, tol, time_scale, t_end, buf, counters, point, contact):
    """One certified step of a penalty contact from the accepted point (point.t, buf.z);
    returns (point, contact, t_event, g there, phase, status).

    CONTACT: the penetration g stays positive over the step, point and contact advanced.
    EXIT: g falls to zero at t_event (or the run ends there), buf.z_trial at t_event.  The
    deepest point of the contact is refined where the step passes it.  Where the contact has
    a stiff mode, that mode in closed form with a Taylor bound on the rest only
    (stiff_contact.py) certifies a step; where it brackets the exit it also locates the exit
    and the deepest point (K = 1e12: the whole contact in one step and one propagation, the
    exit checked on g by _zero_crossing's test).  Otherwise the step is the longer of that one
    and the Taylor bound of all modes (_step_end); both are certified, so either is.
    """
    t_a = point.t
    g_a = contact.depth
    dg_a = contact.rate
    t_b = t_a
    located = False
    u_m = -1.0
    g_m = -math.inf
    if system.stiff >= 0 and not tol.scan_dt > 0.0:
        t_b, located, u_m, g_m = stiff_step(t_a, g_a, dg_a, point.step, t_end, system, tol, buf.z)
    if not located:
        t_taylor = _step_end(t_a, g_a, dg_a, point.step, t_end, system, tol, buf.z)
        if t_taylor > t_b:
            t_b = t_taylor
            g_m = -math.inf    # u_m (of a shorter step) only a first guess
    g_b, dg_b, status = _propagate(t_b, contact.start, system, buf)
    if status != st.OK:
        return point, contact, t_a, g_b, CONTACT, status
    deepest = contact.deepest
    lo = t_a
    g_lo = g_a
    if dg_a > 0.0 and (dg_b <= 0.0 or g_b < 0.0):
        # the deepest point of the contact lies in [t_a, t_b]
        if g_m > -math.inf:
            t_m = t_a + u_m
        else:
            guess = (t_a - dg_a * (t_b - t_a) / (dg_b - dg_a) if dg_b < 0.0
                     else 0.5 * (t_a + t_b))
            if 0.0 < u_m < t_b - t_a:
                guess = t_a + u_m
            t_m, g_m, its = refine_contact_maximum(guess, t_a, t_b, contact.start, system,
                                                   buf.z_base, buf.z_scratch)
            counters[rec.GRAZE_ITERATIONS] += its
        deepest = max(deepest, g_m)
        lo = t_m
        g_lo = g_m
    if located and _at_root(t_b, g_b, dg_b, system, tol, time_scale, buf):
        t_hit = t_b
    else:
        t_hit, g_b, dg_b, its = _zero_crossing(lo, g_lo, dg_a, t_b, g_b, dg_b, contact.start,
                                               system, tol, time_scale, buf)
        counters[rec.ROOT_ITERATIONS] += its
        if g_b >= 0.0 and t_hit == t_b and not (t_b >= t_end):
            _accept(buf)
            return (Point(t_b, point.gap, point.rate, t_b - t_a, point.leaving, point.decisions),
                    Contact(contact.start, g_b, dg_b, max(deepest, g_b), contact.velocity,
                            contact.energy),
                    t_hit, g_b, CONTACT, st.OK)
    deepest = max(deepest, g_b)
    return (point, Contact(contact.start, g_a, dg_a, deepest, contact.velocity, contact.energy),
            t_hit, g_b, EXIT, st.OK)


@inline_kernel
def _at_root(t, lam, dlam, system, tol, time_scale, buf):
    """Whether t (buf.z_trial there) is a root of lam by _zero_crossing's own test: lam at its
    rounding level or Newton's step below time_rtol (|t| + time_scale)."""
    if abs(lam) <= tol.time_rtol * (abs(t) + time_scale) * abs(dlam):
        return True
    return abs(lam) <= stick_force_noise(buf.z_trial, system)


@kernel
def write_stop_samples(k, t_limit, base, flight, system, t_start, buf, out):
    """Write every sample with time <= t_limit of the phase on the stop since t_start; return
    the next index."""
    sample_times = out.sample_times
    samples = out.samples
    n = base.eta.shape[0]
    while k < sample_times.shape[0] and sample_times[k] <= t_limit:
        on_stop_state(sample_times[k], base, flight, system, t_start, buf.z_base, buf.z_scratch,
                      samples[k, :n], samples[k, n:])
        k += 1
    return k


@kernel
def refine_contact_maximum(x, lo, hi, t_s, system, z0, zt):
    """Deepest penetration in [lo, hi] of a contact whose g' > 0 at lo (Newton on g' from x
    with bisection; g' <= 0 at hi or g < 0 there); returns (time, g there, evaluations).
    (g has no direct forcing term: the contact system's beta is 0.)

    g near its maximum is flat: a time error dt changes it by g'' dt^2 / 2, so stopping at
    dt = 1e-8 (hi - lo) leaves ~1e-16 of g_max."""
    xtol = 1e-8 * (hi - lo)
    g = -math.inf
    for it in range(MAX_GRAZE_ITERATIONS):
        stick_propagate(x - t_s, t_s, z0, system, zt)
        g, dg, ddg = stick_force_rates(x, zt, system)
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
def _step_end(t_a, lam_a, dlam_a, h_prev, t_end, system, tol, z):
    """End of a certified step over which lam (the phase's output, lam_a and lam_a' at t_a,
    system state z) provably dips no deeper than penetration_tol (|l0| + |beta| + 1) below
    zero."""
    horizon = min(2.0 * h_prev, t_end - t_a)
    if tol.scan_dt > 0.0:
        h = tol.scan_dt
    else:
        lam_allow = tol.penetration * (abs(system.l0) + abs(system.beta) + 1.0)
        bound = stick_force_bound(z, system, horizon)
        h = quadratic_step(-lam_a, -dlam_a, bound, lam_allow, horizon)
        if h < horizon:
            # the modes that ring about the load bounded by their amplitude band: the same
            # certificate, far longer steps while the load holds the beam
            lam0, lam1, m2 = stick_band_bound(t_a, z, system, horizon, lam_a, dlam_a)
            h = max(h, quadratic_step(-lam0, -lam1, m2, lam_allow, horizon))
        if lam_a > 0.0 and dlam_a < 0.0:
            # Step just past the tangent's root to bracket the release at once.  Past the
            # certified h, lam'' <= bound allows a hidden dip below zero of at most
            # bound L^2 / 8 over the extra length L: accept only if that is below the
            # tolerance, so the certificate is kept.
            h_try = min(1.02 * lam_a / -dlam_a, horizon)
            extra = h_try - h
            if extra > 0.0 and bound * extra * extra <= 8.0 * lam_allow:
                h = h_try
    t_b = t_end if h >= t_end - t_a else t_a + h
    if t_b <= t_a:
        t_b = np.nextafter(t_a, math.inf)
    return t_b


@kernel
def _propagate(t_b, t_s, system, buf):
    """z_trial at t_b from the phase's start t_s; returns (lam, lam', status) there."""
    stick_propagate(t_b - t_s, t_s, buf.z_base, system, buf.z_trial)
    lam_b, dlam_b = stick_force(t_b, buf.z_trial, system)
    if not math.isfinite(lam_b):
        return lam_b, dlam_b, st.NONFINITE
    return lam_b, dlam_b, st.OK


@kernel
def _zero_crossing(lo, lam_lo, dlam_a, t_b, lam_b, dlam_b, t_s, system, tol, time_scale, buf):
    """Where lam falls to zero in [lo, t_b] (lam_lo = lam(lo), lam_b = lam(t_b)); returns
    (time, lam, lam' there, iterations) with buf.z_trial there, t_b itself if lam_b >= 0.

    A contact shallower than rounding (lam_lo <= 0 too) ends at lo, its deepest point; else a
    safeguarded Newton on lam, stopped at the rounding level of lam or at time_rtol
    (|t| + time_scale)."""
    z0 = buf.z_base
    zb = buf.z_trial
    if lam_b < 0.0 and lam_lo <= 0.0:
        stick_propagate(lo - t_s, t_s, z0, system, zb)
        lam_b, dlam_b = stick_force(lo, zb, system)
        return lo, lam_b, dlam_b, 0
    if not lam_b < 0.0:
        return t_b, lam_b, dlam_b, 0
    hi = t_b
    x = lo + lam_lo * (hi - lo) / (lam_lo - lam_b)
    lam = lam_lo
    dlam = dlam_a
    noise = stick_force_noise(zb, system)
    its = 0
    for it in range(MAX_ROOT_ITERATIONS):
        its += 1
        stick_propagate(x - t_s, t_s, z0, system, zb)
        lam, dlam = stick_force(x, zb, system)
        if abs(lam) <= noise:
            break              # at the rounding level of lam itself
        if lam > 0.0:
            lo = x
        else:
            hi = x
        xtol = tol.time_rtol * (abs(x) + time_scale)
        if abs(lam) <= xtol * abs(dlam):
            break              # Newton's own step is below the tolerance
        xn = newton_bisect_step(x, lam, dlam, lo, hi)
        if lam == 0.0 or abs(xn - x) <= xtol or hi - lo <= xtol:
            break
        x = xn
    return x, lam, dlam, its


@kernel
def _accept(buf):
    """The trial point of the phase becomes its accepted point."""
    for q in range(buf.z.shape[0]):
        buf.z[q] = buf.z_trial[q]
