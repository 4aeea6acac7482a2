"""Naive, obviously-correct reference implementation of the vibro-impact beam model.

This module is the yardstick the fast engine is tested against.  It uses nothing but
numpy and scipy, favours clarity over speed, and must never import ``vibroimpact``.

Model (dimensionless, seed paper Vyasarayani, McPhee & Birkett 2009, Eq. 3-4, 8, 9, 13-16,
24-26; DESIGN.md section 1):

* pinned-pinned beam on 0 <= x <= 1, N modes, phi_j(x) = sqrt(2) sin(j pi x),
  omega_j = (j pi)^2, w(x, t) = sum_j phi_j(x) eta_j(t);
* flight (Eq. 8 plus modal damping zeta):
      eta_j'' + 2 zeta omega_j eta_j' + omega_j^2 eta_j = phi_j(x_f) F sin(Omega t);
* stop at x_i with unit gap: g = sum_j phi_j(x_i) eta_j - 1 <= 0;
* impact when g reaches 0 from below with v- = sum_j phi_j(x_i) eta_j' > 0; the positions
  are unchanged (Eq. 10-11) and the modal velocities are mapped by
    - "impulse" (Eq. 24-26): U = sum_j phi_j(x_i)^2,
          eta'+ = eta'- - (1 + R) (v-/U) phi(x_i),  impulse P = -(1 + R) v-/U;
    - "collocation" (Wagg & Bishop, Eq. 13-16): eta'+ = Phi^{-1} D Phi eta'-, where the rows
      of Phi are phi(x) at the N-1 collocation points and at x_i and D = diag(1, ..., 1, -R)
      with the -R on the x_i row; equivalent impulse P = (v+ - v-)/U;
* energy E = 1/2 sum_j (eta_j'^2 + omega_j^2 eta_j^2).
"""

import math

import numpy as np
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq

__all__ = [
    "modes",
    "phi",
    "sine_series_to_modal",
    "project",
    "naive_energy",
    "impact_map",
    "closed_form_flight",
    "resonant_flight",
    "naive_simulate",
]


# ---------------------------------------------------------------------------
# Modal basics
# ---------------------------------------------------------------------------

def modes(N):
    """Natural frequencies omega_j = (j pi)^2, j = 1..N, as a float array of length N."""
    j = np.arange(1, int(N) + 1, dtype=float)
    return (j * np.pi) ** 2


def phi(x, N):
    """Mass-normalised mode shapes at one point x: array [phi_1(x), ..., phi_N(x)]."""
    j = np.arange(1, int(N) + 1, dtype=float)
    return np.sqrt(2.0) * np.sin(j * np.pi * float(x))


def sine_series_to_modal(coeffs, N):
    """Modal coordinates of w(x) = sum_k a_k sin(k pi x), k = 1, 2, ...

    Since sin(k pi x) = phi_k(x)/sqrt(2), eta_j = a_j/sqrt(2) exactly; terms with k > N are
    dropped (they are orthogonal to every retained mode) and missing terms are zero.
    """
    a = np.asarray(coeffs, dtype=float).ravel()
    eta = np.zeros(int(N))
    n = min(len(a), int(N))
    eta[:n] = a[:n] / np.sqrt(2.0)
    return eta


def project(func, N):
    """Eq. 9 by adaptive quadrature: eta_j = int_0^1 func(x) phi_j(x) dx, j = 1..N.

    ``func`` is a scalar function of x.  Works for any integrable shape (accuracy is that of
    scipy.integrate.quad, ~1e-13 absolute for smooth shapes).
    """
    out = np.empty(int(N))
    for j in range(1, int(N) + 1):
        def integrand(x, j=j):
            return func(x) * np.sqrt(2.0) * math.sin(j * math.pi * x)

        val, _err = quad(integrand, 0.0, 1.0, limit=400, epsabs=1e-14, epsrel=1e-13)
        out[j - 1] = val
    return out


