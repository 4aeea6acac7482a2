"""Certified event location for the gap g(t) = w(x_i, t) - 1.

Three small pieces (as in scipy's ``_ivp``): a bound that says how far the flight may go with
no impact, a safeguarded Newton refinement of a bracketed root, and a refinement of a local
maximum of g (for the grazing margin).

The bound.  For each mode, A_j = sqrt(eta_j'^2 + omega_j^2 eta_j^2) can grow at most at rate
|b_j| (damping only removes energy), so over [t, t + H]

    |g''| <= M2(H) = sum_j |phi_j(x_i)| (|b_j| + (1 + 2 zeta) omega_j (A_j + |b_j| H)).

Hence g(t + s) <= g + g' s + M2 s^2 / 2, and every s below the positive root of
g + g' s + M2 s^2 / 2 = penetration_tol is proved free of any penetration deeper than
``penetration_tol`` -- including two crossings inside one step, which a sign test misses.
Approaching a transversal crossing from below these steps converge quadratically.
"""

import math

from ._jit import kernel


@kernel
def curvature_bound(eta, deta, omega, abs_phi, abs_b, wfac, slope_b, horizon):
    """M2(H) above; ``wfac`` = (1 + 2 zeta) omega, ``slope_b`` = sum |phi| wfac |b|."""
    m2 = 0.0
    for j in range(omega.shape[0]):
        amp = math.sqrt(deta[j] * deta[j] + omega[j] * omega[j] * eta[j] * eta[j])
        m2 += abs_phi[j] * (abs_b[j] + wfac[j] * amp)
    return m2 + slope_b * horizon


@kernel
def certified_step(g, dg, m2, allowance, horizon):
    """Largest s <= horizon with g + dg s + m2 s^2/2 <= allowance (g < allowance)."""
    rhs = allowance - g
    if rhs <= 0.0:
        rhs = 0.5 * allowance
    if m2 <= 0.0:
        if dg <= 0.0:
            return horizon
        s = rhs / dg
    elif dg <= 0.0:
        s = (-dg + math.sqrt(dg * dg + 2.0 * m2 * rhs)) / m2
    else:
        s = 2.0 * rhs / (dg + math.sqrt(dg * dg + 2.0 * m2 * rhs))
    return s if s < horizon else horizon


@kernel
def newton_bisect_step(x, f, df, lo, hi):
    """One safeguarded Newton step for f = 0 inside [lo, hi]; bisect when Newton leaves it."""
    if df != 0.0:
        xn = x - f / df
        if lo < xn < hi:
            return xn
    return 0.5 * (lo + hi)
