"""The penalty contact's stiff mode in closed form: a certified step of the contact phase that
the spring's own oscillation does not throttle (held_phase.contact_step).

Pressed on a spring of stiffness K, the beam has one mode of frequency ~ sqrt(K U) (the
stiff mode, ``stick.stiff_mode``) that carries nearly all of the penetration g.  A Taylor
bound on g'' summed over every mode (held_phase._step_end) is ~ K U times the depth, so it
cuts a contact of K = 1e12 into ~5 steps.  Here g is split, from the step's start t_a
(u = t - t_a), into

    g(t) = H(u) + r(u),   H(u) = Re(w e^{d u}),   w = c_s (z_s(t_a) - z_p(t_a)),

H the stiff mode's free oscillation (d = d_s: a damped sinusoid, exact) and r the soft
remainder: l0, every other mode and the stiff mode's steady forced response z_p (slow, at
Omega), with |r''| <= M2 and |r''''| <= M4 over the window (``stick.stick_soft_bounds``).

Certificate.  Taylor's theorem on r alone gives, for u in [0, h],

    |g(u) - E(u)| <= M2 h^2 / 2 =: a,   E(u) = H(u) + r(t_a) + r'(t_a) u,

E known in closed form.  The step's promise (as for every step: no exit deeper than
allow = penetration_tol (|l0| + 1) is missed) is then a statement about E alone: with
F = E - a + c, c <= 3 allow / 4, if F >= -allow / 4 on [0, u] then g >= E - a = F - c >= -allow
there.  Where E's roots lie follows from its shape: E'' = H'' = Re(w d^2 e^{d u}) =
|w d^2| e^{Re(d) u} cos(Im(d) u + arg(w d^2)) changes sign only at the closed-form times where
that cosine vanishes, every pi / Im(d).  Between two of them E is concave or convex, so
``first_root`` decides each piece with one or two evaluations of E (concave: positive at both
ends means positive throughout; convex: positive at its minimum, the root of the monotone
E') and finds the first root on the one piece that holds it, returning a point where F has
fallen past it to [-allow / 4, 0] on a stretch where F falls monotonically (so F >= -allow / 4
up to there), or the window's end with F > 0 throughout.  Each evaluation is one complex
exponential; the contact's full state is propagated only at the step's end.

Steps.  ``stiff_step`` tries the tight band first: a <= allow / 4 over the window up to the
first root of F = E + allow / 2; then g <= F - allow / 2 + a < 0 there: the exit is bracketed
(K = 1e12: the whole contact in one step).  The exit itself is then located on
E3 = E + r''(t_a) u^2 / 2 + r'''(t_a) u^3 / 6, |g - E3| <= M4 u^4 / 24, and checked on g by the
caller; the deepest point likewise (Newton on E3' from the stiff mode's own maximum), its
value taken from E3 where that bound is below rounding.  Where the soft modes' curvature is
larger (K ~ 1e6) the band is what the step to the estimated exit needs, capped at half of
what g(t_a) allows, and the step ends at F's first root with c = 3 allow / 4: near the exit
these steps converge quadratically, as the Taylor steps do.
"""

import cmath
import math

from ._jit import inline_kernel, kernel
from .events import MAX_GRAZE_ITERATIONS, MAX_ROOT_ITERATIONS, newton_bisect_step
from .stick import stick_soft_bounds, stick_soft_rates, stiff_forced

MAX_PIECES = 8          # a window of two periods has at most 5 pieces
EPS = 2.220446049250313e-16


