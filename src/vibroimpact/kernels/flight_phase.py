"""The flight phase of the ``exact`` driver: one certified step of the free beam, its
grazing-margin probe, and the samples written along the flight (see exact.py)."""

import math

import numpy as np

from . import records as rec
from . import status as st
from ._jit import inline_kernel, kernel
from .decisions import GAP_NOISE, dot
from .events import (BOUNCE_OVERSHOOT, UNIT_ROUNDOFF, approach_step, bounce_step,
                     bracket_step, certified_step, gap_curvature, gap_derivatives, gap_noise,
                     predicted_return, refine_gap_maximum, refine_gap_root,
                     safe_root_estimate, safe_root_estimate3)
from .exact_state import DECISION, EVENT, FLIGHT, Point
from .flight import flight_state

AIM_FIRST = 2.0
"""An approach is aimed before any certified step is tried where the crossing is up to this
many times the fastest mode's 1 / omega away (at g's rate there).  Further out the approach
step's certificate mostly fails, and the certified step is the better first try."""


@inline_kernel
def flight_step(flight, stop, law, tol, t_end, buf, counters, base, point):
    """One certified flight step from the accepted point (buf.eta, buf.deta); returns
    (point, t_event, phase, status).

    FLIGHT: no event in the step, the point advanced to its end.  EVENT: the gap reaches the
    stop at t_event, the state there in (buf.trial_eta, buf.trial_deta).  DECISION: back into
    the stop within one certified step of leaving it (the point stays).  A status other than
    OK ends the run.
    """
    t_a = point.t
    g_a = point.gap
    dg_a = point.rate
    if (g_a >= 0.0 and dg_a > 0.0) or (law.penalty and g_a > 0.0 and not point.leaving):
        # touching the stop and moving into it: the impact is now
        _copy(buf.eta, buf.deta, buf.trial_eta, buf.trial_deta)
        return point, t_a, EVENT, st.OK
    eb = buf.trial_eta
    db = buf.trial_deta
    horizon = min(2.0 * point.step, t_end - t_a)
    bounce = False
    aimed = False
    if tol.scan_dt > 0.0:
        h = tol.scan_dt
    else:
        s_bounce = 0.0
        s_aim = 0.0
        taylor_only = point.leaving
        if point.leaving:
            # just off the stop: the whole bounce in one step where convexity certifies it
            s_bounce, ddg = bounce_step(t_a, g_a, dg_a, buf.eta, buf.deta, stop.phi, flight,
                                        t_end - t_a)
            # pulled away from the stop (a release at zero force): no bounce for the chatter
            # rule to hand over, so every bound may certify the step
            taylor_only = ddg >= 0.0
        aim_first = (not point.leaving and dg_a > 0.0
                     and -g_a < AIM_FIRST * dg_a * flight.time_scale)
        if aim_first:
            # the crossing within a third of the fastest period: aim first, where the Taylor
            # prediction is good enough that no certified step would go further
            s_aim = _approach(t_a, g_a, dg_a, horizon, flight, stop, tol, buf)
        if s_aim > 0.0:
            h = s_aim
            aimed = True
        else:
            h = certified_step(t_a, g_a, dg_a, buf.eta, buf.deta, stop.phi, flight,
                               tol.penetration, horizon, tol.grazing_window, taylor_only)
            if s_bounce > h:
                h = s_bounce
                bounce = True
            elif not point.leaving and dg_a > 0.0 and h < horizon and not aim_first:
                # closing in on the stop: the last approach in one step, past the crossing
                s_aim = _approach(t_a, g_a, dg_a, horizon, flight, stop, tol, buf)
                if s_aim > h:
                    h = s_aim
                    aimed = True
    t_b = t_end if h >= t_end - t_a else t_a + h
    if t_b <= t_a:
        t_b = np.nextafter(t_a, math.inf)
    t_convex = t_b
    predicted = False
    if bounce:
        # end the bounce step where its return is predicted, a hair short of it
        s_r = _bounce_prediction(t_a, g_a, dg_a, t_b - t_a, buf.eta, buf.deta, stop.phi, flight)
        if s_r > 0.0:
            t_b = t_a + s_r
            predicted = True
    flight_state(t_b - base.t, base.phase, base.eta, base.deta, flight, eb, db)
    g_b = dot(stop.phi, eb) - 1.0
    dg_b = dot(stop.phi, db)
    if not (math.isfinite(g_b) and math.isfinite(dg_b)):
        return point, t_a, FLIGHT, st.NONFINITE
    if predicted:
        t_r, outcome, its = _land_return(t_b, g_b, dg_b, t_convex, base, flight, stop.phi,
                                         tol.time_rtol, eb, db)
        counters[rec.ROOT_ITERATIONS] += its
        if outcome == RETURN_FOUND:
            return point, t_r, EVENT, st.OK
        if outcome == RETURN_FAILED:
            return point, t_a, FLIGHT, st.ROOT_FAILED
    noise_b = gap_noise(stop.phi, eb)
    if g_b <= 0.0 or (point.leaving and g_b <= noise_b):
        margin = counters[rec.GRAZING_MARGIN]
        if (tol.scan_dt <= 0.0 and dg_a > 0.0 and dg_b <= 0.0
                and max(g_a, g_b) > -min(margin, tol.grazing_window)):
            g_max, its = refine_gap_maximum(t_a, t_b, dg_a, dg_b, base, flight, stop.phi,
                                            buf.scratch_eta, buf.scratch_deta)
            counters[rec.GRAZING_MARGIN] = min(margin, -g_max)
            counters[rec.GRAZE_ITERATIONS] += its
        _copy(eb, db, buf.eta, buf.deta)
        leaving = point.leaving
        decisions = point.decisions
        if g_b < -noise_b:
            decisions = 0
            leaving = False
        # a step leaving the stop is a short Taylor step (certified_step): no guide to the next
        step = point.step if point.leaving else t_b - t_a
        return Point(t_b, g_b, dg_b, step, leaving, decisions), t_b, FLIGHT, st.OK
    t_lo = t_a
    g_lo = g_a
    guess = math.nan
    if bounce:
        t_lo, g_lo, guess, bounce = _bounce_bracket(t_a, t_b, base, flight, stop, buf)
    elif aimed and dg_b > 0.0:
        # past the root by up to the aimed overshoot: its fourth-order Taylor estimate from
        # the step's end, on the safe side by one float (the search is then often done at its
        # second point)
        ddg_b, d3g_b, _ = gap_derivatives(t_b, eb, db, flight, stop.phi)
        guess = safe_root_estimate3(t_b, g_b, dg_b, ddg_b, d3g_b)
    if point.leaving and not law.penalty and not bounce:
        # back into the stop within one certified step of leaving it
        return point, t_a, DECISION, st.OK
    if g_a >= 0.0 and not bounce:
        # left the spring at rounding level above the stop and is back in at once
        _copy(buf.eta, buf.deta, eb, db)
        return point, t_a, EVENT, st.OK
    t_star, ok, its = refine_gap_root(t_lo, t_b, g_lo, g_b, guess, base, flight, stop.phi,
                                      tol.time_rtol, flight.time_scale, eb, db)
    counters[rec.ROOT_ITERATIONS] += its
    if not ok:
        return point, t_a, FLIGHT, st.ROOT_FAILED
    return point, t_star, EVENT, st.OK


