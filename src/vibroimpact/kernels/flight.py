"""Closed-form flight of the damped, harmonically forced modal oscillators (Eq. 8).

Each mode obeys  eta'' + 2 a eta' + omega^2 eta = b sin(Omega t),  a = zeta omega.
With mu = -a + i omega_d the impulse response is g(tau) = Im-free form
(e^{mu tau} - e^{conj(mu) tau}) / (2 i omega_d), and the Duhamel integral of the forcing is
written through

    J(lam, h) = int_0^h e^{lam (h - s)} e^{i Omega s} ds = h e^{i Omega h} phi1((lam - i Omega) h),

with phi1(z) = (e^z - 1)/z evaluated by its Taylor series for small |z|.  At resonance
(lam = i Omega) this is simply h e^{i Omega h}: there is no 1/(omega^2 - Omega^2) anywhere, so
exact resonance, near resonance and vanishing damping are all evaluated to rounding error.
The forcing phase e^{i Omega t0} is taken from the absolute segment start time, never
accumulated, so long horizons keep the phase.
"""

import math
from collections import namedtuple

import numpy as np

from ._jit import inline_kernel, kernel

Modes = namedtuple("Modes", ["omega", "decay", "omega_d", "b", "forcing_omega", "forced"])
"""The simulated modes as the kernels take them (engine/closed_form.py builds it): natural
frequencies omega, decay rates a = zeta omega, damped frequencies omega_d, modal forces b, the
forcing frequency Omega and whether the beam is forced."""

Flight = namedtuple("Flight", list(Modes._fields) + [
    "inv1", "inv2", "dist1", "dist2", "inv_wd", "abs_b", "step_rate", "time_scale",
    "reset_step", "bandwidth"])
"""``Modes`` plus what the kernels derive from it once per run (``flight_model``): the Duhamel
constants of mu = -a + i omega_d and its conjugate, inv1/inv2 = 1/(lam - i Omega),
dist1/dist2 = |lam - i Omega|, inv_wd = 1/omega_d; for the certified step bound |b_j| (0
unforced) and omega_j + 2 a_j; the time scale 1 / max omega (of event-time tolerances), the
horizon 0.5 / min omega after a phase change (a step found near a root is no guide to the
next one) and the bandwidth of the modal velocities (highest frequency in them)."""

FlightBase = namedtuple("FlightBase", ["t", "phase", "eta", "deta"])
"""Where the current flight segment starts: time t0, forcing phase e^{i Omega t0} and the modal
state (eta, eta') there.  Every state of the segment is propagated from it, so no
error accumulates inside a segment."""

PHI1_SERIES_RADIUS = 0.25  # |z| below which phi1 uses its Taylor series (13 terms: < 3e-18)
_RECIPROCALS = 1.0 / np.arange(1.0, 15.0)     # _RECIPROCALS[k] = 1 / (k + 1)


@inline_kernel
def _phi1_series(z):
    """(e^z - 1)/z for small complex z, Horner form of sum z^k/(k+1)!, with as many terms as
    |z| needs for a remainder below 1e-17 (|z|^n/(n+1)!: 4 terms to 1e-4, 7 to 1e-2, 9 to
    0.05, 13 to the series radius 0.25) -- short steps are the common case."""
    size = abs(z.real) + abs(z.imag)          # >= |z|
    if size <= 1e-4:
        terms = 4
    elif size <= 1e-2:
        terms = 7
    elif size <= 0.05:
        terms = 9
    else:
        terms = 13
    acc = 1.0 + 0.0j
    for k in range(terms, 0, -1):
        # (acc z) / (k + 1) by parts, as a product: a division is the longest link of this
        # dependent chain (and numba divides a complex by a real as by a complex)
        w = acc * z
        acc = complex(1.0 + w.real * _RECIPROCALS[k], w.imag * _RECIPROCALS[k])
    return acc


@inline_kernel
def duhamel_j(lam, e_lam_h, e_iwh, i_omega, inv_d, dist, h):
    """J(lam, h) = (e^{lam h} - e^{i Omega h}) inv_d, inv_d = 1/(lam - i Omega), dist = |lam - i Omega|.

    Uses h e^{i Omega h} phi1((lam - i Omega) h) when that argument is small, so it stays
    exact as lam -> i Omega (resonance).
    """
    if dist * h < PHI1_SERIES_RADIUS:
        return h * e_iwh * _phi1_series((lam - i_omega) * h)
    return (e_lam_h - e_iwh) * inv_d


