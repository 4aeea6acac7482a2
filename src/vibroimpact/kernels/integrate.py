"""Generic compiled time integrators: fixed-step ``rk4`` and adaptive ``dopri5``.

They integrate the modal equations as an ODE (no closed forms), for every impact law:

    eta'' + 2 zeta omega eta' + omega^2 eta = b sin(Omega t) - phi_i f,

with f the penalty contact force K d^e (1 + c d'), d = g = phi_i . eta - 1 > 0, clipped to
f >= 0 (Hunt-Crossley must not pull), and f = 0 in flight.  Events are found the honest
ode45 way -- a sign change of the event function between step ends -- located on the step's
interpolant (RK4: cubic Hermite from both ends' states and derivatives; DOPRI5: its 4th
order continuous extension, Shampine's coefficients as in scipy's RK45), refined by
safeguarded Newton on that interpolant, and the integration restarts from the event state:

- flight, impulse/collocation: g up through 0 -> impact map (``impact.apply_impact``);
- flight, penalty: g up through 0 -> contact entry; contact: g down through 0 -> exit;
- held (sticking, R < 1): contact force lam = phi_i . a_free / U down through 0 -> release.

A sign test between step ends can miss two crossings inside one step (grazing); that is the
method's nature and is measured elsewhere (no certification here, unlike ``exact``).

State vector y (length 2n + 4): eta, eta', then four integrated scalars W (work of the
force), D (damping dissipation), Q (contact impulse, int f dt) and L (energy taken by the
contact damper, int (f - K d^e) d' dt).  The scalars never enter the error control, so the
steps are the same with the energy audit on or off.

Sticking follows ``exact``'s contact decision: after an impact, hold the beam on the stop when
R == 0, or the pre-impact velocity is below chatter_velocity_tol times the velocity scale, or
the next bounce would be shallower than penetration_tol, or the beam re-enters the stop within
one step of leaving it -- and only if lam > 0.  Held, the acceleration is the free one minus its
component along phi_i (so g'' = 0), integrated by the same method.

counters (float64, written): see ``records.COUNTER_NAMES``.  Kernels never raise: they return a
status code of ``status``.
"""

import math

import numpy as np

from . import status as st
from ._jit import inline_kernel, kernel
from .events import newton_bisect_step
from .decisions import (GAP_NOISE, MAX_CONTACT_DECISIONS, accumulation_point,
                        holds_after_impact, project_to_stop)
from . import records as rec
from .records import write_record, write_stick
from .flight import modal_energy
from .impact import PENALTY, apply_impact

RK4 = 0
DOPRI5 = 1
METHOD_CODES = {"rk4": RK4, "dopri5": DOPRI5}

FLIGHT = 0                 # phases
CONTACT = 1
HELD = 2

N_AUX = 4                  # W, D, Q, L after eta and eta'
MAX_ROOT_ITERATIONS = 200

# events handled after a step (or at once)
_EV_NONE = 0
_EV_IMPACT = 1
_EV_DECISION = 2
_EV_ENTRY = 3
_EV_EXIT = 4
_EV_RELEASE = 5

