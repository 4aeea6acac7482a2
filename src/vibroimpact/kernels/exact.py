"""The ``exact`` method: closed-form flight, certified impact location, impact maps.

One driver loop composes the pieces of ``flight``, ``events`` and ``impact``.  The state is
always propagated from the start of the current flight segment (the last impact), so no
error accumulates inside a segment.  The driver is resumable: it stops with a status, leaves
the state where it stopped, and the caller may call it again from there (``CAPACITY`` when
the impact buffer is full, and ``t_end`` reached for chunked runs).

counters (float64, written): see ``COUNTER_NAMES``.
"""

import math

import numpy as np

from . import status as st
from ._jit import kernel
from .events import certified_step, newton_bisect_step
from .flight import flight_model, flight_state, forcing_phase, modal_acceleration, modal_energy
from .impact import apply_impact

COUNTER_NAMES = (
    "t_reached", "impacts", "recorded", "samples", "steps",
    "min_impact_velocity", "grazing_margin", "energy_lost", "root_iterations",
)
N_COUNTERS = len(COUNTER_NAMES)
IMPACT_FIELDS = ("impact_time", "velocity_before", "velocity_after",
                 "energy_before", "energy_after", "impulse")
N_IMPACT_FIELDS = len(IMPACT_FIELDS)

MAX_ROOT_ITERATIONS = 200
MAX_GRAZE_ITERATIONS = 40


@kernel
def _dot(a, b):
    s = 0.0
    for j in range(a.shape[0]):
        s += a[j] * b[j]
    return s


