"""Integrals over one segment [0, H] of products of the functions a linear, harmonically
forced segment is made of: exponentials E(l) = e^{l h} and Duhamel terms
J(l, s) = (e^{l h} - e^{s h}) / (l - s) = h e^{s h} phi1((l - s) h) (the flight's J, resonance
included).  The energy audit (audit.py) writes each modal velocity as Re of a sum of such
atoms; work and dissipation are then sums of these integrals.

    int E(a) E(b)   = H phi1((a + b) H)
    int E(a) J(l,s) = H^2 exp[0, x, x + d],                  d = (l - s) H, x = (a + s) H
    int J J         = H^3 sum_{n,m} d1^n d2^m/((n+1)!(m+1)!) psi_{n+m+2}(x),  x = (s1 + s2) H

with psi_p(x) = int_0^1 u^p e^{x u} du.  A J is kept as a J only where |d| < RESONANT (then the
series converge to rounding in SERIES_TERMS terms); elsewhere the caller expands it into its
two exponentials, whose cancellation then costs at most a factor 1/RESONANT.  Nothing here
divides by a difference that may vanish: resonance (l = s), zeta = 0 (a + b = 0) and their
neighbourhoods are exact to rounding.
"""

import numpy as np

from ._jit import inline_kernel, kernel
from .flight import PHI1_SERIES_RADIUS, _phi1_series

RESONANT = 0.25          # |(l - s) H| below which a Duhamel term is kept whole
SERIES_TERMS = 14        # (1/4)^14 / 15! < 1e-20
PSI_MAX = SERIES_TERMS + 2
E_ATOM = 0               # atom kinds: e^{l h}
J_ATOM = 1               # (e^{l h} - e^{s h}) / (l - s)


@kernel
def h_phi1(z, e_z, length):
    """int_0^H e^{z h} dh = H phi1(z H), given e_z = e^{z H} (often a product of exponentials
    already known): the series where |z H| is small, (e^{zH} - 1)/z elsewhere."""
    zh = z * length
    if abs(zh.real) + abs(zh.imag) < PHI1_SERIES_RADIUS:
        return length * _phi1_series(zh)
    return (e_z - 1.0) / z


@kernel
def h_phi1_inv(z, e_z, inv_z, size, length):
    """``h_phi1`` given also 1/z (0 where z = 0) and |z|: no division."""
    if size * length < PHI1_SERIES_RADIUS:
        return length * _phi1_series(z * length)
    return (e_z - 1.0) * inv_z


@kernel
def psi_table(x, out, top):
    """out[p] = int_0^1 u^p e^{x u} du for p = 0 .. top, for any complex x with Re x <= 0:
    upward recurrence psi_p = (e^x - p psi_{p-1}) / x where it is stable (p <= |x|), downward
    psi_{p-1} = (e^x - x psi_p) / p for the rest, from far enough above that the start's error
    has shrunk by prod |x| / p < 1e-18 (Miller)."""
    ex = np.exp(x)
    size = abs(x)
    if abs(x.real) + abs(x.imag) < PHI1_SERIES_RADIUS:
        out[0] = _phi1_series(x)
    else:
        out[0] = (ex - 1.0) / x
    k = min(top, int(size))
    if k >= 1:
        inv_x = 1.0 / x
        for p in range(1, k + 1):
            out[p] = (ex - p * out[p - 1]) * inv_x
    if k < top:
        start = top + 20 + 3 * int(size)
        psi = ex / (start + 1.0)
        for p in range(start, k + 1, -1):
            psi = (ex - x * psi) * (1.0 / p)
            if p - 1 <= top:
                out[p - 1] = psi