def naive_energy(eta, deta, omega):
    """E = 1/2 sum_j (deta_j^2 + omega_j^2 eta_j^2)."""
    eta = np.asarray(eta, dtype=float)
    deta = np.asarray(deta, dtype=float)
    omega = np.asarray(omega, dtype=float)
    return 0.5 * float(np.sum(deta ** 2 + (omega * eta) ** 2))


# ---------------------------------------------------------------------------
# Impact laws
# ---------------------------------------------------------------------------

def impact_map(deta_minus, N, x_i, law="impulse", R=1.0, points=()):
    """Post-impact modal velocities and the impulse, for either law.

    Returns (deta_plus, P).  Positions are unchanged at impact, so they are not involved.
    """
    phi_i = phi(x_i, N)
    U = float(np.sum(phi_i ** 2))
    v_minus = float(phi_i @ deta_minus)
    if law == "impulse":
        P = -(1.0 + R) * v_minus / U
        deta_plus = deta_minus + P * phi_i          # = deta- - (1+R)(v-/U) phi(x_i)
        return deta_plus, P
    if law == "collocation":
        points = [float(p) for p in points]
        if len(points) != N - 1:
            raise ValueError(f"collocation needs N-1 = {N - 1} points, got {len(points)}")
        # rows: phi at the collocation points, then phi at x_i (last row)
        Phi = np.array([phi(p, N) for p in points] + [phi_i])
        D = np.eye(N)
        D[N - 1, N - 1] = -R                        # -R sits on the x_i row
        deta_plus = np.linalg.solve(Phi, D @ (Phi @ deta_minus))
        v_plus = float(phi_i @ deta_plus)
        P = (v_plus - v_minus) / U
        return deta_plus, P
    raise ValueError(f"unknown law {law!r}; use 'impulse' or 'collocation'")


# ---------------------------------------------------------------------------
# Closed-form single-mode flight (references for the integrator)
# ---------------------------------------------------------------------------

def closed_form_flight(eta0, deta0, t, omega, zeta, b, Omega):
    """Exact solution of eta'' + 2 zeta omega eta' + omega^2 eta = b sin(Omega t), ONE mode.

    Initial state (eta0, deta0) at t = 0 (forcing phase zero at t = 0), 0 <= zeta < 1.
    Textbook form: particular A sin(Omega t) + B cos(Omega t) with
        a = omega^2 - Omega^2, c = 2 zeta omega Omega,
        A = b a/(a^2 + c^2),  B = -b c/(a^2 + c^2),
    plus the homogeneous exp(-zeta omega t) (C1 cos(wd t) + C2 sin(wd t)),
    wd = omega sqrt(1 - zeta^2), with C1, C2 fitted to the initial state.

    WARNING: ill-conditioned near resonance.  For zeta = 0 and Omega -> omega, A ~ b/a blows
    up and the result is a difference of two huge, nearly equal terms: relative error grows
    like eps * |b| / (|omega^2 - Omega^2| * |eta|).  Exactly at resonance (a = c = 0) it
    divides by zero.  Use ``resonant_flight`` there; use this only off resonance.

    Returns (eta(t), eta'(t)) with the shape of t.
    """
    t = np.asarray(t, dtype=float)
    a = omega ** 2 - Omega ** 2
    c = 2.0 * zeta * omega * Omega
    den = a * a + c * c
    A = b * a / den
    B = -b * c / den
    wd = omega * np.sqrt(1.0 - zeta ** 2)
    s = zeta * omega
    C1 = eta0 - B
    C2 = (deta0 - A * Omega + s * C1) / wd
    e = np.exp(-s * t)
    cos_d, sin_d = np.cos(wd * t), np.sin(wd * t)
    eta = e * (C1 * cos_d + C2 * sin_d) + A * np.sin(Omega * t) + B * np.cos(Omega * t)
    deta = (e * ((-s * C1 + wd * C2) * cos_d + (-s * C2 - wd * C1) * sin_d)
            + A * Omega * np.cos(Omega * t) - B * Omega * np.sin(Omega * t))
    return eta, deta


