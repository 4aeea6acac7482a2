"""The sticking phase: the beam held on the stop, w(x_i) = 1 and w'(x_i) = 0, closed form.

With the touching modes (phi_j(x_i) != 0) written as eta = eta* + Q xi (Q an orthonormal basis
of phi(x_i)'s complement, eta* = phi/U), the held beam is the linear system
s' = A s + f0 + f1 sin(Omega t), s = (xi, xi').  ``engine.held.stick_system`` diagonalises it
once per scene, A = V diag(d) V^-1, so that z = V^-1 s obeys z' = d z + g0 + g1 sin(Omega t):
each z_k is propagated exactly with the same phi1-stable Duhamel terms as the flight, and
the contact force lam(t) = l0 + Re(c . z) + beta sin(Omega t) (lam > 0 pushes the beam off
the stop) is released where it falls to zero, located with a certified bound as impacts are.

Packed float64 inputs (built in Python, engine.held.pack_modes): ``vectors`` rows = d.re, d.im,
g0.re, g0.im, g1.re, g1.im, c.re, c.im (each of length r); ``matrices`` = V.re, V.im,
Vinv^T.re, Vinv^T.im (each 2m x r).  Only r representative modes are kept: of each complex
conjugate pair only one, with its V column and c doubled (the state is real, so the
conjugate mode's contribution is the complex conjugate of this one's).

The penalty contact phase (engine/contact.py) has the same form, with the penetration
g = w(x_i) - 1 in the role of lam (beta = 0): the functions below serve both, and call the
phase's output lam whichever it is.
"""

import math
from collections import namedtuple

import numpy as np

from ._jit import kernel
from .flight import duhamel_j

PackedSystem = namedtuple("PackedSystem", ["vectors", "matrices", "touching", "basis",
                                           "eta_star", "l0", "beta"])
"""The held beam or the penalty contact as the kernels take it (engine/closed_form.py, from
engine.held.StickSystem): the packed float64 arrays above, the touching modes (1.0 where
phi_j(x_i) != 0), Q, eta* and the output's l0 and beta."""

StopSystem = namedtuple("StopSystem", ["d", "g0", "g1", "c", "v", "vinv", "duhamel", "touching",
                                       "basis", "eta_star", "l0", "beta", "forcing_omega",
                                       "forced", "stiff"])
"""The beam on the stop as the kernels use it (``stick_model``): the diagonal system
z' = d z + g0 + g1 sin(Omega t) and its output lam = l0 + Re(c . z) + beta sin(Omega t);
V and V^-1 (rows: 2m held coordinates s; columns: the r modes z); ``duhamel`` rows 2q, 2q+1 =
1/(d - i w) and |d - i w| for w = 0, Omega, -Omega; ``touching`` (1.0 where phi_j(x_i) != 0),
``basis`` Q and ``eta_star`` map z to eta; Omega and whether the beam is forced; ``stiff``
the index of the stiff mode (``stiff_mode``: the penalty spring's own oscillation, which
stiff_contact.py treats in closed form), -1 where no mode stands out."""

STIFF_SEPARATION = 2.0
"""The stiff mode is one whose |d| is at least this many times every other mode's."""


@kernel
def stick_model(packed, forcing_omega, forced):
    """The ``StopSystem`` of a ``PackedSystem`` (complex arrays plus their Duhamel constants)."""
    vectors = packed.vectors
    matrices = packed.matrices
    d = vectors[0] + 1j * vectors[1]
    g0 = vectors[2] + 1j * vectors[3]
    g1 = vectors[4] + 1j * vectors[5]
    c = vectors[6] + 1j * vectors[7]
    v = matrices[0] + 1j * matrices[1]
    vinv = np.ascontiguousarray((matrices[2] + 1j * matrices[3]).T)
    m2 = d.shape[0]
    consts = np.zeros((6, m2), dtype=np.complex128)   # inv/dist for Omega' = 0, +Omega, -Omega
    for k in range(m2):
        for r, w in enumerate((0.0, forcing_omega, -forcing_omega)):
            diff = d[k] - 1j * w
            consts[2 * r + 1, k] = abs(diff)
            if diff != 0.0:
                consts[2 * r, k] = 1.0 / diff
    return StopSystem(d, g0, g1, c, v, vinv, consts, packed.touching, packed.basis,
                      packed.eta_star, packed.l0, packed.beta, forcing_omega, forced,
                      stiff_mode(d, forcing_omega))