# Dormand-Prince 5(4): error weights (5th minus 4th order) and the dense-output matrix P
# (rows K1..K7, columns theta^1..theta^4), as in scipy.integrate RK45.
_DP_E = np.array([-71.0 / 57600.0, 0.0, 71.0 / 16695.0, -71.0 / 1920.0, 17253.0 / 339200.0,
                  -22.0 / 525.0, 1.0 / 40.0])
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
def _rhs(t, y, dy, phase, rp):
    """dy = f(t, y) in the given phase; rp = (n, w2, dec2, phi, b, forced, Omega, U, K, e,
    c, audit).  The forcing sine is evaluated once."""
    n, w2, dec2, phi, b, forced, om, unit_u, stiff, expo, cdamp, audit = rp
    s = math.sin(om * t) if forced else 0.0
    for j in range(n):
        v = y[n + j]
        a = -dec2[j] * v - w2[j] * y[j]
        if forced:
            a += b[j] * s
        dy[j] = v
        dy[n + j] = a
    q = 2 * n
    if phase == CONTACT:
        d = -1.0
        dd = 0.0
        for j in range(n):
            d += phi[j] * y[j]
            dd += phi[j] * y[n + j]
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
            dy[n + j] -= phi[j] * f
        dy[q + 2] = f
        dy[q + 3] = (f - el) * dd
    else:
        dy[q + 2] = 0.0
        dy[q + 3] = 0.0
        if phase == HELD:
            pa = 0.0
            for j in range(n):
                pa += phi[j] * dy[n + j]
            c = pa / unit_u
            for j in range(n):
                dy[n + j] -= phi[j] * c
    if audit:
        pw = 0.0
        pd = 0.0
        for j in range(n):
            v = y[n + j]
            pw += b[j] * v
            pd += dec2[j] * v * v
        dy[q] = pw * s
        dy[q + 1] = pd
    else:
        dy[q] = 0.0
        dy[q + 1] = 0.0


@inline_kernel
def _rk4_advance(t, h, ya, k1, k2, k3, k4, ytmp, out, phase, rp):
    """One classical RK4 step of length h from (t, ya) with k1 = f(t, ya) given."""
    m = ya.shape[0]
    hh = 0.5 * h
    for i in range(m):
        ytmp[i] = ya[i] + hh * k1[i]
    _rhs(t + hh, ytmp, k2, phase, rp)
    for i in range(m):
        ytmp[i] = ya[i] + hh * k2[i]
    _rhs(t + hh, ytmp, k3, phase, rp)
    for i in range(m):
        ytmp[i] = ya[i] + h * k3[i]
    _rhs(t + h, ytmp, k4, phase, rp)
    h6 = h / 6.0
    for i in range(m):
        out[i] = ya[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])


@inline_kernel
def _dp_step(t, h, V, yb, ytmp, phase, rp, n2, rtol, atol):
    """One Dormand-Prince step from (t, V[0]) with V[1] = K1; fills V[2..7] (K2..K7, K7 =
    f(t + h, yb)) and yb; returns Hairer's error norm over the first n2 components."""
    ya = V[0]
    k1 = V[1]
    k2 = V[2]
    k3 = V[3]
    k4 = V[4]
    k5 = V[5]
    k6 = V[6]
    k7 = V[7]
    m = ya.shape[0]
    for i in range(m):
        ytmp[i] = ya[i] + h * (0.2 * k1[i])
    _rhs(t + 0.2 * h, ytmp, k2, phase, rp)
    for i in range(m):
        ytmp[i] = ya[i] + h * (3.0 / 40.0 * k1[i] + 9.0 / 40.0 * k2[i])
    _rhs(t + 0.3 * h, ytmp, k3, phase, rp)
    for i in range(m):
        ytmp[i] = ya[i] + h * (44.0 / 45.0 * k1[i] - 56.0 / 15.0 * k2[i] + 32.0 / 9.0 * k3[i])
    _rhs(t + 0.8 * h, ytmp, k4, phase, rp)
    for i in range(m):
        ytmp[i] = ya[i] + h * (19372.0 / 6561.0 * k1[i] - 25360.0 / 2187.0 * k2[i]
                               + 64448.0 / 6561.0 * k3[i] - 212.0 / 729.0 * k4[i])
    _rhs(t + 8.0 / 9.0 * h, ytmp, k5, phase, rp)
    for i in range(m):
        ytmp[i] = ya[i] + h * (9017.0 / 3168.0 * k1[i] - 355.0 / 33.0 * k2[i]
                               + 46732.0 / 5247.0 * k3[i] + 49.0 / 176.0 * k4[i]
                               - 5103.0 / 18656.0 * k5[i])
    _rhs(t + h, ytmp, k6, phase, rp)
    for i in range(m):
        yb[i] = ya[i] + h * (35.0 / 384.0 * k1[i] + 500.0 / 1113.0 * k3[i]
                             + 125.0 / 192.0 * k4[i] - 2187.0 / 6784.0 * k5[i]
                             + 11.0 / 84.0 * k6[i])
    _rhs(t + h, yb, k7, phase, rp)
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
def _initial_step(t, ya, fa, ytmp, ftmp, phase, rp, n2, rtol, atol, h_max):
    """Hairer's starting step for an order-4 error estimator (scipy's select_initial_step)."""
    d0 = _rms_scaled(ya, ya, n2, rtol, atol)
    d1 = _rms_scaled(fa, ya, n2, rtol, atol)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, h_max)
    for i in range(ya.shape[0]):
        ytmp[i] = ya[i] + h0 * fa[i]
    _rhs(t + h0, ytmp, ftmp, phase, rp)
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
def _weights(method, theta, h, w, dw):
    """Interpolant y(theta) = sum_m w[m] V[m] on the last step, and dw = d w / d theta."""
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
def _interp(V, nv, w, out, count):
    for i in range(count):
        acc = 0.0
        for q in range(nv):
            acc += w[q] * V[q, i]
        out[i] = acc