def resonant_flight(eta0, deta0, t, omega, b):
    """Exact solution of eta'' + omega^2 eta = b sin(omega t) (zeta = 0, Omega = omega).

        eta  = eta0 cos(wt) + deta0/w sin(wt) + b/(2 w^2) (sin(wt) - w t cos(wt))
        eta' = -eta0 w sin(wt) + deta0 cos(wt) + (b t / 2) sin(wt)

    Initial state at t = 0.  Returns (eta(t), eta'(t)) with the shape of t.
    """
    t = np.asarray(t, dtype=float)
    w = omega
    c, s = np.cos(w * t), np.sin(w * t)
    eta = eta0 * c + deta0 / w * s + b / (2.0 * w * w) * (s - w * t * c)
    deta = -eta0 * w * s + deta0 * c + 0.5 * b * t * s
    return eta, deta


# ---------------------------------------------------------------------------
# Event-driven simulation with scipy's solve_ivp
# ---------------------------------------------------------------------------

# After an impact the restart state is placed this far below the stop (see naive_simulate).
_RESTART_MARGIN = 16.0 * np.finfo(float).eps
# Impacts whose "fall height" v-^2 / (2 |g''|) is below this gap are not resolvable in
# double precision (the gap is only known to ~1e-15 .. 1e-12): treat them as chatter.
_GAP_RESOLUTION = 1e-12


