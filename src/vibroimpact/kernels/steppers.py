"""One step of the generic integrators: the modal right-hand side in each phase, classical
RK4, Dormand-Prince 5(4) with its error control, and the starting step after an event.

The vector field (state y = eta, eta', then the N_AUX integrated scalars W, D, Q, L):

    eta'' + 2 zeta omega eta' + omega^2 eta = b sin(Omega t) - phi_i f,

f = K d^e (1 + c d') in CONTACT (d = phi_i . eta - 1, clipped to f >= 0), 0 in FLIGHT; HELD
removes the acceleration's component along phi_i (g'' = 0).  W is the work of the force, D
the damping dissipation (both only with ``audit``), Q = int f dt, L = int (f - K d^e) d' dt.
The scalars never enter the error norm, so the steps are the same with the audit on or off.
"""

import math
from collections import namedtuple

import numpy as np

from . import records as rec
from . import status as st
from ._jit import inline_kernel, kernel

RK4 = 0
DOPRI5 = 1
METHOD_CODES = {"rk4": RK4, "dopri5": DOPRI5}

FLIGHT = 0                 # phases of the vector field
CONTACT = 1
HELD = 2

N_AUX = 4                  # W, D, Q, L after eta and eta'

MODE_ROWS = ("w2", "dec2", "phi", "modal_force", "omega", "hold_eta", "hold_rate")
"""The rows of ``Dynamics.modes``, per mode j: omega_j^2, 2 zeta omega_j, phi_j(x_i), b_j,
omega_j, and the held contact force's coefficients (U lam = phi . a_free = hold_eta . eta +
hold_rate . eta' + phi_force sin(Omega t): hold_eta = -omega^2 phi, hold_rate = -2 zeta
omega phi)."""
W2, DEC2, PHI, FORCE, OMEGA, HOLD_ETA, HOLD_RATE = range(len(MODE_ROWS))

Dynamics = namedtuple("Dynamics", (
    "modes", "forced", "forcing_omega", "unit_u", "stiffness", "exponent", "contact_damping",
    "audit", "phi_force", "t_scale"))
"""The right-hand side's parameters, per scene: the per-mode constants ``modes`` (rows
``MODE_ROWS``), whether the force is on, Omega, U = sum phi_j^2 (all scene modes), the
penalty law (K, e, c; K = 0 for the other laws), ``audit`` (integrate W and D), phi_force =
phi . b and t_scale = 1 / max omega.  One array, not seven: numba updates the reference
count of every array in a tuple handed to an inlined function, and ``rhs`` runs four to
seven times per step (see ``integrate``'s note on speed)."""

Method = namedtuple("Method", ("code", "dt", "rtol", "atol", "max_step"))
"""RK4 (fixed step dt) or DOPRI5 (rtol, atol on eta and eta', steps at most max_step)."""

Control = namedtuple("Control", ("h", "last_rejected", "nonfinite", "restart"))
"""The step-size controller: the next dopri5 step, whether the last try was rejected (no
growth after a rejection), whether for non-finite values, and ``restart``: the derivative at
the step start must be evaluated afresh (after an event FSAL is void)."""

Step = namedtuple("Step", ("method", "t", "h", "t_next", "error"))
"""An accepted step: method code, start, length, end (t + h, or t_end exactly when the step
was clipped to it) and dopri5's error norm (0 for rk4 and for an event at the step start)."""

# Dormand-Prince 5(4): error weights (5th minus 4th order), as in scipy.integrate RK45.
_DP_E = np.array([-71.0 / 57600.0, 0.0, 71.0 / 16695.0, -71.0 / 1920.0, 17253.0 / 339200.0,
                  -22.0 / 525.0, 1.0 / 40.0])


@inline_kernel
def rhs(t, y, dy, phase, dyn):
    """dy = f(t, y) in the given phase.  The forcing sine is evaluated once."""
    modes = dyn.modes
    forced = dyn.forced
    stiff = dyn.stiffness
    expo = dyn.exponent
    cdamp = dyn.contact_damping
    n = modes.shape[1]
    s = math.sin(dyn.forcing_omega * t) if forced else 0.0
    for j in range(n):
        v = y[n + j]
        a = -modes[DEC2, j] * v - modes[W2, j] * y[j]
        if forced:
            a += modes[FORCE, j] * s
        dy[j] = v
        dy[n + j] = a
    q = 2 * n
    if phase == CONTACT:
        d = -1.0
        dd = 0.0
        for j in range(n):
            d += modes[PHI, j] * y[j]
            dd += modes[PHI, j] * y[n + j]
        if expo == 1.0 and cdamp == 0.0:
            # linear spring: K d also for d < 0 inside a stage (the smooth extension keeps
            # the order up to the exit event, which is located at d = 0)
            el = stiff * d
            f = el
        else:
            dp = d if d > 0.0 else 0.0
            el = stiff * dp if expo == 1.0 else stiff * dp ** expo
            f = el * (1.0 + cdamp * dd)
            if f < 0.0:
                f = 0.0
        for j in range(n):
            dy[n + j] -= modes[PHI, j] * f
        dy[q + 2] = f
        dy[q + 3] = (f - el) * dd
    else:
        dy[q + 2] = 0.0
        dy[q + 3] = 0.0
        if phase == HELD:
            pa = 0.0
            for j in range(n):
                pa += modes[PHI, j] * dy[n + j]
            c = pa / dyn.unit_u
            for j in range(n):
                dy[n + j] -= modes[PHI, j] * c
    if dyn.audit:
        pw = 0.0
        pd = 0.0
        for j in range(n):
            v = y[n + j]
            pw += modes[FORCE, j] * v
            pd += modes[DEC2, j] * v * v
        dy[q] = pw * s
        dy[q + 1] = pd
    else:
        dy[q] = 0.0
        dy[q + 1] = 0.0


