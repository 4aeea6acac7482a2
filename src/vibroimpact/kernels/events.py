"""Certified event location for the gap g(t) = w(x_i, t) - 1.

Three small pieces (as in scipy's ``_ivp``): a bound that says how far the flight may go with
no impact (``certified_step``), a safeguarded Newton refinement of a bracketed root
(``refine_gap_root``), and a refinement of a local maximum of g (``refine_gap_maximum``, for
the grazing margin).

The bound.  For each mode, A_j = sqrt(eta_j'^2 + omega_j^2 eta_j^2) can grow at most at rate
|b_j| (damping only removes energy), so over [t, t + H]

    |g''| <= M2(H) = sum_j |phi_j(x_i)| (|b_j| + (1 + 2 zeta) omega_j (A_j + |b_j| H)).

Hence g(t + s) <= g + g' s + M2 s^2 / 2, and every s below the positive root of
g + g' s + M2 s^2 / 2 = penetration_tol is proved free of any penetration deeper than
``penetration_tol`` -- including two crossings inside one step, which a sign test misses.
Approaching a transversal crossing from below these steps converge quadratically.
(The same holds with the mode's amplitude band in place of its Taylor terms: see
``certified_step``.)

M2 is the worst case over every phase of every mode, and with many modes it is far above the
gap's actual curvature; over a step much shorter than the fastest mode's period the
curvature hardly changes.  So a third bound keeps g'' itself, exact at t, and bounds what
follows it by M3 >= |g^(3)| over the horizon:

    g(t + s) <= g + g' s + g'' s^2 / 2 + M3 s^3 / 6,
    M3 = sum_j |phi_j(x_i)| (|b_j| Omega + 2 a_j (|b_j| + (1 + 2 zeta) omega_j A_j^H)
                              + omega_j^2 A_j^H),   A_j^H = A_j + |b_j| H,

from eta^(3) = b Omega cos(Omega t) - 2 a eta'' - omega^2 eta'.  Where the fast modes
throttle M2 (micro-impacts at N = 200: steps of 1e-8, omega_max s ~ 4e-4) its steps are
several times longer (``cubic_step``).

A bounce needs no step inside it.  Just after an impact whose force drives the beam back
(g'' > 0), g is convex over any step with g''(t) > M3 s; it then lies below its chord, so the
step is certified whatever its length, and if it ends inside the stop it holds exactly one
root, the next impact.  ``bounce_step`` aims a quarter past the return the parabola predicts:
an accumulating bounce sequence costs one step a bounce instead of ~20 Taylor steps.

Nor does the last approach to a crossing.  Where g' > 0 over a step (g'(t + u) >=
g' + g'' u - M3 u^2 / 2 > 0) g rises monotonically: the step holds at most one root, and none
if it ends below the stop.  ``approach_step`` aims past the crossing the cubic Taylor
polynomial predicts, by twice that prediction's estimated error (its next Taylor term); then
the root search starts close to the root (``safe_root_estimate3`` from the step's end),
instead of two or three more certified steps closing in on it first.
"""

import math

import numpy as np

from ._jit import inline_kernel, kernel
from .decisions import GAP_NOISE, dot
from .flight import flight_state, modal_acceleration

MAX_ROOT_ITERATIONS = 200
MAX_GRAZE_ITERATIONS = 40
UNIT_ROUNDOFF = 2.0 ** -53
BOUNCE_OVERSHOOT = 1.25
"""A bounce step aims this far past the return the parabola predicts (``bounce_step``)."""
RETURN_NEWTON_STEPS = 3
"""Newton steps on the quartic Taylor polynomial from the parabola's return
(``predicted_return``)."""
CUBIC_NEWTON_STEPS = 6
CUBIC_GAIN = 0.5   # try the cubic bound where its curvature is below this fraction of M2
APPROACH_OVERSHOOT = 1e-4
"""An approach step aims this fraction past the crossing the cubic Taylor polynomial
predicts, plus twice that prediction's estimated error (``approach_step``)."""
APPROACH_MAX_MISS = 0.1
"""The largest estimated error of the cubic prediction, relative to the step, that an
approach step aims past (further out the certificate would fail anyway)."""


@inline_kernel
def gap_noise(phi_i, eta):
    """Rounding level of g = phi_i . eta - 1: GAP_NOISE (1 + sum |phi_j eta_j|)."""
    s = 0.0
    for j in range(phi_i.shape[0]):
        s += abs(phi_i[j] * eta[j])
    return GAP_NOISE * (1.0 + s)