@kernel
def pair_integral(kind1, l1, s1, kind2, l2, s2, length, psi):
    """int_0^H atom1(h) atom2(h) dh for atoms (kind, l, s) (s unused for E); psi: scratch of
    PSI_MAX + 1 complex entries."""
    if kind1 == E_ATOM and kind2 == E_ATOM:
        z = l1 + l2
        return h_phi1(z, np.exp(z * length), length)
    if kind1 == J_ATOM and kind2 == J_ATOM:
        d1 = (l1 - s1) * length
        d2 = (l2 - s2) * length
        order = _jj_order(max(abs(d1), abs(d2)))
        psi_table((s1 + s2) * length, psi, order + 1)
        total = 0.0 + 0.0j
        p1 = 1.0 + 0.0j                 # d1^n / (n+1)!
        for n in range(order):
            p2 = 1.0 + 0.0j             # d2^m / (m+1)!
            for m in range(order - n):
                total += p1 * p2 * psi[n + m + 2]
                p2 = p2 * (d2 * (1.0 / (m + 2)))
            p1 = p1 * (d1 * (1.0 / (n + 2)))
        return length * length * length * total
    if kind1 == J_ATOM:                 # E . J with the exponential first
        return length * length * exp_dd(l2 + s1, l1 - s1, length)
    return length * length * exp_dd(l1 + s2, l2 - s2, length)


@kernel
def _jj_order(size):
    """Terms n + m < order of the J J series for |d| <= size: the rest is below
    (2 size)^order / (order + 2)! < 1e-17."""
    if size <= 1e-4:
        return 4
    if size <= 1e-2:
        return 7
    if size <= 0.05:
        return 10
    return SERIES_TERMS


@kernel
def exp_dd(u, v, length):
    """exp[0, x, x + d] = (phi1(x + d) - phi1(x)) / d for x = u H, d = v H, |d| < RESONANT:
    for |x| >= 2, (x e^x phi1(d) - e^x + 1) / (x (x + d)) (no cancellation there: checked to
    ~20 eps against extended precision); else the series sum_k h_k(x, x + d) / (k + 2)!,
    h_k the complete symmetric polynomials."""
    x = u * length
    d = v * length
    y = x + d
    if abs(x) >= 2.0:
        ex = np.exp(x)
        return (x * ex * _phi1_series(d) - ex + 1.0) / (x * y)
    size = max(abs(x), abs(y))
    terms = 14 if size <= 0.25 else (20 if size <= 1.0 else 25)   # (k+1) size^k/(k+2)! < 1e-17
    h = 1.0 + 0.0j
    yk = 1.0 + 0.0j
    term = 0.5
    total = 0.5 + 0.0j
    for k in range(1, terms):
        yk = yk * y
        h = x * h + yk
        term = term * (1.0 / (k + 2))      # the division off the dependent chain
        total += h * term
    return total


@kernel
def quadratic_integral(coef, kind, lam, sig, count, weight, length, psi):
    """int_0^H Re(sum_k coef_k atom_k(h))^2 dh * weight, for the first ``count`` atoms:
    (1/2) Re sum_{k,l} [c_k c_l int a_k a_l + c_k conj(c_l) int a_k conj(a_l)]."""
    total = 0.0
    for k in range(count):
        for q in range(count):
            same = pair_integral(kind[k], lam[k], sig[k], kind[q], lam[q], sig[q], length, psi)
            cross = pair_integral(kind[k], lam[k], sig[k], kind[q], lam[q].conjugate(),
                                  sig[q].conjugate(), length, psi)
            total += (coef[k] * coef[q] * same + coef[k] * coef[q].conjugate() * cross).real
    return 0.5 * weight * total


@kernel
def forced_integral(coef, kind, lam, sig, count, phase, omega, length, psi):
    """int_0^H sin(Omega (t0 + h)) Re(sum_k coef_k atom_k(h)) dh, phase = e^{i Omega t0}:
    sin(Omega (t0 + h)) = Re(-i phase e^{i Omega h})."""
    f = -1j * phase
    w = 1j * omega
    total = 0.0
    for k in range(count):
        a = pair_integral(E_ATOM, w, w, kind[k], lam[k], sig[k], length, psi)
        b = pair_integral(E_ATOM, w, w, kind[k], lam[k].conjugate(), sig[k].conjugate(),
                          length, psi)
        total += (f * coef[k] * a + f * coef[k].conjugate() * b).real
    return 0.5 * total