def naive_simulate(N, x_i, law="impulse", R=1.0, points=(), F=0.0, x_f=0.5, Omega=0.0,
                   zeta=0.0, eta0=None, deta0=None, t_end=1.0, rtol=1e-12, atol=1e-12,
                   max_impacts=100000):
    """Simulate the beam with impacts from t = 0 to t_end (solve_ivp DOP853 + events).

    Loop: integrate flight with a terminal event on the gap g (direction = +1); at the
    impact apply the impact law to the velocities (positions unchanged) and restart from
    the mapped state at the impact time; stop at t_end.

    Pitfalls and how they are handled here (plainly):

    * Re-detecting the impact just processed.  scipy flags an up-crossing when
      g(step start) <= 0 <= g(step end); right after an impact g ~ 0 (either sign: the
      located root is only accurate to the time resolution, ~4 eps * t), so the restart
      could "find" the same impact again at once, or -- if g starts slightly > 0 and the
      beam is pushed back -- miss the next one.  CHOICE: no time offset; instead, if the
      restart state has g > -16 eps, it is moved along phi(x_i) by
      dq = -(g + 16 eps) phi(x_i) / U so that g = -16 eps exactly.  This is a change of
      the positions at the level of the root's own error (<~1e-12), it does not accumulate
      (every impact is located at g = 0), and it makes the event function strictly
      negative at every segment start.  Since v+ = -R v- < 0, the next up-crossing is a new
      approach.  energy_after is the energy of the mapped state before this round-off
      move, i.e. exactly the impact law's result; the move (an energy change at the level
      of the root's error) shows up in the next flight.
    * Grazing (g rises above 0 and falls back within one step: both step ends negative, so
      the sign test sees nothing).  Two plain defences: max_step = 0.1 * 2 pi / omega_N
      (and <= 0.1 * 2 pi / Omega with forcing), and a second, non-terminal event on the
      gap velocity v = dg/dt (direction -1, i.e. local maxima of g).  If g > 0 at such a
      maximum, an impact was skipped: its time is the root of g on the bracket
      [last point before the maximum with g < 0, maximum], found by brentq on the dense
      output (the same way scipy locates its own events).  This can still miss a graze if
      v itself changes sign twice within one step, which max_step makes unlikely.
    * Zeno / chatter: stop with status "chatter" (without applying that impact) when
        - v- <= 1e-9 * velocity scale, the scale being
          max(sqrt(2 U E_initial), sum_j |phi_j(x_i) phi_j(x_f) F| / omega_j, max |v-|), or
        - the impact is not resolvable: v-^2 < 2 |g''| * 1e-12 with g'' the gap
          acceleration at the impact (an impact from a "fall" of less than 1e-12 gap), or
        - more than max_impacts impacts would occur.
      The returned final state is then the pre-impact state at that last event.
    * Accuracy: event times come from brentq (xtol = rtol = 4 eps) on DOP853's dense
      output, so the state at an impact carries roughly rtol-level error.

    Returns a dict.  One entry per impact (numpy float arrays): impact_time,
    velocity_before, velocity_after (gap velocities v-, v+ at x_i), energy_before,
    energy_after, impulse.  Also eta_final, eta_dot_final (length N), energy_initial,
    energy_final, t_final, max_penetration (largest g at step ends, float), n_steps,
    grazing_caught (impacts found by the maximum-of-g check) and status ("ok", "chatter"
    or "failed: <solver message>").
    """
    N = int(N)
    omega = modes(N)
    phi_i = phi(x_i, N)
    phi_f = phi(x_f, N)
    U = float(np.sum(phi_i ** 2))
    b = phi_f * F                                  # modal force amplitudes

    eta = np.zeros(N) if eta0 is None else np.array(eta0, dtype=float).ravel().copy()
    deta = np.zeros(N) if deta0 is None else np.array(deta0, dtype=float).ravel().copy()
    if eta.shape != (N,) or deta.shape != (N,):
        raise ValueError("eta0 and deta0 must have length N")
    if float(phi_i @ eta) - 1.0 > 0.0:
        raise ValueError("initial state is beyond the stop (g > 0)")
    if law not in ("impulse", "collocation"):
        raise ValueError(f"unknown law {law!r}; use 'impulse' or 'collocation'")
    if law == "collocation" and len(points) != N - 1:
        raise ValueError(f"collocation needs N-1 = {N - 1} points, got {len(points)}")

    def rhs(t, y):
        q, dq = y[:N], y[N:]
        ddq = b * np.sin(Omega * t) - 2.0 * zeta * omega * dq - omega ** 2 * q
        return np.concatenate([dq, ddq])

    def gap(t, y):
        return float(phi_i @ y[:N]) - 1.0

    gap.terminal = True
    gap.direction = 1.0

    def gap_rate(t, y):
        return float(phi_i @ y[N:])

    gap_rate.terminal = False
    gap_rate.direction = -1.0

    max_step = 0.1 * 2.0 * np.pi / omega[-1]
    if Omega > 0.0:
        max_step = min(max_step, 0.1 * 2.0 * np.pi / Omega)

    energy_initial = naive_energy(eta, deta, omega)
    v_scale = max(np.sqrt(2.0 * U * energy_initial),
                  float(np.sum(np.abs(phi_i * phi_f * F) / omega)))
    chatter_ratio = 1e-9
    eps4 = 4.0 * np.finfo(float).eps

    rec = {k: [] for k in ("impact_time", "velocity_before", "velocity_after",
                           "energy_before", "energy_after", "impulse")}
    status = "ok"
    t = 0.0
    max_pen = gap(t, np.concatenate([eta, deta]))
    n_steps = 0
    grazing_caught = 0

    while t < t_end:
        sol = solve_ivp(rhs, (t, t_end), np.concatenate([eta, deta]), method="DOP853",
                        rtol=rtol, atol=atol, max_step=max_step,
                        events=[gap, gap_rate], dense_output=True)
        if sol.status == -1:
            status = f"failed: {sol.message}"
            eta, deta = sol.y[:N, -1].copy(), sol.y[N:, -1].copy()
            t = float(sol.t[-1])
            break

        # --- where is the first impact of this segment, if any? ---
        t_hit, y_hit = None, None
        # (a) a maximum of g beyond the stop that the sign test skipped (grazing)
        for t_v, y_v in zip(sol.t_events[1], sol.y_events[1]):
            if gap(t_v, y_v) > 0.0:
                # last known point before t_v with g < 0: a step end or an earlier maximum
                candidates = [tt for tt in sol.t if tt < t_v]
                candidates += [tt for tt in sol.t_events[1] if tt < t_v]
                t_left = max((tt for tt in candidates if gap(tt, sol.sol(tt)) < 0.0),
                             default=None)
                if t_left is None:                 # degenerate: started on the stop
                    t_hit = float(sol.t[0])
                else:
                    t_hit = brentq(lambda s: gap(s, sol.sol(s)), t_left, t_v,
                                   xtol=eps4, rtol=eps4)
                y_hit = sol.sol(t_hit)
                grazing_caught += 1
                break
        # (b) the ordinary terminal event
        if t_hit is None and len(sol.t_events[0]) > 0:
            t_hit, y_hit = float(sol.t_events[0][0]), sol.y_events[0][0]

        t_last = t_end if t_hit is None else t_hit
        seen = sol.t <= t_last
        n_steps += int(np.sum(seen)) - 1
        max_pen = max(max_pen, float(np.max(phi_i @ sol.y[:N, seen] - 1.0)))

        if t_hit is None:                          # reached t_end without impact
            eta, deta = sol.y[:N, -1].copy(), sol.y[N:, -1].copy()
            t = float(sol.t[-1])
            break

        # --- an impact at t_hit ---
        t = float(t_hit)
        eta, deta = np.array(y_hit[:N]), np.array(y_hit[N:])
        v_minus = float(phi_i @ deta)
        v_scale = max(v_scale, abs(v_minus))
        g_acc = float(phi_i @ rhs(t, y_hit)[N:])  # gap acceleration just before impact
        if (v_minus <= chatter_ratio * v_scale
                or v_minus ** 2 < 2.0 * abs(g_acc) * _GAP_RESOLUTION
                or len(rec["impact_time"]) >= max_impacts):
            status = "chatter"
            break

        e_before = naive_energy(eta, deta, omega)
        deta, P = impact_map(deta, N, x_i, law=law, R=R, points=points)
        rec["impact_time"].append(t)
        rec["velocity_before"].append(v_minus)
        rec["velocity_after"].append(float(phi_i @ deta))
        rec["energy_before"].append(e_before)
        rec["energy_after"].append(naive_energy(eta, deta, omega))   # the law's own result
        rec["impulse"].append(P)
        g_now = float(phi_i @ eta) - 1.0
        if g_now > -_RESTART_MARGIN:               # see "Re-detecting" in the docstring
            eta = eta - (g_now + _RESTART_MARGIN) * phi_i / U

    out = {k: np.array(v, dtype=float) for k, v in rec.items()}
    out["eta_final"] = eta
    out["eta_dot_final"] = deta
    out["energy_initial"] = energy_initial
    out["energy_final"] = naive_energy(eta, deta, omega)
    out["t_final"] = t
    out["max_penetration"] = max_pen
    out["n_steps"] = n_steps
    out["grazing_caught"] = grazing_caught
    out["status"] = status
    return out