@inline_kernel
def gap_curvature(t, eta, deta, flight, phi_i):
    """g'' = phi_i . eta'' at time t from the equation of motion."""
    s = 0.0
    for j in range(phi_i.shape[0]):
        s += phi_i[j] * modal_acceleration(t, eta, deta, flight, j)
    return s


@inline_kernel
def quadratic_step(g0, g1, m2, allowance, horizon):
    """Largest s <= horizon with g0 + g1 s + m2 s^2/2 <= allowance (needs g0 < allowance)."""
    rhs = allowance - g0
    if rhs <= 0.0:
        return 0.0
    if m2 <= 0.0:
        if g1 <= 0.0:
            return horizon
        s = rhs / g1
    elif g1 <= 0.0:
        s = (-g1 + math.sqrt(g1 * g1 + 2.0 * m2 * rhs)) / m2
    else:
        s = 2.0 * rhs / (g1 + math.sqrt(g1 * g1 + 2.0 * m2 * rhs))
    return s if s < horizon else horizon


@inline_kernel
def cubic_step(g0, g1, g2, m3, allowance, horizon):
    """A step s <= horizon with g0 + g1 u + max(g2, 0) u^2/2 + m3 u^3/6 <= allowance for all
    u in [0, s] (needs g0 < allowance; m3 >= 0).

    That bound q(u) is convex in u >= 0, so wherever q(u) <= allowance the whole of [0, u] is
    proved, and Newton started above its crossing approaches it from above.  The start is the
    smallest of the horizon and two points past the crossing: where the cubic term alone
    exceeds rhs + |g1| u, and where the quadratic part alone reaches rhs.  The step returned
    is the first proved point of the last iterate, a hair below it, or the chord's (the chord
    from 0 to an iterate lies above a convex function).
    """
    rhs = allowance - g0
    if rhs <= 0.0:
        return 0.0
    c2 = max(g2, 0.0)
    if not m3 > 0.0:
        return quadratic_step(g0, g1, c2, allowance, horizon)
    u = min(horizon, max((12.0 * rhs / m3) ** (1.0 / 3.0), math.sqrt(12.0 * max(-g1, 0.0) / m3)))
    if c2 > 0.0:
        u = min(u, (-g1 + math.sqrt(g1 * g1 + 2.0 * c2 * rhs)) / c2)
    excess = _cubic_excess(u, g1, c2, m3, rhs)
    for _ in range(CUBIC_NEWTON_STEPS):
        if not excess > 0.0:
            return u
        slope = g1 + u * (c2 + 0.5 * m3 * u)
        if not slope > 0.0:
            break
        u -= excess / slope
        excess = _cubic_excess(u, g1, c2, m3, rhs)
    if not excess > 0.0:
        return u
    below = u * (1.0 - 1e-6)
    if not _cubic_excess(below, g1, c2, m3, rhs) > 0.0:
        return below
    s = u * (rhs / (excess + rhs))
    return s if s > 0.0 else 0.0


@inline_kernel
def _cubic_excess(u, g1, c2, m3, rhs):
    return u * (g1 + u * (0.5 * c2 + u * m3 / 6.0)) - rhs