@inline_kernel
def rk4_advance(t, h, ya, k1, k2, k3, k4, ytmp, out, phase, dyn):
    """One classical RK4 step of length h from (t, ya) with k1 = f(t, ya) given."""
    m = ya.shape[0]
    hh = 0.5 * h
    for i in range(m):
        ytmp[i] = ya[i] + hh * k1[i]
    rhs(t + hh, ytmp, k2, phase, dyn)
    for i in range(m):
        ytmp[i] = ya[i] + hh * k2[i]
    rhs(t + hh, ytmp, k3, phase, dyn)
    for i in range(m):
        ytmp[i] = ya[i] + h * k3[i]
    rhs(t + h, ytmp, k4, phase, dyn)
    h6 = h / 6.0
    for i in range(m):
        out[i] = ya[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])


@inline_kernel
def _dp_step(t, h, V, yb, ytmp, phase, dyn, rtol, atol):
    """One Dormand-Prince step from (t, V[0]) with V[1] = K1; fills V[2..7] (K2..K7, K7 =
    f(t + h, yb)) and yb; returns Hairer's error norm over eta and eta'."""
    ya = V[0]
    k1 = V[1]
    k2 = V[2]
    k3 = V[3]
    k4 = V[4]
    k5 = V[5]
    k6 = V[6]
    k7 = V[7]
    m = ya.shape[0]
    n2 = 2 * dyn.modes.shape[1]
    for i in range(m):
        ytmp[i] = ya[i] + h * (0.2 * k1[i])
    rhs(t + 0.2 * h, ytmp, k2, phase, dyn)
    for i in range(m):
        ytmp[i] = ya[i] + h * (3.0 / 40.0 * k1[i] + 9.0 / 40.0 * k2[i])
    rhs(t + 0.3 * h, ytmp, k3, phase, dyn)
    for i in range(m):
        ytmp[i] = ya[i] + h * (44.0 / 45.0 * k1[i] - 56.0 / 15.0 * k2[i] + 32.0 / 9.0 * k3[i])
    rhs(t + 0.8 * h, ytmp, k4, phase, dyn)
    for i in range(m):
        ytmp[i] = ya[i] + h * (19372.0 / 6561.0 * k1[i] - 25360.0 / 2187.0 * k2[i]
                               + 64448.0 / 6561.0 * k3[i] - 212.0 / 729.0 * k4[i])
    rhs(t + 8.0 / 9.0 * h, ytmp, k5, phase, dyn)
    for i in range(m):
        ytmp[i] = ya[i] + h * (9017.0 / 3168.0 * k1[i] - 355.0 / 33.0 * k2[i]
                               + 46732.0 / 5247.0 * k3[i] + 49.0 / 176.0 * k4[i]
                               - 5103.0 / 18656.0 * k5[i])
    rhs(t + h, ytmp, k6, phase, dyn)
    for i in range(m):
        yb[i] = ya[i] + h * (35.0 / 384.0 * k1[i] + 500.0 / 1113.0 * k3[i]
                             + 125.0 / 192.0 * k4[i] - 2187.0 / 6784.0 * k5[i]
                             + 11.0 / 84.0 * k6[i])
    rhs(t + h, yb, k7, phase, dyn)
    acc = 0.0
    for i in range(n2):
        e = h * (_DP_E[0] * k1[i] + _DP_E[2] * k3[i] + _DP_E[3] * k4[i] + _DP_E[4] * k5[i]
                 + _DP_E[5] * k6[i] + _DP_E[6] * k7[i])
        sc = atol + rtol * max(abs(ya[i]), abs(yb[i]))
        r = e / sc
        acc += r * r
    return math.sqrt(acc / n2)


@inline_kernel
def _rms_scaled(x, y0, n2, rtol, atol):
    acc = 0.0
    for i in range(n2):
        r = x[i] / (atol + rtol * abs(y0[i]))
        acc += r * r
    return math.sqrt(acc / n2)


