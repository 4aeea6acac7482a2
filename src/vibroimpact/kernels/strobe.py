"""What a bifurcation sweep keeps of a run, compiled: the period of the orbit the
stroboscopic samples repeat, and the impacts in each recorded forcing period.  Per point
these are a few microseconds, where the same numpy code took tens (most of a short point's
time beyond the kernel)."""

from __future__ import annotations

import math

import numpy as np

from ._jit import kernel


@kernel
def orbit_period(states, omega, max_period, tolerance):
    """Smallest p <= min(max_period, k // 2) with states[m + p] ~ states[m] for every m.

    ``states`` (k, 2n): modal displacements then velocities at consecutive stroboscopic
    samples; ``omega`` the n natural frequencies.  Distances in the energy norm
    ||(omega eta, eta')|| relative to the largest norm in the window: p qualifies if
    max_m ||x_{m+p} - x_m|| <= tolerance * max_m ||x_m||.  0: no p qualifies, fewer than two
    samples, or a sample is not finite.
    """
    k = states.shape[0]
    n = omega.shape[0]
    if k < 2:
        return 0
    x = np.empty((k, 2 * n))
    scale = 0.0
    for m in range(k):
        norm2 = 0.0
        for j in range(n):
            a = states[m, j] * omega[j]
            b = states[m, n + j]
            if not (math.isfinite(a) and math.isfinite(b)):
                return 0
            x[m, j] = a
            x[m, n + j] = b
            norm2 += a * a + b * b
        scale = max(scale, math.sqrt(norm2))
    limit = tolerance * scale
    top = min(max_period, k // 2)
    for p in range(1, top + 1):
        if _distance(x, k - 1, k - 1 - p) > limit:        # cheap filter: the last sample
            continue
        worst = 0.0
        for m in range(k - p):
            worst = max(worst, _distance(x, m + p, m))
            if worst > limit:
                break
        if worst <= limit:
            return p
    return 0


@kernel
def _distance(x, a, b):
    total = 0.0
    for j in range(x.shape[1]):
        d = x[a, j] - x[b, j]
        total += d * d
    return math.sqrt(total)


@kernel
def impacts_per_period(times, velocities, period, first, complete, counts, largest):
    """Impact count and largest pre-impact velocity in each of the first ``complete``
    forcing periods from period number ``first`` (NaN beyond them, and NaN velocity in a
    period without impact).  ``counts``, ``largest``: the recorded periods' outputs."""
    rec = counts.shape[0]
    counts[:] = np.nan
    largest[:] = np.nan
    for k in range(complete):
        counts[k] = 0.0
    for r in range(times.shape[0]):
        k = int(math.floor(times[r] / period)) - first
        k = min(max(k, 0), rec - 1)
        if k >= complete:
            continue
        counts[k] += 1.0
        v = velocities[r]
        if not largest[k] >= v:          # NaN (no impact yet) or smaller
            largest[k] = v
    return 0