@inline_kernel
def certified_step(t, g, dg, eta, deta, phi_i, flight, allowance, horizon, graze_window,
                   leaving):
    """A step s <= horizon over which g provably stays below ``allowance`` (t: the absolute
    time of the point, for the forcing in g''; ``leaving``: the point is on the stop, just
    after an impact).

    Four valid bounds, the largest step wins: the Taylor bound of the module docstring; a
    mixed one in which each fast mode whose contribution over the horizon is better bounded
    by its amplitude band |phi_j| (A_j + |b_j| H) / omega_j enters as that constant instead of
    through M2; the cubic bound with the exact g'' (``cubic_step``); and, moving away from
    the stop with g', g'', g''' <= 0, a quartic one with M4 >= |g''''|.  Far from the stop
    the band keeps high modes from throttling the step; near it the cubic bound does (steps
    short against the fast modes' periods), and the convergence to a root remains.
    The mixed bound is only used where it keeps g below -graze_window, so every approach
    closer than that is walked with Taylor steps, whose ends straddle its maximum (the
    grazing margin is measured there).  The step that leaves the stop is a Taylor (or mixed)
    step: the chatter rule -- back into the stop within one certified step of leaving it, the
    beam is held -- is defined on it, so the bounce heights at which a chatter hands over to
    sticking do not depend on the cubic bound.
    """
    omega = flight.omega
    abs_b = flight.abs_b
    wfac = flight.step_rate
    decay = flight.decay
    b = flight.b
    forcing_omega = flight.forcing_omega if flight.forced else 0.0
    m2_all = 0.0
    g0_mix = g
    g1_mix = dg
    m2_mix = 0.0
    g2_free = 0.0          # g'' = g2_free + sin(Omega t) phi_b
    phi_b = 0.0
    m3 = 0.0
    m4 = 0.0
    for j in range(omega.shape[0]):
        amp_h = math.sqrt(deta[j] * deta[j] + omega[j] * omega[j] * eta[j] * eta[j]) \
            + abs_b[j] * horizon
        aphi = abs(phi_i[j])
        w2 = omega[j] * omega[j]
        mj = aphi * (abs_b[j] + wfac[j] * amp_h)
        m2_all += mj
        g2_free -= phi_i[j] * (2.0 * decay[j] * deta[j] + w2 * eta[j])
        phi_b += phi_i[j] * b[j]
        m3_j = aphi * (abs_b[j] * forcing_omega + w2 * amp_h) + 2.0 * decay[j] * mj
        m3 += m3_j
        # eta'''' = -b Omega^2 sin(Omega t) - 2 a eta''' - omega^2 eta''
        m4 += aphi * abs_b[j] * forcing_omega * forcing_omega + 2.0 * decay[j] * m3_j + w2 * mj
        pos = phi_i[j] * eta[j]
        vel = phi_i[j] * deta[j]
        band = aphi * amp_h / omega[j]
        if band - pos < abs(vel) * horizon + 0.5 * mj * horizon * horizon:
            g0_mix += band - pos
            g1_mix -= vel
        else:
            m2_mix += mj
    s = quadratic_step(g, dg, m2_all, allowance, horizon)
    if not leaving and s < horizon:
        g2 = g2_free + (phi_b * math.sin(forcing_omega * t) if flight.forced else 0.0)
        if max(g2, 0.0) + m3 * s / 3.0 < CUBIC_GAIN * m2_all:
            # the cubic bound's curvature over this step is well below M2: worth its cost
            # (g'' as summed here is within a few rounding units of M2 of the true one)
            s_cubic = cubic_step(g, dg, g2 + 8.0 * UNIT_ROUNDOFF * m2_all, m3, allowance,
                                 horizon)
            if s_cubic > s:
                s = s_cubic
        if dg <= 0.0 and g2 + 8.0 * UNIT_ROUNDOFF * m2_all <= 0.0:
            # moving away from the stop, and ever faster (after a release at zero force):
            # with g''' < 0 too, g + g' u + g'' u^2/2 + u^3 (g''' + M4 u / 4) / 6 <= g for
            # u <= -4 g''' / M4, where Taylor steps would creep away
            g3 = gap_derivatives(t, eta, deta, flight, phi_i)[1] \
                + 8.0 * UNIT_ROUNDOFF * m3
            if g3 < 0.0:
                s = max(s, min(horizon, -4.0 * g3 / m4))
    if g0_mix < -graze_window:
        s = max(s, quadratic_step(g0_mix, g1_mix, m2_mix, -graze_window, horizon))
    if s <= 0.0:
        s = quadratic_step(g, dg, m2_all, 2.0 * allowance, horizon)
    return s


@inline_kernel
def gap_jerk_bound(eta, deta, phi_i, flight, horizon):
    """M3 >= |g'''| over [t, t + horizon] from the state at t (the module docstring's M3,
    which ``certified_step`` accumulates in its own loop)."""
    m3 = 0.0
    for j in range(phi_i.shape[0]):
        a = flight.decay[j]
        w = flight.omega[j]
        b = flight.abs_b[j]
        amp = math.sqrt(deta[j] * deta[j] + w * w * eta[j] * eta[j]) + b * horizon
        m3 += abs(phi_i[j]) * (b * flight.forcing_omega + 2.0 * a * (b + (w + 2.0 * a) * amp)
                               + w * w * amp)
    return m3