# ---------------------------------------------------------------------------
# Held beam (sticking): constrained dynamics with a Lagrange multiplier
# ---------------------------------------------------------------------------

def naive_held_release(N, x_i, eta, deta, t_start, t_max, F=0.0, x_f=0.5, Omega=0.0, zeta=0.0,
                       rtol=1e-12, atol=1e-13):
    """Integrate the beam held on the stop from (eta, deta) at t_start until the contact force
    falls to zero; returns (release_time, force_at_start).

    eta'' = -C eta' - K eta + b sin(Omega t) - lam phi,  lam = phi.(-C eta' - K eta + b sin)/U,
    which keeps phi.eta'' = 0 (the beam stays on the stop); lam > 0 pushes it off the stop.
    """
    omega = modes(N)
    phi_i = phi(x_i, N)
    b = phi(x_f, N) * F
    U = float(phi_i @ phi_i)

    def free_acc(t, e, d):
        return -2.0 * zeta * omega * d - omega**2 * e + b * np.sin(Omega * t)

    def lam(t, y):
        return float(phi_i @ free_acc(t, y[:N], y[N:])) / U

    def rhs(t, y):
        acc = free_acc(t, y[:N], y[N:])
        return np.concatenate([y[N:], acc - (phi_i @ acc) / U * phi_i])

    release = lambda t, y: lam(t, y)
    release.terminal = True
    release.direction = -1
    y0 = np.concatenate([eta, deta])
    sol = solve_ivp(rhs, (t_start, t_max), y0, method="DOP853", rtol=rtol, atol=atol,
                    events=release, max_step=0.05 * 2 * np.pi / omega[-1])
    t_release = sol.t_events[0][0] if sol.t_events[0].size else np.nan
    return t_release, lam(t_start, y0)