@kernel
def stiff_mode(d, forcing_omega):
    """Index of the mode whose |d| is STIFF_SEPARATION times every other's, oscillating
    (Im d > 0) and far from the forcing frequency (|d^2 + Omega^2| >= |d|^2 / 2, so its forced
    response has the plain steady state of ``stiff_forced``); -1 if there is none."""
    if d.shape[0] == 0:
        return np.int64(-1)
    k = 0
    for j in range(d.shape[0]):
        if abs(d[j]) > abs(d[k]):
            k = j
    for j in range(d.shape[0]):
        if j != k and STIFF_SEPARATION * abs(d[j]) > abs(d[k]):
            return np.int64(-1)
    dk = d[k]
    if not dk.imag > 0.0 or abs(dk * dk + forcing_omega * forcing_omega) < 0.5 * abs(dk) ** 2:
        return np.int64(-1)
    return np.int64(k)


@kernel
def stiff_forced(sin_t, cos_t, system):
    """The steady forced response of the stiff mode at t (sin_t, cos_t = sin, cos(Omega t)):
    z_p = g1 (-d sin - Omega cos) / (d^2 + Omega^2), which solves z' = d z + g1 sin(Omega t)."""
    if not system.forced:
        return 0.0 + 0.0j
    k = system.stiff
    d = system.d[k]
    w = system.forcing_omega
    return system.g1[k] * (-d * sin_t - w * cos_t) / (d * d + w * w)


@kernel
def stiff_forced_size(system):
    """A bound on |z_p| (``stiff_forced``) at every t: |g1| (|d| + Omega) / |d^2 + Omega^2|."""
    if not system.forced:
        return 0.0
    k = system.stiff
    d = system.d[k]
    w = system.forcing_omega
    return abs(system.g1[k]) * (abs(d) + w) / abs(d * d + w * w)


@kernel
def stick_coordinates(eta, deta, system, z_out):
    """z = V^-1 (Q^T (eta - eta*), Q^T eta') for the touching modes."""
    vinv = system.vinv
    touching = system.touching
    eta_star = system.eta_star
    basis = system.basis
    m = basis.shape[1]
    s = np.zeros(2 * m)
    for r in range(m):
        for j in range(eta.shape[0]):
            if touching[j] != 0.0:
                s[r] += basis[j, r] * (eta[j] - eta_star[j])
                s[m + r] += basis[j, r] * deta[j]
    for k in range(z_out.shape[0]):
        acc = 0.0 + 0.0j
        for r in range(2 * m):
            acc += vinv[k, r] * s[r]
        z_out[k] = acc


@kernel
def stick_propagate(h, t0, z0, system, z_out):
    """z(t0 + h) from z0 at t0 (exact, resonance-safe)."""
    d = system.d
    g0 = system.g0
    g1 = system.g1
    consts = system.duhamel
    forcing_omega = system.forcing_omega
    forced = system.forced
    if forced:
        e_p = complex(math.cos(forcing_omega * h), math.sin(forcing_omega * h))
        e_m = e_p.conjugate()
        ph = complex(math.cos(forcing_omega * t0), math.sin(forcing_omega * t0))
    for k in range(d.shape[0]):
        e_d = np.exp(d[k] * h)
        zk = e_d * z0[k]
        if g0[k] != 0.0:           # the contact phase is written about its equilibrium: g0 = 0
            zk += g0[k] * duhamel_j(d[k], e_d, 1.0 + 0.0j, 0.0j, consts[0, k],
                                     consts[1, k].real, h)
        if forced:
            jp = duhamel_j(d[k], e_d, e_p, 1j * forcing_omega, consts[2, k], consts[3, k].real, h)
            jm = duhamel_j(d[k], e_d, e_m, -1j * forcing_omega, consts[4, k], consts[5, k].real, h)
            zk += g1[k] * (ph * jp - ph.conjugate() * jm) / 2j
        z_out[k] = zk


@kernel
def stick_force(t, z, system):
    """(lam, lam') at time t from z(t)."""
    d = system.d
    g0 = system.g0
    g1 = system.g1
    c = system.c
    beta = system.beta
    forcing_omega = system.forcing_omega
    s = math.sin(forcing_omega * t)
    lam = system.l0 + beta * s
    dlam = beta * forcing_omega * math.cos(forcing_omega * t)
    for k in range(d.shape[0]):
        lam += (c[k] * z[k]).real
        dlam += (c[k] * (d[k] * z[k] + g0[k] + g1[k] * s)).real
    return lam, dlam