@inline_kernel
def bounce_step(t, g, dg, eta, deta, phi_i, flight, limit):
    """A step over which g is provably convex, or 0: a whole bounce off the stop at once;
    returns (step, g'').

    For the short bounce just after an impact (g ~ 0, g' < 0, g'' > 0: the force drives the
    beam back into the stop) Taylor steps creep towards the return, ~20 a bounce in an
    accumulating sequence.  This aims a quarter past the return that the parabola
    g + g' s + g'' s^2/2 predicts and certifies the step by convexity: g'' >= g''(t) - M3 s > 0
    over it (``gap_jerk_bound``).  Then g <= max(g(t), g(t + s)) on the step, and if its end
    is inside the stop the step holds exactly one root (the next impact).
    """
    ddg = gap_curvature(t, eta, deta, flight, phi_i)
    if not (dg < 0.0 and ddg > 0.0 and g <= 0.0):
        return 0.0, ddg
    s = min(BOUNCE_OVERSHOOT * (-dg + math.sqrt(dg * dg - 2.0 * ddg * g)) / ddg, limit)
    return (s if ddg > gap_jerk_bound(eta, deta, phi_i, flight, s) * s else 0.0), ddg


@inline_kernel
def predicted_return(g, dg, g2, g3, g4, bandwidth):
    """Where the quartic Taylor polynomial p of g at a bounce's start (g <= 0, g' < 0 < g'')
    returns to the stop; returns (s, p'(s), miss), miss the estimated error of s: the next
    Taylor term, taken as |g''''| bandwidth s^5 / 120, over p'(s).  s = 0 where the parabola
    does not return or Newton (from the parabola's root) loses the slope."""
    disc = dg * dg - 2.0 * g2 * g
    if not (dg < 0.0 and g2 > 0.0 and disc >= 0.0):
        return 0.0, 0.0, 0.0
    s = (-dg + math.sqrt(disc)) / g2
    slope = 0.0
    for _ in range(RETURN_NEWTON_STEPS):
        p = g + s * (dg + s * (0.5 * g2 + s * (g3 / 6.0 + s * g4 / 24.0)))
        slope = dg + s * (g2 + s * (0.5 * g3 + s * g4 / 6.0))
        if not slope > 0.0:
            return 0.0, 0.0, 0.0
        s -= p / slope
    miss = abs(g4) * bandwidth * s ** 5 / (120.0 * slope)
    return s, slope, miss


@inline_kernel
def approach_step(t, g, dg, eta, deta, phi_i, flight, horizon, xtol):
    """A step over which g provably rises, ending past the crossing that the cubic Taylor
    polynomial of g predicts, or 0 (needs g < 0 < g').

    Certified steps close in on a crossing geometrically, stopping short of it each time.
    This one may end past it: with g'(t + u) >= g' + g'' u - M3 u^2 / 2 > 0 over the step
    (that bound is concave in u, so its value at the step's end decides), g has at most one
    root in it and none if the step ends below the stop.  It aims past the prediction by twice
    the prediction's estimated error, |g''''| s^3 / (24 g'(s)) of the step s (at most
    APPROACH_MAX_MISS), where that is certified, else 1e-4 past.  Not for a grazing
    approach, whose crossing float64 resolves only to noise / g' (above ``xtol``): the
    certified walk and the root search find it as well as it can be found.
    """
    if gap_noise(phi_i, eta) >= dg * xtol:
        return 0.0
    ddg, d3g, d4g = gap_derivatives(t, eta, deta, flight, phi_i)
    disc = dg * dg - 2.0 * ddg * g
    if not disc > 0.0:
        return 0.0        # the parabola turns back short of the stop: a grazing approach
    s = (-2.0 * g) / (dg + math.sqrt(disc))
    # one Newton step on the cubic Taylor polynomial: the crossing to O(s^4)
    slope = dg + s * (ddg + 0.5 * d3g * s)
    miss = 0.0
    if slope > 0.0:
        s -= (s * s * s * d3g / 6.0) / slope
        # that prediction misses by about the next Taylor term over the rate: aiming twice
        # that far past, the step mostly ends past the crossing and the root search starts
        # from its end, instead of one more approach step
        miss = min(abs(d4g) * s * s * s / (24.0 * slope), APPROACH_MAX_MISS)
    if not s > 0.0:
        return 0.0
    s_near = min((1.0 + APPROACH_OVERSHOOT) * s, horizon)
    s_far = min((1.0 + APPROACH_OVERSHOOT + 2.0 * miss) * s, horizon)
    if s_far > s_near and _rises_over(s_far, dg, ddg, eta, deta, phi_i, flight):
        return s_far
    return s_near if _rises_over(s_near, dg, ddg, eta, deta, phi_i, flight) else 0.0