@kernel
def _initial_step(t, ya, fa, ytmp, ftmp, phase, dyn, rtol, atol, h_max):
    """Hairer's starting step for an order-4 error estimator (scipy's select_initial_step)."""
    n2 = 2 * dyn.modes.shape[1]
    d0 = _rms_scaled(ya, ya, n2, rtol, atol)
    d1 = _rms_scaled(fa, ya, n2, rtol, atol)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, h_max)
    for i in range(ya.shape[0]):
        ytmp[i] = ya[i] + h0 * fa[i]
    rhs(t + h0, ytmp, ftmp, phase, dyn)
    acc = 0.0
    for i in range(n2):
        r = (ftmp[i] - fa[i]) / (atol + rtol * abs(ya[i]))
        acc += r * r
    d2 = math.sqrt(acc / n2) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** 0.2
    h = min(100.0 * h0, h1, h_max)
    if not h > 0.0:          # nan from a non-finite derivative: let the step loop report it
        h = h0
    return h


@inline_kernel
def restart(dyn, method, t_end, t, mode, ctl, ya, fa, ytmp, ftmp, counters):
    """Start afresh from (t, ya) after an event: fa = f there and, for dopri5, a new starting
    step (shortened after repeated contact decisions, like rk4's, so that the beam creeps
    on)."""
    rhs(t, ya, fa, mode.phase, dyn)
    counters[rec.EVALUATIONS] += 1
    h = ctl.h
    if method.code == DOPRI5:
        h = _initial_step(t, ya, fa, ytmp, ftmp, mode.phase, dyn, method.rtol, method.atol,
                          min(method.max_step, t_end - t))
        counters[rec.EVALUATIONS] += 1
        if mode.decisions >= 2:
            h *= 0.25 ** (mode.decisions - 1)
    return Control(h, ctl.last_rejected, ctl.nonfinite, False)


@inline_kernel
def take_step(dyn, method, limits, t, mode, ctl, V, yb, fb, ytmp, counters):
    """Try one step from (t, ya = V[0]) with fa = V[1] = f there: rk4 of dt (shortened after
    repeated contact decisions), dopri5 of the controller's h with its error test; the end
    state in yb, f there in fb (FSAL: dopri5's fb is V[7]).  Returns (status, accepted,
    control, step); a rejected dopri5 step shrinks the controller's h, a step that cannot
    advance t is a status.  The arrays come one by one: each array handed to an inlined
    function costs a reference-count update, and this runs every step."""
    phase = mode.phase
    decisions = mode.decisions
    t_end = limits.t_end
    if counters[rec.STEPS] + counters[rec.REJECTED_STEPS] >= limits.max_steps:
        return st.MAX_STEPS, False, ctl, Step(method.code, t, 0.0, t, 0.0)
    if method.code == RK4:
        h = method.dt * (0.25 ** (decisions - 1) if decisions >= 2 else 1.0)
    else:
        h = min(ctl.h, method.max_step)
    if h >= t_end - t:
        h = t_end - t
        t_b = t_end
    else:
        t_b = t + h
    if not t_b > t:
        # the step size underflowed (the error control cannot make progress at this time):
        # reported as nonfinite when the rejections were for non-finite values, as chatter
        # when contact decisions shrank it, else as max_steps
        if ctl.nonfinite:
            code = st.NONFINITE
        elif decisions >= 2:
            code = st.CHATTER
        else:
            code = st.MAX_STEPS
        return code, False, ctl, Step(method.code, t, h, t_b, 0.0)
    err = 0.0
    nonfinite = ctl.nonfinite
    if method.code == RK4:
        rk4_advance(t, h, V[0], V[1], V[4], V[5], V[6], ytmp, yb, phase, dyn)
        rhs(t_b, yb, fb, phase, dyn)
        counters[rec.EVALUATIONS] += 4
    else:
        err = _dp_step(t, h, V, yb, ytmp, phase, dyn, method.rtol, method.atol)
        counters[rec.EVALUATIONS] += 6
        if not err <= 1.0:
            counters[rec.REJECTED_STEPS] += 1
            nonfinite = not math.isfinite(err)
            fac = 0.2 if nonfinite else max(0.2, 0.9 * err ** -0.2)
            return (st.OK, False, Control(h * fac, True, nonfinite, ctl.restart),
                    Step(method.code, t, h, t_b, err))
        nonfinite = False
    counters[rec.STEPS] += 1
    return (st.OK, True, Control(ctl.h, ctl.last_rejected, nonfinite, ctl.restart),
            Step(method.code, t, h, t_b, err))


@inline_kernel
def grow_step(step, ctl):
    """The controller after an accepted step (dopri5: h times 0.9 err^-1/5, within [0.2, 10],
    not grown right after a rejection; rk4 keeps its dt)."""
    if step.method != DOPRI5:
        return ctl
    err = step.error
    fac = 10.0 if err == 0.0 else min(10.0, 0.9 * err ** -0.2)
    if ctl.last_rejected:
        fac = min(fac, 1.0)
    return Control(step.h * max(fac, 0.2), False, ctl.nonfinite, ctl.restart)
