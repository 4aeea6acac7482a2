"""What a bifurcation sweep keeps of a run, compiled: w and w' at the stop per sample, the
impacts in each recorded forcing period, the period of the orbit the stroboscopic samples
repeat, the last and end states (``reduce_run``, one call per point).  A few microseconds,
where the same numpy code took tens (most of a short point's time beyond the kernel)."""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from ._jit import kernel
from .records import IMPACT_COLUMNS
from .status import NONFINITE, OK

IMPACT_TIME = IMPACT_COLUMNS["impact_time"]
VELOCITY_BEFORE = IMPACT_COLUMNS["velocity_before"]


@kernel
def settled_period(states, eta, deta, omega, max_period, tolerance):
    """``orbit_period`` of the samples, or -1 if a sample or the end state (eta, deta) is not
    finite: one call for what a sweep point checks."""
    for j in range(eta.shape[0]):
        if not (math.isfinite(eta[j]) and math.isfinite(deta[j])):
            return -1
    for m in range(states.shape[0]):
        for j in range(states.shape[1]):
            if not math.isfinite(states[m, j]):
                return -1
    return orbit_period(states, omega, max_period, tolerance)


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
def impacts_per_period(impacts, period, first, complete, counts, largest):
    """Impact count and largest pre-impact velocity in each of the first ``complete``
    forcing periods from period number ``first`` (NaN beyond them, and NaN velocity in a
    period without impact).  ``impacts``: a run's impact rows (``records.IMPACT_FIELDS``);
    ``counts``, ``largest``: the recorded periods' outputs."""
    rec = counts.shape[0]
    counts[:] = np.nan
    largest[:] = np.nan
    for k in range(complete):
        counts[k] = 0.0
    for r in range(impacts.shape[0]):
        k = int(math.floor(impacts[r, IMPACT_TIME] / period)) - first
        k = min(max(k, 0), rec - 1)
        if k >= complete:
            continue
        counts[k] += 1.0
        v = impacts[r, VELOCITY_BEFORE]
        if not largest[k] >= v:          # NaN (no impact yet) or smaller
            largest[k] = v
    return 0


RunView = namedtuple("RunView", ["samples", "impacts", "eta", "deta", "t_reached", "status"])
"""What a point keeps of its run: the stroboscopic samples (k, 2 na) and the end state (na)
of the simulated modes, the impact rows, the time reached, the status."""
PointModes = namedtuple("PointModes", ["active", "phi", "omega", "n_modes"])
"""The simulated modes (0-based, int64), phi_j(x_i) and omega_j of each, and the scene's
number of modes (the rows' modal vectors are written up to it, padding beyond)."""
Sampling = namedtuple("Sampling", ["period", "first", "record", "max_period", "tolerance"])
"""The forcing period, the first recorded period's number, the periods recorded, and the
orbit detection's limits."""
PointRows = namedtuple("PointRows", [
    "strobe", "impacts", "largest", "status", "orbit_period", "orbit_impacts",
    "periods_reached", "eta_last", "eta_dot_last", "eta_final", "eta_dot_final"])
"""A chunk's per-point arrays that ``reduce_run`` writes (one row per point; the modal ones
padded to the chunk's number of modes, integer ones int64)."""


@kernel
def reduce_run(run, modes, sampling, rows, r):
    """Row ``r`` of ``rows`` from one run: w and w' at the stop at each sample, the status
    (ok becomes nonfinite where a sample or the end state is not, or samples are missing),
    the impacts per recorded period, the orbit's period and impacts, the last sample's and
    the end state.  Returns the status."""
    samples = run.samples
    k = samples.shape[0]
    na = modes.phi.shape[0]
    n = modes.n_modes
    for m in range(k):
        w = 0.0
        v = 0.0
        for j in range(na):
            w += samples[m, j] * modes.phi[j]
            v += samples[m, na + j] * modes.phi[j]
        rows.strobe[r, m, 0] = w
        rows.strobe[r, m, 1] = v
    status = run.status
    p = 0
    if status == OK:
        p = settled_period(samples, run.eta, run.deta, modes.omega, sampling.max_period,
                           sampling.tolerance)
        if p < 0 or k != sampling.record:
            status = NONFINITE
            p = 0
    rec = sampling.record
    complete = rec
    if status != OK:
        reached = int(math.floor(run.t_reached / sampling.period + 1e-9)) - sampling.first
        complete = max(0, min(rec, reached))
    impacts_per_period(run.impacts, sampling.period, sampling.first, complete, rows.impacts[r],
                       rows.largest[r])
    rows.status[r] = status
    rows.orbit_period[r] = p
    orbit = -1
    if p > 0:
        total = 0.0
        for m in range(rec - p, rec):
            total += rows.impacts[r, m]
        orbit = int(total)
    rows.orbit_impacts[r] = orbit
    rows.periods_reached[r] = run.t_reached / sampling.period
    if k == rec:
        _scatter(samples[k - 1, :na], samples[k - 1, na:], modes.active, n, rows.eta_last[r],
                 rows.eta_dot_last[r])
    _scatter(run.eta, run.deta, modes.active, n, rows.eta_final[r], rows.eta_dot_final[r])
    return status


@kernel
def _scatter(eta, deta, active, n, eta_out, deta_out):
    """The first n entries of (eta_out, deta_out): the simulated modes' (eta, deta) at their
    mode numbers ``active``, zero elsewhere."""
    for j in range(n):
        eta_out[j] = 0.0
        deta_out[j] = 0.0
    for a in range(active.shape[0]):
        eta_out[active[a]] = eta[a]
        deta_out[active[a]] = deta[a]
