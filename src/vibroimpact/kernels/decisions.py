"""The contact rules both drivers share: when an impact hands over to sticking, where the
bounces accumulate, how the state is put on the stop, and when deciding has stalled.

``exact.py`` and ``integrate.py`` call these and nothing else for those decisions, so the two
methods stick, release and report chatter under the same rules (tested against
``tests/naive.py``).
"""

import math

from . import status as st
from ._jit import inline_kernel, kernel
from .flight import modal_energy

GAP_NOISE = 16.0 * 2.220446049250313e-16
"""Relative rounding level of the gap g = phi_i . eta - 1 (a sum of modal terms): |g| below
GAP_NOISE (1 + sum |phi_j eta_j|) is zero as far as float64 can tell."""
MAX_CONTACT_DECISIONS = 64
"""Consecutive stick/fly decisions without progress after which a run reports chatter."""


@inline_kernel
def dot(a, b):
    s = 0.0
    for j in range(a.shape[0]):
        s += a[j] * b[j]
    return s


@inline_kernel
def holds_after_impact(restitution, v_minus, e_minus, curvature, unit_u, chatter_velocity_tol,
                       penetration_tol):
    """Whether the contact force should now hold the beam on the stop: a plastic law (R = 0),
    an approach slower than ``chatter_velocity_tol`` times the velocity scale sqrt(2 U E),
    or a next bounce shallower than ``penetration_tol`` (v^2 <= 2 |g''| tol)."""
    return (restitution == 0.0
            or v_minus <= chatter_velocity_tol * math.sqrt(2.0 * unit_u * e_minus)
            or v_minus * v_minus <= 2.0 * curvature * penetration_tol)


@inline_kernel
def at_rest_on_stop(g, dg, ddg, phi_i, eta, deta):
    """Whether a state is on the stop and at rest there to rounding (g and g' at their
    rounding levels) with the force pushing it in (g'' > 0): as a held phase reports its
    state (w = 1, w' = 0 up to a unit of g or g' either side), so a run started from it
    begins with a contact at t0 and is held, as one exactly on the stop and moving in is."""
    size = 0.0
    speed = 0.0
    for j in range(phi_i.shape[0]):
        size += abs(phi_i[j] * eta[j])
        speed += abs(phi_i[j] * deta[j])
    return ddg > 0.0 and abs(g) <= GAP_NOISE * (1.0 + size) and abs(dg) <= GAP_NOISE * speed


@kernel
def accumulation_point(t, t1, t2, restitution):
    """Where impacts ... < t2 < t1 <= t accumulate; t if they do not look like they do.

    The held phase starts at t (the bounces left are below the penetration tolerance); the
    reported stick start is the Zeno point t1 + d1 R / (1 - R), d1 = t1 - t2: at the
    accumulation the acceleration is constant over the bounces, so each interval is R times
    the last (the measured ratio of the last, barely resolved bounces is noisier than R).
    With fewer than two impacts (t2 = -inf: a run that starts on the stop) there is no
    sequence to extrapolate.
    """
    d1 = t1 - t2
    if not (0.0 < d1 < math.inf and t - t1 <= d1 and 0.0 < restitution < 1.0):
        return t
    return max(t, t1 + d1 * restitution / (1.0 - restitution))


@kernel
def project_to_stop(e, d, phi_i, unit_u, omega):
    """Put the state exactly on the stop with zero normal velocity; returns the energy removed."""
    before = modal_energy(e, d, omega)
    gap = dot(phi_i, e) - 1.0
    v = dot(phi_i, d)
    for j in range(e.shape[0]):
        e[j] -= phi_i[j] * gap / unit_u
        d[j] -= phi_i[j] * v / unit_u
    return before - modal_energy(e, d, omega)


@inline_kernel
def decision_status(decisions, sticks_written, stick_capacity):
    """Status of a contact decision about to be taken (``decisions`` counts this one): CHATTER
    after MAX_CONTACT_DECISIONS without progress, CAPACITY when the sticking buffer is full
    (the driver returns and is resumed with a larger one), else OK."""
    if decisions > MAX_CONTACT_DECISIONS:
        return st.CHATTER
    if sticks_written >= stick_capacity:
        return st.CAPACITY
    return st.OK