@inline_kernel
def _rises_over(s, dg, ddg, eta, deta, phi_i, flight):
    """Whether g' > 0 over [t, t + s] is proved: g' + g'' u - M3 u^2 / 2 is concave in u,
    so its value at s decides."""
    m3 = gap_jerk_bound(eta, deta, phi_i, flight, s)
    return dg + s * (ddg - 0.5 * m3 * s) > 0.0


@inline_kernel
def safe_root_estimate(t, g, dg, ddg):
    """The root of g near t to second order, t - d - (g'' / 2g') d^2 with d = g / g', one
    float below it (the safe side of a rising gap): where a root search started a hair from
    the root begins, so that it is often done at its first point."""
    d = g / dg
    return np.nextafter(t - d - (0.5 * ddg / dg) * d * d, -math.inf)


@inline_kernel
def safe_root_estimate3(t, g, dg, ddg, d3g):
    """``safe_root_estimate`` improved by one Newton step on the cubic Taylor polynomial at
    t (the root to fourth order): for an approach step that ended some way past the root."""
    d = g / dg
    u = -d - (0.5 * ddg / dg) * d * d
    slope = dg + u * (ddg + 0.5 * d3g * u)
    if slope > 0.0:
        u -= (g + u * (dg + u * (0.5 * ddg + u * d3g / 6.0))) / slope
    return np.nextafter(t + u, -math.inf)


@inline_kernel
def gap_derivatives(t, eta, deta, flight, phi_i):
    """The gap's second, third and fourth derivatives at time t from the equation of motion
    (eta^(3) = b Omega cos(Omega t) - 2 a eta'' - omega^2 eta',
    eta^(4) = -b Omega^2 sin(Omega t) - 2 a eta^(3) - omega^2 eta'')."""
    w_f = flight.forcing_omega
    sin_t = math.sin(w_f * t) if flight.forced else 0.0
    cos_t = math.cos(w_f * t) if flight.forced else 0.0
    g2 = 0.0
    g3 = 0.0
    g4 = 0.0
    for j in range(phi_i.shape[0]):
        w2 = flight.omega[j] * flight.omega[j]
        a2 = 2.0 * flight.decay[j]
        acc = flight.b[j] * sin_t - a2 * deta[j] - w2 * eta[j]
        jerk = flight.b[j] * w_f * cos_t - a2 * acc - w2 * deta[j]
        g2 += phi_i[j] * acc
        g3 += phi_i[j] * jerk
        g4 -= phi_i[j] * (flight.b[j] * w_f * w_f * sin_t + a2 * jerk + w2 * acc)
    return g2, g3, g4


@inline_kernel
def newton_bisect_step(x, f, df, lo, hi):
    """One safeguarded Newton step for f = 0 inside [lo, hi]; bisect when Newton leaves it."""
    if df != 0.0:
        xn = x - f / df
        if lo < xn < hi:
            return xn
    return 0.5 * (lo + hi)


@inline_kernel
def bracket_step(x, f, df, safe, unsafe, noise, xtol, hops):
    """One step of the root search of f on the bracket (safe: f <= 0 there, unsafe: f > 0);
    returns (safe, unsafe, next x, done, hops).

    Done when f(x) <= 0 and the root is within the target of x (the bracket, or Newton's
    step, below it) and as close as float64 can tell: Newton's step below two rounding units
    of f (unit = u S = noise u / GAP_NOISE) or below the spacing of the floats at x.  The
    target is ``xtol``; once |f| is at its rounding level (``noise``) it is
    max(xtol, unit / |f'|) -- near grazing (small f') that is the only limit float64 sets,
    so time_rtol cannot hold there.  From a point that close on the unsafe side the next aims
    one rounding unit past Newton's root, twice as far at each consecutive miss (``hops``),
    so the search ends on the safe side, next to the root: an impact's state is never inside
    the stop, a contact's exit never still in it.  When no float lies strictly inside the
    bracket the next x is its safe end.
    """
    if f > 0.0 and x == safe:
        return safe, unsafe, x, True, hops     # a re-evaluated safe end: nothing closer
    if f <= 0.0:
        safe = x
    else:
        unsafe = x
    gap = abs(unsafe - safe)
    unit = noise * (UNIT_ROUNDOFF / GAP_NOISE)
    width = xtol
    if abs(f) <= noise and df != 0.0:
        width = max(xtol, unit / abs(df))
    if f <= 0.0:
        hops = 0
        spacing = np.nextafter(abs(x), math.inf) - abs(x)
        if gap <= width or -f <= min(width, max(2.0 * unit / abs(df), spacing)) * abs(df):
            return safe, unsafe, x, True, hops
    lo = min(safe, unsafe)
    hi = max(safe, unsafe)
    xn = 0.5 * (lo + hi)
    if df != 0.0:
        if f > 0.0:
            xn = x - f / df
            if f <= max(noise, xtol * abs(df)):
                past = xn + math.copysign(unit / abs(df) * 2.0 ** hops, safe - unsafe)
                xn = past if past != xn else np.nextafter(xn, safe)
                hops += 1
        else:
            xn = _rounded_towards(x, -f / df, safe - unsafe)
        if not lo < xn < hi:
            xn = 0.5 * (lo + hi)
    if gap <= width or not lo < xn < hi:
        xn = safe
    return safe, unsafe, xn, False, hops