@inline_kernel
def _approach(t_a, g_a, dg_a, horizon, flight, stop, tol, buf):
    return approach_step(t_a, g_a, dg_a, buf.eta, buf.deta, stop.phi, flight, horizon,
                         tol.time_rtol * (abs(t_a) + flight.time_scale))


@kernel
def _bounce_bracket(t_a, t_b, base, flight, stop, buf):
    """The safe end of a bounce step's bracket and where the root search starts; returns
    (t_lo, g_lo, guess, resolved).

    g is convex on the step, below zero between the stop it left and the return, so the
    return the parabola predicted (1 / BOUNCE_OVERSHOOT of the step) is tried first: on the
    safe side it is the bracket's end, else the step's middle is.  The search starts at the
    root's second-order Taylor estimate from there, a float on the safe side.  ``resolved``
    is False when neither is clearly off the stop (a bounce too shallow for float64).
    """
    eta = buf.scratch_eta
    deta = buf.scratch_deta
    t_p = t_a + (1.0 / BOUNCE_OVERSHOOT) * (t_b - t_a)
    flight_state(t_p - base.t, base.phase, base.eta, base.deta, flight, eta, deta)
    g_p = dot(stop.phi, eta) - 1.0
    dg_p = dot(stop.phi, deta)
    guess = t_p
    if dg_p > 0.0:
        guess = safe_root_estimate(t_p, g_p, dg_p, gap_curvature(t_p, eta, deta, flight,
                                                                   stop.phi))
    if g_p < -gap_noise(stop.phi, eta):
        return t_p, g_p, guess, True
    t_m = 0.5 * (t_a + t_b)
    flight_state(t_m - base.t, base.phase, base.eta, base.deta, flight, eta, deta)
    g_m = dot(stop.phi, eta) - 1.0
    return t_m, g_m, guess, g_m < -gap_noise(stop.phi, eta)


