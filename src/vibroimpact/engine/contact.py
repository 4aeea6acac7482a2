"""Build the penalty-contact phase of a scene (numpy, once per scene; see kernels/stick.py).

While the beam presses into the penalty spring (g = w(x_i) - 1 > 0) the touching modes obey
eta'' + C eta' + (D + K p p^T) eta = K p + b sin(Omega t), D = diag(omega^2), p = phi(x_i).
That is linear, so it is solved in closed form with the same complex-mode machinery as the
sticking phase: the contact phase reuses ``StickSystem`` and the kernels of kernels/stick.py,
with the penetration g in the role of the contact force (the contact ends where g falls to 0).

Accuracy for K up to 1e15 and beyond: a plain eigen-decomposition of D + K p p^T has
absolute errors ~ eps K |p|^2, which swamp its small eigenvalues.  The rank-one update is
therefore solved as a secular equation (each root found by bisection in the offset from its
nearest pole, as LAPACK's dlaed4 does) and the eigenvectors are rebuilt from the Loewner
formula (Gu & Eisenstat), so they are orthogonal to working precision.  Damping is added in
that eigenbasis, in coordinates scaled by the contact frequencies (y = (s q, q')), where the
state matrix has entries of size s ~ sqrt(K |p|^2) only: its eigenvalue errors (~ eps s) act
over contact durations ~ pi / s, a phase error of order eps whatever K is.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .held import MAX_EIGENVECTOR_CONDITION, StickSystem, pack_modes


def _secular_roots(d, p2, k):
    """Roots of 1 + k sum p2_j / (d_j - mu) = 0 as (origin index, offset tau): mu = d[o] + tau.

    d ascending and distinct, p2 > 0: one root in each (d_i, d_i+1) and one in
    (d_n, d_n + k sum p2).  Each is bisected to adjacent floats in tau, measured from the
    nearer pole, so d_j - mu = (d_j - d_o) - tau keeps full relative accuracy.
    """
    n = d.size
    upper = np.append(d[1:], d[-1] + k * p2.sum())
    origin = np.empty(n, dtype=np.intp)
    lo = np.empty(n)
    hi = np.empty(n)
    for i in range(n):
        mid = 0.5 * (d[i] + upper[i])
        f_mid = 1.0 + k * np.sum(p2 / (d - mid))
        if i == n - 1:                    # the stiff root: anywhere up to the bound
            origin[i] = i
            lo[i], hi[i] = 0.0, upper[i] - d[i]
        elif f_mid > 0.0:                 # root in the lower half: measure from d_i
            origin[i] = i
            lo[i], hi[i] = 0.0, mid - d[i]
        else:                             # upper half: from d_{i+1}
            origin[i] = i + 1
            lo[i], hi[i] = mid - d[i + 1], 0.0
    delta = d[None, :] - d[origin][:, None]          # (root, j): d_j - d_origin
    for _ in range(2200):                            # enough to reach adjacent floats
        tau = 0.5 * (lo + hi)
        if np.all((tau == lo) | (tau == hi)):        # lo, hi adjacent floats everywhere
            break
        with np.errstate(divide="ignore"):
            f = 1.0 + k * np.sum(p2[None, :] / (delta - tau[:, None]), axis=1)
        up = f > 0.0                                 # f increases with mu: root below tau
        hi = np.where(up, tau, hi)
        lo = np.where(up, lo, tau)
    return origin, 0.5 * (lo + hi), delta


def rank_one_eigh(d, p, k):
    """Eigenvalues (ascending) and orthonormal eigenvectors of diag(d) + k p p^T, k > 0.

    Accurate to working precision relative to each eigenvalue, for any k: the stiff mode
    goes to ~k |p|^2 while the others converge to the constrained (held) spectrum.
    """
    d = np.asarray(d, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64)
    origin, tau, delta = _secular_roots(d, p * p, k)
    mu = d[origin] + tau
    n = d.size
    # diff[i, j] = mu_i - d_j, from the offsets (never as a difference of large numbers)
    diff = tau[:, None] - delta
    # Loewner: k p^_j^2 = prod_i (mu_i - d_j) / prod_{i != j} (d_i - d_j), paired into O(1) ratios
    p_hat2 = np.empty(n)
    for j in range(n):
        r = diff[n - 1, j] / k
        for i in range(j):
            r *= diff[i, j] / (d[i] - d[j])
        for i in range(j, n - 1):
            r *= diff[i, j] / (d[i + 1] - d[j])
        p_hat2[j] = r
    p_hat = np.sign(p) * np.sqrt(np.abs(p_hat2))
    vectors = p_hat[None, :] / (-diff)               # row i: p^_j / (d_j - mu_i)
    vectors /= np.linalg.norm(vectors, axis=1)[:, None]
    return mu, np.ascontiguousarray(vectors.T)


@lru_cache(maxsize=64)
def _contact_modes(phi_key, omega_key, zeta, stiffness):
    """State-space decomposition of the beam pressed on the spring (touching modes only)."""
    phi = np.array(phi_key)
    omega = np.array(omega_key)
    touch = phi != 0.0
    pt = phi[touch]
    dt = omega[touch] ** 2
    mu, v = rank_one_eigh(dt, pt, stiffness)
    s = np.sqrt(mu)
    m = pt.size
    if zeta == 0.0:
        # skew-symmetric: the modes are exactly +-i s_k with vectors (e_k -+ i e_m+k)/sqrt2
        lam = np.concatenate([1j * s, -1j * s])
        w = np.zeros((2 * m, 2 * m), dtype=complex)
        idx = np.arange(m)
        w[idx, idx] = w[idx, m + idx] = 1.0 / np.sqrt(2.0)
        w[m + idx, idx] = 1j / np.sqrt(2.0)
        w[m + idx, m + idx] = -1j / np.sqrt(2.0)
        winv = w.conj().T
    else:
        a = np.zeros((2 * m, 2 * m))
        a[:m, m:] = np.diag(s)
        a[m:, :m] = -np.diag(s)
        a[m:, m:] = -(v.T @ np.diag(2.0 * zeta * omega[touch]) @ v)   # damping in the eigenbasis
        lam, w = np.linalg.eig(a)
        cond = np.linalg.cond(w)
        if cond > MAX_EIGENVECTOR_CONDITION:
            raise ValueError(f"the penalty contact phase of this scene is ill-conditioned "
                             f"(eigenvector condition {cond:.3g}); reduce beam.damping")
        winv = np.linalg.inv(w)
    # back to unscaled s = (q, q'): V = P W, V^-1 = W^-1 P^-1 with P = diag(1/s, 1)
    scale = np.concatenate([1.0 / s, np.ones(m)])
    vs = scale[:, None] * w
    vsinv = winv / scale[None, :]
    return touch, v, lam, vs, vsinv


def contact_system(phi_impact, omega, zeta, modal_force, stiffness) -> StickSystem:
    """The penalty-contact phase of the active modes as a StickSystem.

    Coordinates: eta = eta_c + Q q on the touching modes, eta_c the static equilibrium
    pressed on the spring, Q the eigenvectors of D + K p p^T.  The 'force' l0 + Re(c z) of
    the stick kernels is here the penetration g = w(x_i) - 1 (l0 = g at eta_c < 0).
    """
    return _contact_system(tuple(phi_impact), tuple(omega), float(zeta), tuple(modal_force),
                           float(stiffness))


@lru_cache(maxsize=16)
def _contact_system(phi_key, omega_key, zeta, force_key, stiffness):
    """contact_system on hashable keys (cached; kernels only read the arrays)."""
    phi_impact = np.array(phi_key)
    omega = np.array(omega_key)
    modal_force = np.array(force_key)
    touch, q, lam, v, vinv = _contact_modes(phi_key, omega_key, zeta, stiffness)
    n = phi_impact.size
    pt = phi_impact[touch]
    m = pt.size
    # static equilibrium (D + K p p^T) eta_c = K p by Sherman-Morrison: no large differences
    dinv_p = pt / omega[touch] ** 2
    denom = 1.0 + stiffness * float(pt @ dinv_p)
    eta_c = stiffness * dinv_p / denom
    g_c = -1.0 / denom
    f1 = np.concatenate([np.zeros(m), q.T @ modal_force[touch]])
    g1 = vinv @ f1
    g0 = np.zeros(2 * m, dtype=complex)
    ell = np.concatenate([q.T @ pt, np.zeros(m)])
    cvec = v.T @ ell
    basis = np.zeros((n, m))
    basis[touch] = q
    eta_star = np.zeros(n)
    eta_star[touch] = eta_c
    vectors, matrices = pack_modes(lam, v, vinv, g0, g1, cvec)
    return StickSystem(touching=touch.astype(np.float64), basis=np.ascontiguousarray(basis),
                       eta_star=eta_star, vectors=vectors, matrices=matrices,
                       l0=float(g_c), beta=0.0)