@kernel
def flight_model(modes):
    """The ``Flight`` of ``modes`` (inverse 0 where lam = i Omega exactly)."""
    omega = modes.omega
    decay = modes.decay
    omega_d = modes.omega_d
    b = modes.b
    forcing_omega = modes.forcing_omega
    forced = modes.forced
    n = decay.shape[0]
    inv1 = np.zeros(n, dtype=np.complex128)
    inv2 = np.zeros(n, dtype=np.complex128)
    dist1 = np.zeros(n)
    dist2 = np.zeros(n)
    for j in range(n):
        d1 = complex(-decay[j], omega_d[j] - forcing_omega)
        d2 = complex(-decay[j], -omega_d[j] - forcing_omega)
        dist1[j] = abs(d1)
        dist2[j] = abs(d2)
        if d1 != 0.0:
            inv1[j] = 1.0 / d1
        if d2 != 0.0:
            inv2[j] = 1.0 / d2
    inv_wd = 1.0 / omega_d
    abs_b = np.abs(b) if forced else np.zeros(omega.shape[0])
    bandwidth = omega.max() + (forcing_omega if forced else 0.0)
    if decay.max() > 0.0:
        bandwidth = max(bandwidth, 2.0 * omega.max())
    return Flight(omega, decay, omega_d, b, forcing_omega, forced, inv1, inv2, dist1, dist2,
                  inv_wd, abs_b, omega + 2.0 * decay, 1.0 / omega.max(), 0.5 / omega.min(),
                  bandwidth)


@inline_kernel
def forcing_phase(forcing_omega, t0):
    """e^{i Omega t0} from the absolute time (never accumulated)."""
    return complex(math.cos(forcing_omega * t0), math.sin(forcing_omega * t0))


@inline_kernel
def _sin_over(s, wd, h):
    """sin(wd h)/wd given s = sin(wd h), stable for wd h -> 0 (near-critical damping)."""
    x = wd * h
    if abs(x) < 1e-4:
        return h * (1.0 - x * x / 6.0)
    return s / wd


@inline_kernel
def flight_state(h, ph0, eta0, deta0, flight, eta_out, deta_out):
    """Modal state at t0 + h from (eta0, deta0) at t0; writes eta_out, deta_out.

    ``ph0`` = forcing_phase(Omega, t0), ``flight`` = flight_model(...).  Without forcing
    (``flight.forced`` False) no forcing term is computed.
    """
    omega = flight.omega
    decay = flight.decay
    omega_d = flight.omega_d
    b = flight.b
    forcing_omega = flight.forcing_omega
    forced = flight.forced
    inv1 = flight.inv1
    inv2 = flight.inv2
    dist1 = flight.dist1
    dist2 = flight.dist2
    inv_wd = flight.inv_wd
    n = omega.shape[0]
    if forced:
        e_iwh = complex(math.cos(forcing_omega * h), math.sin(forcing_omega * h))
        i_omega = 1j * forcing_omega
    for j in range(n):
        a = decay[j]
        wd = omega_d[j]
        x = wd * h
        c = math.cos(x)
        s = math.sin(x)
        e = math.exp(-a * h) if a > 0.0 else 1.0
        s_over = _sin_over(s, wd, h)
        e0 = eta0[j]
        v0 = deta0[j]
        eta_out[j] = e * (e0 * (c + a * s_over) + v0 * s_over)
        deta_out[j] = e * (v0 * (c - a * s_over) - e0 * omega[j] * omega[j] * s_over)
        if forced and b[j] != 0.0:
            mu = complex(-a, wd)
            mub = complex(-a, -wd)
            j1 = duhamel_j(mu, complex(e * c, e * s), e_iwh, i_omega, inv1[j], dist1[j], h)
            j2 = duhamel_j(mub, complex(e * c, -e * s), e_iwh, i_omega, inv2[j], dist2[j], h)
            # b Im(ph0 X / (2 i omega_d)) = -b Re(ph0 X) / (2 omega_d)
            scale = -0.5 * b[j] * inv_wd[j]
            eta_out[j] += scale * (ph0 * (j1 - j2)).real
            deta_out[j] += scale * (ph0 * (mu * j1 - mub * j2)).real


@inline_kernel
def modal_acceleration(t, eta, deta, flight, j):
    """eta_j'' from the equation of motion at time t."""
    omega = flight.omega
    acc = -2.0 * flight.decay[j] * deta[j] - omega[j] * omega[j] * eta[j]
    if flight.forced:
        acc += flight.b[j] * math.sin(flight.forcing_omega * t)
    return acc


@inline_kernel
def modal_energy(eta, deta, omega):
    """E = 1/2 sum (eta'^2 + omega^2 eta^2)."""
    e = 0.0
    for j in range(omega.shape[0]):
        e += deta[j] * deta[j] + omega[j] * omega[j] * eta[j] * eta[j]
    return 0.5 * e