RETURN_NONE = 0      # not landed: the caller goes on as for any bounce step's end
RETURN_FOUND = 1     # the return located, its state in (eb, db)
RETURN_FAILED = 2    # the root search did not converge


@kernel
def _bounce_prediction(t_a, g_a, dg_a, s_convex, eta, deta, phi, flight):
    """Where a certified bounce step [t_a, t_a + s_convex] (g convex over it,
    ``bounce_step``) should end instead: at the return that the quartic Taylor polynomial of g
    at t_a predicts (``predicted_return``), moved to the safe side by twice its estimated
    error or two rounding units of g; 0 where the prediction is not usable, or where the end
    of the whole step would be within a few rounding units of the stop (whether that is a
    return is decided on the step's end, as for every bounce)."""
    g2, g3, g4 = gap_derivatives(t_a, eta, deta, flight, phi)
    s, slope, miss = predicted_return(g_a, dg_a, g2, g3, g4, flight.bandwidth)
    noise = gap_noise(phi, eta)
    u = s_convex
    g_end = g_a + u * (dg_a + u * (0.5 * g2 + u * (g3 / 6.0 + u * g4 / 24.0)))
    if not (0.0 < s < s_convex and g_end > 4.0 * noise):
        return 0.0
    s_safe = s - 2.0 * max(miss, noise * (UNIT_ROUNDOFF / GAP_NOISE) / slope)
    return s_safe if s_safe > 0.0 else 0.0


@kernel
def _land_return(t_b, g_b, dg_b, t_convex, base, flight, phi, time_rtol, eb, db):
    """The return of a bounce from the predicted point t_b (state in (eb, db)) off the stop;
    returns (t, outcome, evaluations).

    Rising there (g' > 0), t_b lies between the bounce's dip and its return, and on the
    convex step g lies above its tangent, so the root is between t_b and the tangent's root,
    if that is inside the step: the bracket's far end, never evaluated.  Newton from t_b ends
    the search, mostly at once (``bracket_step``), else from a fourth-order estimate
    (``refine_gap_root``): an accumulating bounce costs one or two evaluations instead of the
    step's end, a point inside it and the search.  (Both this and ``_bounce_prediction`` are
    compiled calls: inlined into the driver they cost it ~10 s of compile time.)
    """
    if not (g_b <= 0.0 and dg_b > 0.0 and t_b - g_b / dg_b <= t_convex):
        return t_b, RETURN_NONE, 0
    t_hi = min(t_b - 2.0 * g_b / dg_b, t_convex)
    xtol = time_rtol * (abs(t_b) + flight.time_scale)
    _, _, x, done, _ = bracket_step(t_b, g_b, dg_b, t_b, t_hi, gap_noise(phi, eb), xtol, 0)
    if done or not t_b < x < t_hi:
        return t_b, RETURN_FOUND, 0
    ddg, d3g, _ = gap_derivatives(t_b, eb, db, flight, phi)
    estimate = safe_root_estimate3(t_b, g_b, dg_b, ddg, d3g)
    if t_b < estimate < t_hi:
        x = estimate
    t_star, ok, its = refine_gap_root(t_b, t_hi, g_b, -g_b, x, base, flight, phi, time_rtol,
                                      flight.time_scale, eb, db)
    return t_star, (RETURN_FOUND if ok else RETURN_FAILED), its


@inline_kernel
def samples_due(k, t, out):
    """Whether a sample is due at or before t (the next one is k)."""
    return k < out.sample_times.shape[0] and out.sample_times[k] <= t


@kernel
def write_flight_samples(k, t_limit, base, flight, out):
    """Write every sample with time <= t_limit (flown from ``base``); return the next index."""
    sample_times = out.sample_times
    samples = out.samples
    n = base.eta.shape[0]
    while k < sample_times.shape[0] and sample_times[k] <= t_limit:
        flight_state(sample_times[k] - base.t, base.phase, base.eta, base.deta, flight,
                     samples[k, :n], samples[k, n:])
        k += 1
    return k


@inline_kernel
def _copy(eta, deta, eta_out, deta_out):
    for j in range(eta.shape[0]):
        eta_out[j] = eta[j]
        deta_out[j] = deta[j]