@kernel
def stiff_step(t_a, g_a, dg_a, h_prev, t_end, system, tol, z):
    """The stiff mode's certified step of the contact from t_a (g = g_a, g' = dg_a, state z):
    (t_b, located, u_m, g_m).  t_b ends the step (t_a where nothing is proved: g_a <= -allow/2);
    located: the tight band bracketed the exit and t_b is its estimate on E3 (to be checked on
    g); u_m: the stiff mode's first maximum in the step (refined on E3 where located), -1 if
    none; g_m: the deepest penetration there where E3 gives it to rounding (its remainder
    M4 u_m^4 / 24 <= 4 eps g_m, Newton's step on E3' below 1e-8 of the step), else -inf."""
    d = system.d[system.stiff]
    sin_t = math.sin(system.forcing_omega * t_a)
    cos_t = math.cos(system.forcing_omega * t_a)
    zp = stiff_forced(sin_t, cos_t, system)
    w, r0, r1 = stiff_split(g_a, dg_a, z[system.stiff] - zp, system)
    horizon = min(2.0 * h_prev, t_end - t_a)
    width = min(horizon, 2.0 * math.pi / d.imag)
    allow = tol.penetration * (abs(system.l0) + abs(system.beta) + 1.0)
    slack = 0.25 * allow
    if not g_a + 2.0 * slack > 0.0:
        return t_a, False, -1.0, -math.inf
    floor = 4.0 * EPS * (abs(t_a) + width)
    m2, m4 = stick_soft_bounds(z, system, width)
    # tight: band <= allow/4, F = E + allow/2 -> g <= -allow/4 at the root: the exit bracketed
    u, found = first_root(w, d, r0 + 2.0 * slack, r1, width, slack, floor)
    band = 0.5 * m2 * u * u
    located = found and band <= slack and u < t_end - t_a
    r2 = 0.0
    r3 = 0.0
    if band > slack:
        # loose: F = E - band + 3 allow/4, band at most half of what g_a + 3 allow/4 leaves
        budget = 0.5 * (g_a + 3.0 * slack)
        if band > budget:
            u = math.sqrt(2.0 * budget / m2)
            band = budget
        u, _ = first_root(w, d, r0 - band + 3.0 * slack, r1, u, slack, floor)
    elif located:
        r2, r3 = stick_soft_rates(sin_t, cos_t, z, zp, system)
        u = _cubic_root(u, w, d, r0, r1, r2, r3, floor)
    t_b = t_end if u >= t_end - t_a else t_a + u
    u_m = _free_maximum(w, d)
    g_m = -math.inf
    if located and u_m < u:
        u_m, g_m = _cubic_maximum(u_m, u, w, d, r0, r1, r2, r3)
        if not (0.0 < u_m < u and m4 * u_m ** 4 / 24.0 <= 4.0 * EPS * g_m):
            g_m = -math.inf
    if not u_m < u:
        u_m = -1.0
    return t_b, located, u_m, g_m


@inline_kernel
def stiff_split(g_a, dg_a, y_a, system):
    """(w, r(t_a), r'(t_a)): the stiff mode's free oscillation H(u) = Re(w e^{d u}) from t_a
    (y_a = z_s - z_p there) and the soft remainder's value and slope, from g, g' at t_a."""
    k = system.stiff
    w = system.c[k] * y_a
    return w, g_a - w.real, dg_a - (w * system.d[k]).real


@kernel
def first_root(w, d, c0, c1, width, slack, floor):
    """The first u in (0, width] where F = Re(w e^{d u}) + c0 + c1 u reaches zero, returned at
    a point with F in [-slack, 0] past the root (F > 0 before it); (width, False) if F stays
    positive on [0, width].  Needs F(0) > 0; floor: the resolution of u."""
    half = math.pi / d.imag
    q, concave = _first_piece(w, d)
    p = 0.0
    df_p = (w * d).real + c1
    for _ in range(MAX_PIECES):
        end = min(q, width)
        f_q, df_q = _tangent(end, w, d, c0, c1)
        if not concave and df_p < 0.0 < df_q:
            # convex with an inner minimum: F falls to it, so a root is before it or nowhere
            u_m = _slope_root(p, end, p, w, d, c1)
            f_m, df_m = _tangent(u_m, w, d, c0, c1)
            if f_m <= 0.0:
                return _root_in(p, u_m, f_m, df_m, w, d, c0, c1, slack, floor), True
        elif f_q <= 0.0:
            # concave, or convex and falling: one root in (p, end], F falling past it
            return _root_in(p, end, f_q, df_q, w, d, c0, c1, slack, floor), True
        if end >= width:
            return width, False
        p, df_p = end, df_q
        q += half
        concave = not concave
    return p, False                    # not reached: the window is at most two periods


@inline_kernel
def _free_maximum(w, d):
    """The first u >= 0 where H = Re(w e^{d u}) has a maximum: H' = |w d| e^{Re(d) u}
    cos(Im(d) u + arg(w d)) falls through zero where that angle is pi / 2 (mod 2 pi)."""
    x = 0.5 * math.pi - cmath.phase(w * d)
    return (x - 2.0 * math.pi * math.floor(x / (2.0 * math.pi))) / d.imag


