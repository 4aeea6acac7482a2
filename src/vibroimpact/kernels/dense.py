"""Dense output of the generic integrators, and event location on it.

The last step's interpolant y(theta) = sum_m w_m(theta) V[m], theta in [0, 1]: RK4 a cubic
Hermite from both ends' states and derivatives (V = ya, fa, yb, fb); DOPRI5 its 4th order
continuous extension (V = ya, K1..K7; Shampine's coefficients as in scipy's RK45).  An event
function linear in the state (the gap, its rate, the held contact force) is then a scalar
functional of theta, whose root is refined by safeguarded Newton.
"""

import math
from collections import namedtuple

import numpy as np

from ._jit import inline_kernel, kernel
from .events import bracket_step
from .steppers import RK4

MAX_ROOT_ITERATIONS = 200

Functional = namedtuple("Functional", ("proj", "gamma", "delta", "omega"))
"""f(theta) = sum_m w_m(theta) proj[m] + gamma sin(omega t(theta)) + delta on the last step,
proj[m] the event function's linear part applied to V[m] (``project``)."""

# Dormand-Prince dense-output matrix P (rows K1..K7, columns theta^1..theta^4).
_DP_P = np.array([
    [1.0, -8048581381.0 / 2820520608.0, 8663915743.0 / 2820520608.0,
     -12715105075.0 / 11282082432.0],
    [0.0, 0.0, 0.0, 0.0],
    [0.0, 131558114200.0 / 32700410799.0, -68118460800.0 / 10900136933.0,
     87487479700.0 / 32700410799.0],
    [0.0, -1754552775.0 / 470086768.0, 14199869525.0 / 1410260304.0,
     -10690763975.0 / 1880347072.0],
    [0.0, 127303824393.0 / 49829197408.0, -318862633887.0 / 49829197408.0,
     701980252875.0 / 199316789632.0],
    [0.0, -282668133.0 / 205662961.0, 2019193451.0 / 616988883.0,
     -1453857185.0 / 822651844.0],
    [0.0, 40617522.0 / 29380423.0, -110615467.0 / 29380423.0, 69997945.0 / 29380423.0],
])


@inline_kernel
def weights(method, theta, h, w, dw):
    """Interpolant y(theta) = sum_m w[m] V[m] on the last step, and dw = d w / d theta;
    returns the number of vectors."""
    if method == RK4:
        t2 = theta * theta
        t3 = t2 * theta
        w[0] = 2.0 * t3 - 3.0 * t2 + 1.0
        w[1] = h * (t3 - 2.0 * t2 + theta)
        w[2] = -2.0 * t3 + 3.0 * t2
        w[3] = h * (t3 - t2)
        dw[0] = 6.0 * t2 - 6.0 * theta
        dw[1] = h * (3.0 * t2 - 4.0 * theta + 1.0)
        dw[2] = -6.0 * t2 + 6.0 * theta
        dw[3] = h * (3.0 * t2 - 2.0 * theta)
        return 4
    w[0] = 1.0
    dw[0] = 0.0
    for k in range(7):
        p = _DP_P[k]
        w[k + 1] = h * theta * (p[0] + theta * (p[1] + theta * (p[2] + theta * p[3])))
        dw[k + 1] = h * (p[0] + theta * (2.0 * p[1] + theta * (3.0 * p[2] + theta * 4.0 * p[3])))
    return 8


@inline_kernel
def interpolate(V, nv, w, out, count):
    """out[:count] = sum_m w[m] V[m, :count]."""
    for i in range(count):
        acc = 0.0
        for q in range(nv):
            acc += w[q] * V[q, i]
        out[i] = acc


@inline_kernel
def project(V, nv, alpha, beta, n, proj):
    """proj[m] = alpha . V[m, :n] + beta . V[m, n:2n] (a linear functional of each vector)."""
    for q in range(nv):
        acc = 0.0
        for j in range(n):
            acc += alpha[j] * V[q, j] + beta[j] * V[q, n + j]
        proj[q] = acc


@inline_kernel
def evaluate(theta, step, fn, w, dw):
    """(value, d value / d theta) of the functional ``fn`` at theta of ``step``."""
    h = step.h
    nv = weights(step.method, theta, h, w, dw)
    proj = fn.proj
    gamma = fn.gamma
    f = fn.delta
    df = 0.0
    for q in range(nv):
        f += w[q] * proj[q]
        df += dw[q] * proj[q]
    if gamma != 0.0:
        om = fn.omega
        arg = om * (step.t + theta * h)
        f += gamma * math.sin(arg)
        df += gamma * om * h * math.cos(arg)
    return f, df


@kernel
def locate(lo, hi, f_lo, f_hi, step, fn, noise, xtol, w, dw):
    """Root theta in [lo, hi] of the functional on the interpolant, f_lo and f_hi of opposite
    signs (f_lo != 0): safeguarded Newton on the bracket (``events.bracket_step``), ending
    where f <= 0 (before an entry, after an exit or a release); returns (theta, iterations,
    converged)."""
    x = lo - f_lo * (hi - lo) / (f_hi - f_lo)
    if not (lo <= x <= hi):
        x = 0.5 * (lo + hi)
    safe, unsafe = (lo, hi) if f_lo < 0.0 else (hi, lo)
    hops = 0
    for it in range(MAX_ROOT_ITERATIONS):
        f, df = evaluate(x, step, fn, w, dw)
        safe, unsafe, x_next, done, hops = bracket_step(x, f, df, safe, unsafe, noise, xtol,
                                                       hops)
        if done:
            return x, it + 1, True
        x = x_next
    return x, MAX_ROOT_ITERATIONS, False