def naive_penalty(N, x_i, K, eta0, deta0, t_end, F=0.0, x_f=0.5, Omega=0.0, zeta=0.0,
                  rtol=1e-12, atol=1e-14):
    """Penalty contact by brute force: DOP853 on the whole piecewise-linear ODE, with events
    at g = 0 that stop and restart the integration (the spring force K g phi(x_i) acts while
    g = w(x_i) - 1 > 0).  Returns a list of (start, end, v_in, v_out, max_g) per contact."""
    omega = modes(N)
    p = phi(x_i, N)
    b = phi(x_f, N) * F

    def rhs(t, y, contact):
        eta, deta = y[:N], y[N:]
        acc = b * math.sin(Omega * t) - 2.0 * zeta * omega * deta - omega**2 * eta
        if contact:
            acc = acc - K * (p @ eta - 1.0) * p
        return np.concatenate([deta, acc])

    def gap(t, y, contact):
        return p @ y[:N] - 1.0

    gap.terminal = True
    y = np.concatenate([eta0, deta0]).astype(float)
    t = 0.0
    contact = False
    contacts = []
    start = v_in = None
    max_step = math.pi / math.sqrt(omega[-1] ** 2 + K * (p @ p)) / 8.0
    while t < t_end:
        gap.direction = -1.0 if contact else 1.0
        sol = solve_ivp(rhs, (t, t_end), y, method="DOP853", rtol=rtol, atol=atol,
                        events=gap, args=(contact,), dense_output=True,
                        max_step=max_step if contact else np.inf)
        if contact:
            ts = np.linspace(t, sol.t[-1], 2001)
            g_max = max(float(p @ sol.sol(s)[:N] - 1.0) for s in ts)
        if sol.status == 1 and sol.t_events[0].size:
            t = float(sol.t_events[0][0])
            y = sol.y_events[0][0]
            v = float(p @ y[N:])
            if contact:
                contacts.append((start, t, v_in, v, g_max))
            else:
                start, v_in = t, v
            contact = not contact
            t = math.nextafter(t, math.inf)
        else:
            break
    return contacts


def naive_rank_one_eigenvalues(d, p, k, digits=60):
    """Eigenvalues of diag(d) + k p p^T to ``digits`` digits: bisection in Decimal on the
    determinant prod(d_j - mu) (1 + k sum p_j^2 / (d_j - mu)) between the interlacing poles."""
    from decimal import Decimal, getcontext

    getcontext().prec = digits
    dd = [Decimal(float(x)) for x in d]
    pp = [Decimal(float(x)) ** 2 for x in p]
    kk = Decimal(float(k))

    def secular(mu):
        return 1 + kk * sum(q / (dj - mu) for q, dj in zip(pp, dd))

    bounds = dd[1:] + [dd[-1] + kk * sum(pp)]
    roots = []
    for lo, hi in zip(dd, bounds):
        for _ in range(digits * 4):          # the secular function increases on (lo, hi)
            mid = (lo + hi) / 2
            if secular(mid) > 0:
                hi = mid
            else:
                lo = mid
        roots.append(float((lo + hi) / 2))
    return np.array(roots)