@kernel
def _cubic_maximum(x, span, w, d, r0, r1, r2, r3):
    """E3's maximum near x (H's own, ``_free_maximum``) by Newton on E3': (its time, E3 there)
    once Newton's step is below 1e-8 span with E3'' < 0, else (x, -inf)."""
    for _ in range(4):
        e, de, dde = _cubic(x, w, d, r0, r1, r2, r3)
        if not dde < 0.0:
            break
        if abs(de) <= 1e-8 * span * -dde:
            return x, e
        x -= de / dde
    return x, -math.inf


@inline_kernel
def _tangent(u, w, d, c0, c1):
    """F(u) = Re(w e^{d u}) + c0 + c1 u and F'(u)."""
    e = w * cmath.exp(d * u)
    return e.real + c0 + c1 * u, (e * d).real + c1


@inline_kernel
def _first_piece(w, d):
    """(end of the first piece of constant sign of H'', whether H'' <= 0 on it)."""
    om = d.imag
    phase = cmath.phase(w * d * d)
    x = 0.5 * math.pi - phase
    first = (x - math.pi * math.floor(x / math.pi)) / om
    if not first > 0.0:
        first = math.pi / om
    return first, math.cos(0.5 * om * first + phase) <= 0.0


@kernel
def _root_in(lo, hi, f, df, w, d, c0, c1, slack, floor):
    """The root of F in (lo, hi], F(lo) > 0 >= F(hi) = f, F falling through it: safeguarded
    Newton aimed at F = -slack / 2; returns the first iterate with F in [-slack, 0]."""
    x = hi
    for _ in range(MAX_ROOT_ITERATIONS):
        if f <= 0.0:
            hi = x
            if f >= -slack:
                return hi
        else:
            lo = x
        if hi - lo <= floor:
            return hi
        x = newton_bisect_step(x, f + 0.5 * slack, df, lo, hi)
        f, df = _tangent(x, w, d, c0, c1)
    return hi


@kernel
def _slope_root(lo, hi, x, w, d, c1):
    """Where F' = Re(w d e^{d u}) + c1 vanishes in [lo, hi] (a sign change there; F' monotone),
    by safeguarded Newton from x to 1e-9 of the interval."""
    xtol = 1e-9 * (hi - lo)
    rising = ((w * d * cmath.exp(d * lo)).real + c1) < 0.0
    if not lo < x < hi:
        x = 0.5 * (lo + hi)
    for _ in range(MAX_GRAZE_ITERATIONS):
        e = w * d * cmath.exp(d * x)
        f = e.real + c1
        if (f < 0.0) == rising:
            lo = x
        else:
            hi = x
        df = (e * d).real
        if abs(f) <= xtol * abs(df):
            return x               # Newton's own step is below the tolerance
        xn = newton_bisect_step(x, f, df, lo, hi)
        if abs(xn - x) <= xtol or hi - lo <= xtol:
            return xn
        x = xn
    return x


@inline_kernel
def _cubic(u, w, d, r0, r1, r2, r3):
    """E3 = H + r0 + r1 u + r2 u^2/2 + r3 u^3/6 (|g - E3| <= M4 u^4 / 24) and its first two
    derivatives."""
    e = w * cmath.exp(d * u)
    ed = e * d
    return (e.real + r0 + u * (r1 + u * (0.5 * r2 + u * r3 / 6.0)),
            ed.real + r1 + u * (r2 + 0.5 * u * r3), (ed * d).real + r2 + u * r3)


@kernel
def _cubic_root(u, w, d, r0, r1, r2, r3, floor):
    """E3's root by Newton from u, where E3 ~ -allow / 2 falls past it (first_root's point);
    u itself if Newton leaves [0, u]."""
    x = u
    for _ in range(8):
        e, de, _ = _cubic(x, w, d, r0, r1, r2, r3)
        if not de < 0.0:
            return u
        xn = x - e / de
        if not 0.0 <= xn <= u:
            return u
        if abs(xn - x) <= floor:
            return xn
        x = xn
    return x