@inline_kernel
def _project(V, nv, alpha, beta, n, proj):
    """proj[m] = alpha . V[m, :n] + beta . V[m, n:2n] (a linear functional of each vector)."""
    for q in range(nv):
        acc = 0.0
        for j in range(n):
            acc += alpha[j] * V[q, j] + beta[j] * V[q, n + j]
        proj[q] = acc


@inline_kernel
def _functional(method, theta, h, t_a, proj, gamma, delta, om, w, dw):
    """(value, d value / d theta) of sum w proj + gamma sin(Omega t) + delta on the step."""
    nv = _weights(method, theta, h, w, dw)
    f = delta
    df = 0.0
    for q in range(nv):
        f += w[q] * proj[q]
        df += dw[q] * proj[q]
    if gamma != 0.0:
        arg = om * (t_a + theta * h)
        f += gamma * math.sin(arg)
        df += gamma * om * h * math.cos(arg)
    return f, df


@kernel
def _locate(lo, hi, f_lo, f_hi, method, h, t_a, proj, gamma, delta, om, noise, xtol, w, dw):
    """Root theta in [lo, hi] of the functional on the interpolant, f_lo and f_hi of opposite
    signs (f_lo != 0): safeguarded Newton; returns (theta, iterations, converged)."""
    x = lo - f_lo * (hi - lo) / (f_hi - f_lo)
    if not (lo <= x <= hi):
        x = 0.5 * (lo + hi)
    neg_lo = f_lo < 0.0
    for it in range(MAX_ROOT_ITERATIONS):
        f, df = _functional(method, x, h, t_a, proj, gamma, delta, om, w, dw)
        if abs(f) <= noise:
            return x, it + 1, True
        if (f < 0.0) == neg_lo:
            lo = x
        else:
            hi = x
        xn = newton_bisect_step(x, f, df, lo, hi)
        if abs(xn - x) <= xtol or hi - lo <= xtol:
            return xn, it + 1, True
        x = xn
    return x, MAX_ROOT_ITERATIONS, False


@inline_kernel
def _dot(a, y, off, n):
    s = 0.0
    for j in range(n):
        s += a[j] * y[off + j]
    return s


@inline_kernel
def _abs_dot(a, y, off, n):
    s = 0.0
    for j in range(n):
        s += abs(a[j] * y[off + j])
    return s


@inline_kernel
def _free_gap_acc(t, y, n, w2, dec2, phi, pb, forced, om):
    """phi . a_free(t, y) (the gap curvature in flight; U times the held contact force)."""
    s = 0.0
    for j in range(n):
        s -= phi[j] * (dec2[j] * y[n + j] + w2[j] * y[j])
    if forced:
        s += pb * math.sin(om * t)
    return s