@kernel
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
def run_exact(omega, decay, omega_d, phi_i, b, forcing_omega, forced,
              law, restitution, colloc, unit_u,
              eta, deta, t_start, t_end, t_record,
              sample_times, samples, impacts,
              penetration_tol, time_rtol, chatter_velocity_tol, grazing_window,
              max_impacts, max_steps, counters):
    """Simulate from (eta, deta) at t_start up to t_end or a stopping status.

    On return ``eta``/``deta`` hold the state at ``counters[0]`` (the time reached),
    ``impacts[:counters[2]]`` the recorded impacts (those at t >= t_record) and
    ``samples[:counters[3]]`` the modal state (eta, eta') at ``sample_times``.
    """
    n = omega.shape[0]
    cap = impacts.shape[0]
    abs_b = np.abs(b) if forced else np.zeros(n)
    wfac = omega + 2.0 * decay
    t_scale = 1.0 / omega.max()

    eta0 = eta.copy()          # segment base (state just after the last impact)
    deta0 = deta.copy()
    ea = eta.copy()            # accepted point
    da = deta.copy()
    eb = np.empty(n)           # trial point
    db = np.empty(n)
    ec = np.empty(n)           # scratch (grazing refinement)
    dc = np.empty(n)
    work = np.empty(n)

    fm = flight_model(omega, decay, omega_d, b, forcing_omega, forced)
    t0 = t_start
    ph0 = forcing_phase(forcing_omega, t0)
    t_a = t_start
    g_a = _dot(phi_i, ea) - 1.0
    dg_a = _dot(phi_i, da)
    h_prev = min(t_end - t_start, 2.0 * math.pi / omega.min())

    n_impacts = 0
    n_rec = 0
    steps = 0
    root_iters = 0
    min_v = math.inf
    margin = math.inf
    lost = 0.0
    status = st.OK
    k = _emit_samples(0, t_a, sample_times, samples, t0, ph0, eta0, deta0, fm)

    while t_a < t_end:
        if steps >= max_steps:
            status = st.MAX_STEPS
            break
        if g_a >= 0.0 and dg_a > 0.0:
            # touching the stop and moving into it: the impact is now
            t_star = t_a
            for j in range(n):
                eb[j] = ea[j]
                db[j] = da[j]
        else:
            horizon = min(2.0 * h_prev, t_end - t_a)
            h = certified_step(g_a, dg_a, ea, da, phi_i, omega, abs_b, wfac, penetration_tol,
                               horizon, grazing_window)
            t_b = t_end if h >= t_end - t_a else t_a + h
            if t_b <= t_a:
                t_b = np.nextafter(t_a, math.inf)
            flight_state(t_b - t0, ph0, eta0, deta0, fm, eb, db)
            steps += 1
            g_b = _dot(phi_i, eb) - 1.0
            dg_b = _dot(phi_i, db)
            if not (math.isfinite(g_b) and math.isfinite(dg_b)):
                status = st.NONFINITE
                break
            if g_b <= 0.0:
                k = _emit_samples(k, t_b, sample_times, samples, t0, ph0, eta0, deta0, fm)
                if dg_a > 0.0 and dg_b <= 0.0 and max(g_a, g_b) > -margin:
                    margin = min(margin, -_refine_maximum(
                        t_a, t_b, dg_a, dg_b, t0, ph0, eta0, deta0, fm, phi_i, ec, dc))
                h = t_b - t_a
                t_a = t_b
                g_a = g_b
                dg_a = dg_b
                for j in range(n):
                    ea[j] = eb[j]
                    da[j] = db[j]
                h_prev = h
                continue
            if g_a >= 0.0:
                # back into the stop within one certified step of leaving it
                status = st.CHATTER
                break
            # bracket [t_a, t_b]: refine the root into (eb, db)
            lo = t_a
            hi = t_b
            x = hi - g_b * (hi - lo) / (g_b - g_a)
            converged = False
            for it in range(MAX_ROOT_ITERATIONS):
                root_iters += 1
                flight_state(x - t0, ph0, eta0, deta0, fm, eb, db)
                g = _dot(phi_i, eb) - 1.0
                dg = _dot(phi_i, db)
                if g == 0.0:
                    converged = True
                    break
                if g < 0.0:
                    lo = x
                else:
                    hi = x
                xn = newton_bisect_step(x, g, dg, lo, hi)
                xtol = time_rtol * (abs(xn) + t_scale)
                if abs(xn - x) <= xtol or hi - lo <= xtol:
                    x = xn
                    flight_state(x - t0, ph0, eta0, deta0, fm, eb, db)
                    converged = True
                    break
                x = xn
            if not converged:
                status = st.ROOT_FAILED
                break
            t_star = x
        # the impact at t_star, pre-impact state in (eb, db)
        if t_star >= t_record and n_rec >= cap:
            status = st.CAPACITY
            break
        k = _emit_samples(k, t_star, sample_times, samples, t0, ph0, eta0, deta0, fm)
        v_minus = _dot(phi_i, db)
        e_minus = modal_energy(eb, db, omega)
        p = apply_impact(law, db, phi_i, unit_u, restitution, colloc, work, v_minus)
        v_plus = _dot(phi_i, db)
        e_plus = modal_energy(eb, db, omega)
        if t_star >= t_record:
            impacts[n_rec, 0] = t_star
            impacts[n_rec, 1] = v_minus
            impacts[n_rec, 2] = v_plus
            impacts[n_rec, 3] = e_minus
            impacts[n_rec, 4] = e_plus
            impacts[n_rec, 5] = p
            n_rec += 1
        n_impacts += 1
        lost += e_minus - e_plus
        min_v = min(min_v, v_minus)
        t0 = t_star
        ph0 = forcing_phase(forcing_omega, t0)
        t_a = t_star
        for j in range(n):
            eta0[j] = eb[j]
            deta0[j] = db[j]
            ea[j] = eb[j]
            da[j] = db[j]
        g_a = _dot(phi_i, ea) - 1.0
        dg_a = v_plus
        if v_minus <= chatter_velocity_tol * math.sqrt(2.0 * unit_u * e_minus):
            status = st.CHATTER
            break
        if n_impacts >= max_impacts:
            status = st.MAX_IMPACTS
            break

    for j in range(n):
        eta[j] = ea[j]
        deta[j] = da[j]
    counters[0] = t_a
    counters[1] = n_impacts
    counters[2] = n_rec
    counters[3] = k
    counters[4] = steps
    counters[5] = min_v
    counters[6] = margin
    counters[7] = lost
    counters[8] = root_iters
    return status


@kernel
def _refine_maximum(t_a, t_b, dg_a, dg_b, t0, ph0, eta0, deta0, fm, phi_i, ec, dc):
    """Largest g on [t_a, t_b] where g' goes from > 0 to <= 0 (safeguarded Newton on g')."""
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
            break
        x = xn
    return g