@inline_kernel
def _rounded_towards(x, d, direction):
    """x + d rounded to the float on the side of ``direction`` (x + d exactly otherwise):
    Newton's iterate from the safe side of a root rounded back to that side, so that once
    Newton is accurate to the spacing of the floats the next point ends the search instead
    of landing past the root half the time (TwoSum gives the rounding error exactly)."""
    s = x + d
    bv = s - x
    err = (x - (s - bv)) + (d - bv)
    if err * direction > 0.0:
        return np.nextafter(s, direction * math.inf)
    return s


@kernel
def refine_gap_root(lo, hi, g_lo, g_hi, guess, base, flight, phi_i, time_rtol, time_scale,
                    eta_out, deta_out):
    """Root of g in [lo, hi] (g_lo < 0 < g_hi) of the flight from ``base``, its state into
    (eta_out, deta_out); returns (time, ok, iterations).  The search starts at ``guess`` if
    that is inside the bracket, else at the secant point.

    Safeguarded Newton on the bracket (``bracket_step``): the time returned has g <= 0 and
    is within time_rtol (|t| + time_scale) of the root, or, near grazing, within the
    resolution of float64 g (the error is then about 4 u (1 + sum |phi_j eta_j|) / |g'|).
    """
    x = guess if lo < guess < hi else hi - g_hi * (hi - lo) / (g_hi - g_lo)
    safe = lo
    unsafe = hi
    hops = 0
    for it in range(MAX_ROOT_ITERATIONS):
        flight_state(x - base.t, base.phase, base.eta, base.deta, flight, eta_out, deta_out)
        g = dot(phi_i, eta_out) - 1.0
        dg = dot(phi_i, deta_out)
        xtol = time_rtol * (abs(x) + time_scale)
        safe, unsafe, x_next, done, hops = bracket_step(x, g, dg, safe, unsafe,
                                                       gap_noise(phi_i, eta_out), xtol, hops)
        if done:
            return x, True, it + 1
        x = x_next
    return x, False, MAX_ROOT_ITERATIONS


@kernel
def refine_gap_maximum(t_a, t_b, dg_a, dg_b, base, flight, phi_i, eta_work, deta_work):
    """Largest g on [t_a, t_b] where g' goes from > 0 to <= 0 (safeguarded Newton on g');
    returns (g_max, evaluations)."""
    lo = t_a
    hi = t_b
    x = lo - dg_a * (hi - lo) / (dg_b - dg_a)
    g = -math.inf
    for it in range(MAX_GRAZE_ITERATIONS):
        flight_state(x - base.t, base.phase, base.eta, base.deta, flight, eta_work, deta_work)
        g = dot(phi_i, eta_work) - 1.0
        dg = dot(phi_i, deta_work)
        if dg > 0.0:
            lo = x
        else:
            hi = x
        ddg = gap_curvature(x, eta_work, deta_work, flight, phi_i)
        xn = newton_bisect_step(x, dg, ddg, lo, hi)
        if abs(xn - x) <= 1e-12 * (abs(x) + 1.0) or hi - lo <= 1e-12 * (abs(x) + 1.0):
            return g, it + 1
        x = xn
    return g, MAX_GRAZE_ITERATIONS