@kernel
def stick_force_bound(z, system, horizon):
    """M >= |lam''| over [t, t + horizon].

    z'' = d^2 (z + g0/d) + d g1 sin + g1 Omega cos, and y = z + g0/d (the offset from the
    held static equilibrium) obeys y' = d y + g1 sin(Omega t), so |y_k| grows at most by
    |g1_k| H (Re d <= 0).  Measuring from the equilibrium keeps the static load -- which does
    not oscillate -- out of the bound.
    """
    d = system.d
    g0 = system.g0
    g1 = system.g1
    c = system.c
    consts = system.duhamel
    forcing_omega = system.forcing_omega
    m = abs(system.beta) * forcing_omega * forcing_omega
    for k in range(d.shape[0]):
        ad = abs(d[k])
        offset = abs(z[k] + g0[k] * consts[0, k])     # consts[0] = 1/d
        m += abs(c[k]) * (ad * ad * (offset + abs(g1[k]) * horizon) + ad * abs(g1[k])
                          + abs(g1[k]) * forcing_omega)
    return m


@kernel
def stick_band_bound(t, z, system, horizon, lam, dlam):
    """(lam0, lam1, m2) with lam(t + u) >= lam0 + lam1 u - m2 u^2 / 2 over [0, horizon]:
    the bound of ``stick_force_bound`` with each mode that rings about the load entered by
    its amplitude band where that costs less than its Taylor terms.

    y = z + g0/d is the steady forced response y_p = g1 (-d sin - Omega cos) / (d^2 + Omega^2)
    (a sinusoid: its lam'' is at most Omega^2 |c| |y_p|) plus a free part y_h with
    y_h' = d y_h, so Re(c y_h) >= -|c| |y_h(t)| e^{max(Re d, 0) H} over the step (Re d is
    zero up to rounding, of either sign, in an undamped system, and negative with damping).
    A held beam rings at its held frequencies about the load that holds it; bounded by their
    curvature, those rings throttle the step to a fraction of their period, while their band
    is only their amplitude.  Near resonance (|d^2 + Omega^2| < |d|^2 / 2) a mode keeps its
    Taylor terms."""
    d = system.d
    g0 = system.g0
    g1 = system.g1
    c = system.c
    consts = system.duhamel
    w = system.forcing_omega
    sin_t = math.sin(w * t)
    cos_t = math.cos(w * t)
    lam0 = lam
    lam1 = dlam
    m2 = abs(system.beta) * w * w
    for k in range(d.shape[0]):
        dk = d[k]
        ad = abs(dk)
        ck = abs(c[k])
        y = z[k] + g0[k] * consts[0, k]         # consts[0] = 1/d
        m2_taylor = ck * (ad * ad * (abs(y) + abs(g1[k]) * horizon) + ad * abs(g1[k])
                          + abs(g1[k]) * w)
        banded = dk != 0.0
        y_p = 0.0 + 0.0j
        y_p_size = 0.0
        if banded and system.forced and g1[k] != 0.0:
            den = dk * dk + w * w
            banded = abs(den) >= 0.5 * ad * ad
            if banded:
                y_p = g1[k] * (-dk * sin_t - w * cos_t) / den
                y_p_size = abs(g1[k]) * (ad + w) / abs(den)
        if banded:
            y_h = y - y_p
            growth = math.exp(max(dk.real, 0.0) * horizon)
            band = (c[k] * y_h).real + ck * abs(y_h) * growth   # the most y_h can lower lam
            slope = (c[k] * dk * y_h).real
            if band < abs(slope) * horizon + 0.5 * m2_taylor * horizon * horizon:
                lam0 -= band
                lam1 -= slope
                m2 += w * w * ck * y_p_size
                continue
        m2 += m2_taylor
    return lam0, lam1, m2


@kernel
def stick_soft_bounds(z, system, horizon):
    """(M2, M4) >= (|r''|, |r''''|) over [t, t + horizon] for the soft remainder r = lam minus
    the stiff mode's free oscillation (stiff_contact.py): every other mode and the stiff
    mode's steady forced response z_p.

    As in stick_force_bound: y = z + g0/d obeys y' = d y + g1 sin(Omega t), so
    y^(n) = d^n y + g1 sum_{i<n} d^(n-1-i) Omega^i sin^(i)(Omega t), and |y| grows at most by
    |g1| H; z_p^(n) has modulus Omega^n |z_p|."""
    d = system.d
    g1 = system.g1
    c = system.c
    consts = system.duhamel
    w = system.forcing_omega
    w2 = w * w
    stiff = system.stiff
    m2 = abs(system.beta) * w2
    m4 = m2 * w2
    for k in range(d.shape[0]):
        if k == stiff:
            continue
        ad = abs(d[k])
        ad2 = ad * ad
        ag = abs(g1[k])
        y = abs(z[k] + system.g0[k] * consts[0, k]) + ag * horizon
        ck = abs(c[k])
        m2 += ck * (ad2 * y + ag * (ad + w))
        m4 += ck * (ad2 * ad2 * y + ag * (ad + w) * (ad2 + w2))
    if stiff >= 0:
        zp = abs(c[stiff]) * stiff_forced_size(system)
        m2 += zp * w2
        m4 += zp * w2 * w2
    return m2, m4