@inline_kernel
def _energy(y, n, omega):
    return modal_energy(y[:n], y[n:2 * n], omega)


@kernel
def run_integrator(method, omega, decay, phi_i, b, forcing_omega, forced,
                   law, restitution, colloc, unit_u, stiffness, exponent, contact_damping,
                   eta, deta, t_start, t_end, t_record, sample_times, samples, impacts, sticks,
                   dt, rtol, atol, max_step, penetration_tol, time_rtol, chatter_velocity_tol,
                   max_impacts, max_steps, audit, counters):
    """Integrate from (eta, deta) at t_start to t_end or a stopping status (``rk4`` with
    ``method`` = RK4 and fixed step ``dt``; ``dopri5`` with ``method`` = DOPRI5 and rtol, atol,
    max_step).  On return eta/deta hold the state at counters[0]; impacts[:counters[2]] the
    records (IMPACT_FIELDS; penalty: one per contact, an unfinished one included, with
    impulse = -int f dt, the sign convention of the impact laws' (v+ - v-)/U and of exact),
    sticks[:counters[9]] the held intervals, samples[:counters[3]] (eta, eta') at
    sample_times.  ``audit`` integrates the work of the force and the damping dissipation.
    """
    n = omega.shape[0]
    n2 = 2 * n
    m = n2 + N_AUX
    q = n2
    cap = impacts.shape[0]
    stick_cap = sticks.shape[0]
    n_samples = sample_times.shape[0]
    penalty = law == PENALTY
    w2 = omega * omega
    dec2 = 2.0 * decay
    zeros = np.zeros(n)
    alpha_l = -w2 * phi_i
    beta_l = -dec2 * phi_i
    pb = 0.0
    if forced:
        for j in range(n):
            pb += phi_i[j] * b[j]
    rp = (n, w2, dec2, phi_i, b, forced, forcing_omega, unit_u, stiffness, exponent,
          contact_damping, audit)
    t_scale = 1.0 / omega.max()
    eps4 = 4.0 * 2.220446049250313e-16

    V = np.zeros((8, m))       # rk4: ya, fa, yb, fb, k2, k3, k4 ; dopri5: ya, K1..K7
    ya = V[0]
    fa = V[1]
    yb = V[2] if method == RK4 else np.zeros(m)
    fb = V[3] if method == RK4 else V[7]
    ye = np.zeros(m)           # event state
    ytmp = np.zeros(m)
    ftmp = np.zeros(m)
    work_c = np.zeros(n)
    wv = np.zeros(8)
    dwv = np.zeros(8)
    proj = np.zeros(8)
    proj2 = np.zeros(8)
    for j in range(n):
        ya[j] = eta[j]
        ya[n + j] = deta[j]

    t_a = t_start
    phase = FLIGHT
    g_a = _dot(phi_i, ya, 0, n) - 1.0
    dg_a = _dot(phi_i, ya, n, n)
    lam_a = 0.0
    need_f = True
    h_ctrl = dt
    h_max = max_step
    last_rejected = False
    nonfinite_reject = False
    leaving = False
    decisions = 0
    stall = 0
    t_last_event = -math.inf
    t_imp1 = -math.inf
    t_imp2 = -math.inf
    lam_start = 0.0
    stick_reported = t_start
    c_start = 0.0              # penalty contact in progress
    c_v = 0.0
    c_e = 0.0
    c_q = 0.0
    maxpen = 0.0

    n_impacts = 0
    n_rec = 0
    n_stick = 0
    steps = 0
    rejected = 0
    evals = 0
    root_iters = 0
    min_v = math.inf
    lost = 0.0
    status = st.OK

    k = 0
    while k < n_samples and sample_times[k] <= t_a:
        for i in range(n2):
            samples[k, i] = ya[i]
        k += 1

    if penalty and g_a > GAP_NOISE * (1.0 + _abs_dot(phi_i, ya, 0, n)):
        # starts inside the stop (a resumed or continued run): a contact from t_start
        phase = CONTACT
        c_start = t_a
        c_v = dg_a
        c_e = _energy(ya, n, omega)
        c_q = ya[q + 2]
        maxpen = g_a
        n_impacts += 1
        min_v = min(min_v, dg_a)

    while t_a < t_end:
        if need_f:
            _rhs(t_a, ya, fa, phase, rp)
            evals += 1
            need_f = False
            if method == DOPRI5:
                # restart after an event: FSAL is void, the step is guessed afresh (shortened
                # after repeated contact decisions, like rk4's, so that the beam creeps on)
                h_ctrl = _initial_step(t_a, ya, fa, ytmp, ftmp, phase, rp, n2, rtol, atol,
                                       min(h_max, t_end - t_a))
                evals += 1
                if decisions >= 2:
                    h_ctrl *= 0.25 ** (decisions - 1)
        ev = _EV_NONE
        theta = 0.0
        h = 0.0
        err = 0.0
        t_b = t_a
        if phase == FLIGHT and g_a >= 0.0 and dg_a > 0.0:
            # touching the stop and moving into it: the event is now
            ev = _EV_ENTRY if penalty else _EV_IMPACT
        else:
            if steps + rejected >= max_steps:
                status = st.MAX_STEPS
                break
            if method == RK4:
                h = dt * (0.25 ** (decisions - 1) if decisions >= 2 else 1.0)
            else:
                h = min(h_ctrl, h_max)
            if h >= t_end - t_a:
                h = t_end - t_a
                t_b = t_end
            else:
                t_b = t_a + h
            if not t_b > t_a:
                # the step size underflowed (the error control cannot make progress at this
                # time): reported as nonfinite when the rejections were for non-finite
                # values, as chatter when contact decisions shrank it, else as max_steps
                if nonfinite_reject:
                    status = st.NONFINITE
                elif decisions >= 2:
                    status = st.CHATTER
                else:
                    status = st.MAX_STEPS
                break
            if method == RK4:
                _rk4_advance(t_a, h, ya, fa, V[4], V[5], V[6], ytmp, yb, phase, rp)
                _rhs(t_b, yb, fb, phase, rp)
                evals += 4
            else:
                err = _dp_step(t_a, h, V, yb, ytmp, phase, rp, n2, rtol, atol)
                evals += 6
                if not err <= 1.0:
                    rejected += 1
                    nonfinite_reject = not math.isfinite(err)
                    fac = 0.2 if nonfinite_reject else max(0.2, 0.9 * err ** -0.2)
                    h_ctrl = h * fac
                    last_rejected = True
                    continue
                nonfinite_reject = False
            steps += 1
            g_b = _dot(phi_i, yb, 0, n) - 1.0
            dg_b = _dot(phi_i, yb, n, n)
            if not (math.isfinite(g_b) and math.isfinite(dg_b)
                    and math.isfinite(_energy(yb, n, omega))):
                status = st.NONFINITE
                break
            # --- event detection on [t_a, t_b]
            noise_g = GAP_NOISE * (1.0 + _abs_dot(phi_i, ya, 0, n))
            xtol = max(time_rtol * (abs(t_a) + t_scale) / h, eps4)
            lam_b = 0.0
            if phase == FLIGHT:
                rigid = not penalty
                into = g_b > 0.0
                if rigid and leaving and g_b <= GAP_NOISE * (1.0 + _abs_dot(phi_i, yb, 0, n)):
                    into = False           # rounding just after an impact, not a new one
                if into and g_a < 0.0 and not (rigid and leaving):
                    nv = _weights(method, 0.0, h, wv, dwv)
                    _project(V, nv, phi_i, zeros, n, proj)
                    theta, its, ok = _locate(0.0, 1.0, g_a, g_b, method, h, t_a, proj, 0.0,
                                             -1.0, forcing_omega, noise_g, xtol, wv, dwv)
                    root_iters += its
                    if not ok:
                        status = st.ROOT_FAILED
                        break
                    ev = _EV_ENTRY if penalty else _EV_IMPACT
                elif into:
                    # at the step start (theta = 0): a penalty contact re-entered at once, or
                    # a rigid stop re-entered within one step of leaving it (contact decision)
                    ev = _EV_ENTRY if penalty else _EV_DECISION
            elif phase == CONTACT:
                exiting = g_b <= 0.0
                th_lo = 0.0
                g_lo = g_a
                if dg_a > 0.0 and dg_b <= 0.0:
                    # deepest point inside the step: g' down through 0
                    nv = _weights(method, 0.0, h, wv, dwv)
                    _project(V, nv, zeros, phi_i, n, proj2)
                    _project(V, nv, phi_i, zeros, n, proj)
                    noise_d = GAP_NOISE * (abs(dg_a) + _abs_dot(phi_i, ya, n, n))
                    th_m, its, ok = _locate(0.0, 1.0, dg_a, dg_b, method, h, t_a, proj2, 0.0,
                                            0.0, forcing_omega, noise_d, xtol, wv, dwv)
                    root_iters += its
                    g_m, _ = _functional(method, th_m, h, t_a, proj, 0.0, -1.0,
                                         forcing_omega, wv, dwv)
                    if g_m > maxpen:
                        maxpen = g_m
                    if exiting and g_a <= 0.0:
                        th_lo = th_m       # entered at the step start: exit after the deepest
                        g_lo = g_m
                if exiting:
                    ev = _EV_EXIT
                    if g_lo > 0.0:
                        nv = _weights(method, 0.0, h, wv, dwv)
                        _project(V, nv, phi_i, zeros, n, proj)
                        theta, its, ok = _locate(th_lo, 1.0, g_lo, g_b, method, h, t_a, proj,
                                                 0.0, -1.0, forcing_omega, noise_g, xtol, wv,
                                                 dwv)
                        root_iters += its
                        if not ok:
                            status = st.ROOT_FAILED
                            break
                    # else: never inside the stop on this step: the exit is at its start
                elif g_b > maxpen:
                    maxpen = g_b
            else:  # HELD
                lam_b = _free_gap_acc(t_b, yb, n, w2, dec2, phi_i, pb, forced,
                                      forcing_omega) / unit_u
                if lam_b <= 0.0:
                    nv = _weights(method, 0.0, h, wv, dwv)
                    _project(V, nv, alpha_l, beta_l, n, proj)
                    noise_l = GAP_NOISE * (_abs_dot(alpha_l, ya, 0, n)
                                           + _abs_dot(beta_l, ya, n, n) + abs(pb))
                    theta, its, ok = _locate(0.0, 1.0, lam_a * unit_u, lam_b * unit_u, method, h,
                                             t_a, proj, pb if forced else 0.0, 0.0,
                                             forcing_omega, noise_l, xtol, wv, dwv)
                    root_iters += its
                    if not ok:
                        status = st.ROOT_FAILED
                        break
                    ev = _EV_RELEASE
            if ev == _EV_NONE:
                # accept the step
                while k < n_samples and sample_times[k] <= t_b:
                    nv = _weights(method, (sample_times[k] - t_a) / h, h, wv, dwv)
                    _interp(V, nv, wv, samples[k], n2)
                    k += 1
                for i in range(m):
                    ya[i] = yb[i]
                    fa[i] = fb[i]
                t_a = t_b
                g_a = g_b
                dg_a = dg_b
                lam_a = lam_b
                if (phase == FLIGHT and leaving
                        and g_a < -GAP_NOISE * (1.0 + _abs_dot(phi_i, ya, 0, n))):
                    leaving = False
                    decisions = 0
                if method == DOPRI5:
                    fac = 10.0 if err == 0.0 else min(10.0, 0.9 * err ** -0.2)
                    if last_rejected:
                        fac = min(fac, 1.0)
                    h_ctrl = h * max(fac, 0.2)
                    last_rejected = False
                continue
        # --- an event at t_a + theta h (theta = 0: at the start of the step, state ya)
        if ev == _EV_DECISION:
            t_ev = t_a
            for i in range(m):
                ye[i] = ya[i]
        else:
            t_ev = t_a + theta * h
            if theta <= 0.0:
                t_ev = t_a
                for i in range(m):
                    ye[i] = ya[i]
            else:
                while k < n_samples and sample_times[k] <= t_ev:
                    nv = _weights(method, (sample_times[k] - t_a) / h, h, wv, dwv)
                    _interp(V, nv, wv, samples[k], n2)
                    k += 1
                if method == RK4:
                    # the event state is an RK4 state: one step of the shortened length
                    _rk4_advance(t_a, theta * h, ya, fa, V[4], V[5], V[6], ytmp, ye, phase, rp)
                    evals += 3
                else:
                    nv = _weights(method, theta, h, wv, dwv)
                    _interp(V, nv, wv, ye, m)
        if t_ev <= t_last_event:
            stall += 1
            if stall > MAX_CONTACT_DECISIONS:
                status = st.CHATTER
                break
        else:
            stall = 0
        t_last_event = t_ev
        if ev == _EV_IMPACT:
            v_minus = _dot(phi_i, ye, n, n)
            if v_minus > 0.0:
                if t_ev >= t_record and n_rec >= cap:
                    status = st.CAPACITY
                    for i in range(m):
                        ya[i] = ye[i]
                    t_a = t_ev
                    break
                e_minus = _energy(ye, n, omega)
                p = apply_impact(law, ye[n:n2], phi_i, unit_u, restitution, colloc, work_c,
                                 v_minus)
                v_plus = _dot(phi_i, ye, n, n)
                e_plus = _energy(ye, n, omega)
                if t_ev >= t_record:
                    write_record(impacts, n_rec, t_ev, v_minus, v_plus, e_minus, e_plus, p,
                                 0.0, 0.0)
                    n_rec += 1
                n_impacts += 1
                t_imp2 = t_imp1
                t_imp1 = t_ev
                lost += e_minus - e_plus
                min_v = min(min_v, v_minus)
                for i in range(m):
                    ya[i] = ye[i]
                t_a = t_ev
                g_a = _dot(phi_i, ya, 0, n) - 1.0
                dg_a = v_plus
                leaving = True
                need_f = True
                if n_impacts >= max_impacts:
                    status = st.MAX_IMPACTS
                    break
                curv = abs(_free_gap_acc(t_a, ya, n, w2, dec2, phi_i, pb, forced,
                                         forcing_omega))
                if not holds_after_impact(restitution, v_minus, e_minus, curv, unit_u,
                                          chatter_velocity_tol, penetration_tol):
                    decisions = 0
                    continue
            else:
                # touching without approach velocity: no impact, decide
                for i in range(m):
                    ya[i] = ye[i]
                t_a = t_ev
            ev = _EV_DECISION
        if ev == _EV_DECISION:
            decisions += 1
            if decisions > MAX_CONTACT_DECISIONS:
                status = st.CHATTER
                break
            if n_stick >= stick_cap:
                status = st.CAPACITY
                break
            lost += project_to_stop(ya[:n], ya[n:n2], phi_i, unit_u, omega)
            g_a = 0.0
            dg_a = 0.0
            leaving = True
            need_f = True
            lam = _free_gap_acc(t_a, ya, n, w2, dec2, phi_i, pb, forced, forcing_omega) / unit_u
            if lam > 0.0:
                phase = HELD
                lam_a = lam
                lam_start = lam
                stick_reported = accumulation_point(t_a, t_imp1, t_imp2, restitution)
            continue
        if ev == _EV_RELEASE:
            lam_rel = _free_gap_acc(t_ev, ye, n, w2, dec2, phi_i, pb, forced,
                                    forcing_omega) / unit_u
            write_stick(sticks, n_stick, stick_reported, t_ev, lam_start, lam_rel)
            n_stick += 1
            for i in range(m):
                ya[i] = ye[i]
            t_a = t_ev
            lost += project_to_stop(ya[:n], ya[n:n2], phi_i, unit_u, omega)
            phase = FLIGHT
            g_a = 0.0
            dg_a = 0.0
            leaving = True
            decisions = 0
            need_f = True
            continue
        if ev == _EV_ENTRY:
            if t_ev >= t_record and n_rec >= cap:
                status = st.CAPACITY
                for i in range(m):
                    ya[i] = ye[i]
                t_a = t_ev
                break
            for i in range(m):
                ya[i] = ye[i]
            t_a = t_ev
            phase = CONTACT
            g_a = _dot(phi_i, ya, 0, n) - 1.0
            dg_a = _dot(phi_i, ya, n, n)
            c_start = t_a
            c_v = dg_a
            c_e = _energy(ya, n, omega)
            c_q = ya[q + 2]
            maxpen = max(g_a, 0.0)
            n_impacts += 1
            min_v = min(min_v, c_v)
            need_f = True
            continue
        if ev == _EV_EXIT:
            for i in range(m):
                ya[i] = ye[i]
            t_a = t_ev
            g_a = _dot(phi_i, ya, 0, n) - 1.0
            dg_a = _dot(phi_i, ya, n, n)
            if c_start >= t_record:
                write_record(impacts, n_rec, c_start, c_v, dg_a, c_e, _energy(ya, n, omega),
                             c_q - ya[q + 2], t_a - c_start, maxpen)
                n_rec += 1
            phase = FLIGHT
            need_f = True
            if n_impacts >= max_impacts:
                status = st.MAX_IMPACTS
                break
            continue

    stored = 0.0
    if phase == CONTACT:
        # an unfinished contact: recorded with the state reached (its slot was reserved)
        g_e = _dot(phi_i, ya, 0, n) - 1.0
        if c_start >= t_record and n_rec < cap:
            write_record(impacts, n_rec, c_start, c_v, _dot(phi_i, ya, n, n), c_e,
                         _energy(ya, n, omega), c_q - ya[q + 2], t_a - c_start, max(maxpen, g_e))
            n_rec += 1
        if g_e > 0.0:
            stored = stiffness * g_e ** (exponent + 1.0) / (exponent + 1.0)
    elif phase == HELD and n_stick < stick_cap:
        # still held: an open interval, stick_end = t_reached, positive force
        write_stick(sticks, n_stick, stick_reported, t_a, lam_start, lam_a)
        n_stick += 1
    for j in range(n):
        eta[j] = ya[j]
        deta[j] = ya[n + j]
    counters[rec.T_REACHED] = t_a
    counters[rec.IMPACTS] = n_impacts
    counters[rec.RECORDED] = n_rec
    counters[rec.SAMPLES] = k
    counters[rec.STEPS] = steps
    counters[rec.REJECTED_STEPS] = rejected
    counters[rec.MIN_IMPACT_VELOCITY] = min_v
    counters[rec.ENERGY_LOST] = lost + ya[q + 3]
    counters[rec.ROOT_ITERATIONS] = root_iters
    counters[rec.STICKS] = n_stick
    counters[rec.WORK_FORCE] = ya[q]
    counters[rec.ENERGY_DAMPED] = ya[q + 1]
    counters[rec.ENERGY_STORED] = stored
    counters[rec.EVALUATIONS] = evals
    return status