# ---------------------------------------------------------------------------
# Contact rules (references for the helpers both drivers share: kernels/decisions.py)
# ---------------------------------------------------------------------------

def naive_project_to_stop(eta, deta, x_i):
    """The nearest state on the stop at rest there: minimise |eta - eta0|^2 + |deta - deta0|^2
    subject to w(x_i) = 1 and w_t(x_i) = 0, by solving the KKT system of each half.
    Returns (eta, deta, energy removed)."""
    n = len(eta)
    p = phi(x_i, n)
    out = []
    for q0, target in ((np.asarray(eta, float), 1.0), (np.asarray(deta, float), 0.0)):
        kkt = np.zeros((n + 1, n + 1))
        kkt[:n, :n] = np.eye(n)
        kkt[:n, n] = p
        kkt[n, :n] = p
        rhs = np.concatenate([q0, [target]])
        out.append(np.linalg.solve(kkt, rhs)[:n])
    omega = modes(n)
    lost = naive_energy(eta, deta, omega) - naive_energy(out[0], out[1], omega)
    return out[0], out[1], lost


def naive_bounce_accumulation(t_last, interval_last, R):
    """Where a ball bouncing under constant acceleration comes to rest: each flight lasts R
    times the one before, so add the remaining flights one by one."""
    t, d = t_last, interval_last
    while d > 1e-300:
        d *= R
        t += d
    return t


def naive_bounce_height(v, acceleration):
    """Height above the stop reached by a bounce leaving it at speed v under a constant
    acceleration back towards it."""
    return v * v / (2.0 * abs(acceleration))


# ---------------------------------------------------------------------------
# Extended-precision references
# ---------------------------------------------------------------------------

def _decimal_sin_cos(x):
    """(sin x, cos x) of a Decimal by its Taylor series after reduction to |x| <= pi/4
    (pi from Machin's formula), to the context's precision."""
    from decimal import Decimal, getcontext

    def arctan_inv(k):                     # arctan(1/k) by its series
        x2, term, total, n = Decimal(k) ** 2, Decimal(1) / k, Decimal(1) / k, 1
        while True:
            term /= -x2
            piece = term / (2 * n + 1)
            if piece == 0 or abs(piece) < Decimal(10) ** (-getcontext().prec - 2):
                return total
            total += piece
            n += 1

    pi = 4 * (4 * arctan_inv(5) - arctan_inv(239))
    quarter = (x / (pi / 2)).to_integral_value()
    r = x - quarter * (pi / 2)
    s, c, term, n = Decimal(0), Decimal(0), Decimal(1), 0
    while True:                            # term = r^n / n!
        piece = term if n % 4 < 2 else -term
        if n % 2:
            s += piece
        else:
            c += piece
        n += 1
        term = term * r / n
        if term == 0 or abs(term) < Decimal(10) ** (-getcontext().prec - 2):
            break
    return [(s, c), (c, -s), (-s, -c), (-c, s)][int(quarter) % 4]


def naive_free_root(eta0, deta0, omega, phi_i, lo, hi, digits=50):
    """Root in [lo, hi] of g(t) = sum_j phi_j (eta_j cos(omega_j t) + eta'_j sin(omega_j t) /
    omega_j) - 1 (free undamped flight from t = 0, g(lo) < 0 < g(hi)), the float64 inputs
    taken exactly, by bisection in Decimal to ``digits`` digits.  Returns (root, g'(root))."""
    from decimal import Decimal, localcontext

    with localcontext() as ctx:
        ctx.prec = digits + 10
        e = [Decimal(float(v)) for v in eta0]
        d = [Decimal(float(v)) for v in deta0]
        w = [Decimal(float(v)) for v in omega]
        p = [Decimal(float(v)) for v in phi_i]

        def gap(t):
            total, rate = Decimal(-1), Decimal(0)
            for ej, dj, wj, pj in zip(e, d, w, p):
                s, c = _decimal_sin_cos(wj * t)
                total += pj * (ej * c + dj * s / wj)
                rate += pj * (dj * c - ej * wj * s)
            return total, rate

        return _decimal_upward_root(gap, lo, hi, digits, "naive_free_root")