@kernel
def stick_soft_rates(sin_t, cos_t, z, zp, system):
    """(r2, r3): the second and third derivatives at t (sin_t, cos_t = sin, cos(Omega t)) of the
    soft remainder (stick_soft_bounds), exact from z2 = d z1 + g1 Omega cos and
    z3 = d z2 - g1 Omega^2 sin for every mode but the stiff one, whose z_p (zp) stands in."""
    d = system.d
    g1 = system.g1
    c = system.c
    w = system.forcing_omega
    stiff = system.stiff
    r2 = -system.beta * w * w * sin_t
    r3 = -system.beta * w * w * w * cos_t
    for k in range(d.shape[0]):
        zk = zp if k == stiff else z[k]
        z1 = d[k] * zk + system.g0[k] + g1[k] * sin_t
        z2 = d[k] * z1 + g1[k] * w * cos_t
        z3 = d[k] * z2 - g1[k] * w * w * sin_t
        r2 += (c[k] * z2).real
        r3 += (c[k] * z3).real
    return r2, r3


@kernel
def stick_state(z, system, eta_out, deta_out):
    """Write eta, eta' of the touching modes from z (the others are left untouched)."""
    v = system.v
    touching = system.touching
    eta_star = system.eta_star
    basis = system.basis
    m = basis.shape[1]
    s = np.zeros(2 * m)
    for r in range(2 * m):
        acc = 0.0
        for k in range(z.shape[0]):
            acc += (v[r, k] * z[k]).real
        s[r] = acc
    for j in range(eta_out.shape[0]):
        if touching[j] != 0.0:
            e = eta_star[j]
            de = 0.0
            for r in range(m):
                e += basis[j, r] * s[r]
                de += basis[j, r] * s[m + r]
            eta_out[j] = e
            deta_out[j] = de


@kernel
def stick_force_rates(t, z, system):
    """(lam, lam', lam'') at time t from z(t): z' = d z + g0 + g1 sin, z'' = d z' + g1 Omega cos."""
    d = system.d
    g0 = system.g0
    g1 = system.g1
    c = system.c
    beta = system.beta
    forcing_omega = system.forcing_omega
    s = math.sin(forcing_omega * t)
    co = math.cos(forcing_omega * t)
    lam = system.l0 + beta * s
    dlam = beta * forcing_omega * co
    ddlam = -beta * forcing_omega * forcing_omega * s
    for k in range(d.shape[0]):
        dz = d[k] * z[k] + g0[k] + g1[k] * s
        lam += (c[k] * z[k]).real
        dlam += (c[k] * dz).real
        ddlam += (c[k] * (d[k] * dz + g1[k] * forcing_omega * co)).real
    return lam, dlam, ddlam


@kernel
def stick_force_integral(t_a, t_b, z_a, z_b, system):
    """Integral of lam over [t_a, t_b] from z at both ends (closed form: integrating
    z' = d z + g0 + g1 sin gives int z = (z_b - z_a - g0 T - g1 int sin) / d)."""
    d = system.d
    g0 = system.g0
    g1 = system.g1
    c = system.c
    consts = system.duhamel
    forcing_omega = system.forcing_omega
    span = t_b - t_a
    if forcing_omega > 0.0:
        int_sin = (math.cos(forcing_omega * t_a) - math.cos(forcing_omega * t_b)) / forcing_omega
    else:
        int_sin = 0.0
    total = system.l0 * span + system.beta * int_sin
    for k in range(d.shape[0]):
        total += (c[k] * (z_b[k] - z_a[k] - g0[k] * span - g1[k] * int_sin) * consts[0, k]).real
    return total


@kernel
def stick_force_noise(z, system):
    """Rounding level of lam = l0 + Re(c . z): 16 eps times the size of its terms."""
    c = system.c
    s = abs(system.l0)
    for k in range(c.shape[0]):
        s += abs(c[k]) * abs(z[k])
    return 16.0 * 2.220446049250313e-16 * s