def naive_forced_root(eta0, deta0, omega, phi_i, b, Omega, t0, lo, hi, digits=50):
    """Root u in [lo, hi] of g(t0 + u) for undamped modes forced by b sin(Omega t) (no mode
    at Omega), from (eta0, deta0) at t0: each mode the textbook particular solution
    P = b sin(Omega t) / (omega^2 - Omega^2) plus the free oscillation of the rest, the float64
    inputs taken exactly, by bisection in Decimal to ``digits`` digits (g(lo) < 0 < g(hi)).
    Returns (root, g' there)."""
    from decimal import Decimal, localcontext

    with localcontext() as ctx:
        ctx.prec = digits + 10
        w_f = Decimal(float(Omega))
        start = Decimal(float(t0))
        s0, c0 = _decimal_sin_cos(w_f * start)
        modes_ = []
        for ej, dj, wj, pj, bj in zip(eta0, deta0, omega, phi_i, b):
            wj = Decimal(float(wj))
            amp = Decimal(float(bj)) / (wj * wj - w_f * w_f)
            modes_.append((Decimal(float(ej)) - amp * s0, Decimal(float(dj)) - amp * w_f * c0,
                           wj, Decimal(float(pj)), amp))

        def gap(u):
            s_f, c_f = _decimal_sin_cos(w_f * (start + u))
            total, rate = Decimal(-1), Decimal(0)
            for e, d, wj, pj, amp in modes_:
                s, c = _decimal_sin_cos(wj * u)
                total += pj * (e * c + d * s / wj + amp * s_f)
                rate += pj * (d * c - e * wj * s + amp * w_f * c_f)
            return total, rate

        return _decimal_upward_root(gap, lo, hi, digits, "naive_forced_root")


def _decimal_upward_root(gap, lo, hi, digits, name):
    """Bisection in Decimal of gap(t) -> (g, g') on [lo, hi] (g(lo) < 0 < g(hi)) to
    ``digits`` digits, inside the caller's context; returns (root, g' there)."""
    from decimal import Decimal

    a, b = Decimal(float(lo)), Decimal(float(hi))
    if not (gap(a)[0] < 0 < gap(b)[0]):
        raise ValueError(f"{name}: [lo, hi] does not bracket an upward crossing")
    while b - a > Decimal(10) ** (-digits):
        mid = (a + b) / 2
        if gap(mid)[0] < 0:
            a = mid
        else:
            b = mid
    return a, float(gap(a)[1])


def assert_contacts_match(ds, contacts, t_end, time_tol, velocity_atol, depth_rtol,
                          at_least=1):
    """A simulated penalty run's contacts against ``naive_penalty``'s that closed before
    t_end: as many (at least ``at_least``), starts and ends within ``time_tol``, exit
    velocities within rtol 1e-7 (atol ``velocity_atol``), deepest penetrations within
    ``depth_rtol``.  Returns the closed reference contacts."""
    closed = [c for c in contacts if c[1] < t_end]
    assert ds.impact_time.size == len(closed) >= at_least
    start = np.array([c[0] for c in closed])
    end = np.array([c[1] for c in closed])
    assert np.max(np.abs(ds.impact_time.values - start)) < time_tol
    assert np.max(np.abs(ds.impact_time.values + ds.contact_duration.values - end)) < time_tol
    assert np.allclose(ds.velocity_after, [c[3] for c in closed], rtol=1e-7, atol=velocity_atol)
    assert np.allclose(ds.max_penetration, [c[4] for c in closed], rtol=depth_rtol)
    return closed
