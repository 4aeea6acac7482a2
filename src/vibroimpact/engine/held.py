"""Build the sticking-phase system of a scene (numpy, once per scene; see kernels/stick.py).

The held beam keeps its modal damping operator C = diag(2 zeta omega): with it the projected
system is not classically damped, so it is diagonalised in state space (complex modes).
The touching modes' constrained frequencies strictly interlace the free ones, so the
eigenvalues are distinct and V is well conditioned; modes with phi_j(x_i) = 0 do not feel the
stop and keep flying.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from functools import lru_cache

import numpy as np
import scipy.linalg

MAX_EIGENVECTOR_CONDITION = 1e10


@dataclass(frozen=True)
class StickSystem:
    touching: np.ndarray    # (n,) 1.0 where phi_j(x_i) != 0
    basis: np.ndarray       # (n, m) orthonormal complement of phi within the touching modes
    eta_star: np.ndarray    # (n,) phi / U on the touching modes
    vectors: np.ndarray     # (8, r) d, g0, g1, c (re, im) of the r representative modes
    matrices: np.ndarray    # (4, 2m, r) V, (V^-1)^T (re, im)
    l0: float               # constant part of the contact force
    beta: float             # its direct forcing coefficient (times sin(Omega t))


def pack_modes(d, v, vinv, g0, g1, cvec):
    """(vectors, matrices) of kernels/stick.py from a real system's complex modes.

    Of each conjugate pair only the mode with Im d > 0 is kept, its V column and c doubled:
    the state is real, so the pair's contributions are complex conjugates and sum to twice
    the real part -- half the work in every propagation.  Real modes keep weight 1.
    """
    two_m = d.size
    pos = np.flatnonzero(d.imag > 0.0)
    real = np.flatnonzero(d.imag == 0.0)
    if 2 * pos.size + real.size == two_m and np.allclose(
            np.sort_complex(d[d.imag < 0.0]), np.sort_complex(d[pos].conj()), rtol=1e-12, atol=0):
        keep = np.concatenate([pos, real])
        weight = np.concatenate([np.full(pos.size, 2.0), np.ones(real.size)])
    else:                                   # not paired cleanly: keep every mode
        keep = np.arange(two_m)
        weight = np.ones(two_m)
    dk, g0k, g1k = d[keep], g0[keep], g1[keep]
    ck = cvec[keep] * weight
    vk = v[:, keep] * weight[None, :]
    vinv_t = vinv[keep, :].T
    vectors = np.ascontiguousarray(np.vstack([dk.real, dk.imag, g0k.real, g0k.imag, g1k.real,
                                              g1k.imag, ck.real, ck.imag]))
    matrices = np.ascontiguousarray(np.stack([vk.real, vk.imag, vinv_t.real, vinv_t.imag]))
    return vectors, matrices


@lru_cache(maxsize=64)
def _held_beam(phi_key, omega_key, zeta):
    """Eigen-decomposition of the held beam (depends on stop position, modes and damping only)."""
    phi = np.array(phi_key)
    omega = np.array(omega_key)
    touch = phi != 0.0
    pt = phi[touch]
    nt = pt.size
    q = scipy.linalg.null_space(pt[None, :]) if nt > 1 else np.zeros((1, 0))
    k = np.diag(omega[touch] ** 2)
    c = np.diag(2.0 * zeta * omega[touch])
    m = nt - 1
    a = np.zeros((2 * m, 2 * m))
    a[:m, m:] = np.eye(m)
    a[m:, :m] = -q.T @ k @ q
    a[m:, m:] = -q.T @ c @ q
    d, v = np.linalg.eig(a) if m else (np.zeros(0, complex), np.zeros((0, 0), complex))
    vinv = _inverse_if_conditioned(v) if m else v
    return touch, q, k, c, d, v, vinv


def _inverse_if_conditioned(v):
    """V^-1, or the ValueError of an eigenvector matrix with 2-norm condition above
    MAX_EIGENVECTOR_CONDITION.  The condition is bounded first by the 1- and inf-norms of V
    and V^-1 (||A||_2 <= sqrt(||A||_1 ||A||_inf)): below the limit that settles it, and the
    SVD, which took half of the build at 200 modes, is needed only above it."""
    try:
        vinv = np.linalg.inv(v)
    except np.linalg.LinAlgError:
        vinv = None
    if vinv is not None:
        bound = math.sqrt(np.linalg.norm(v, 1) * np.linalg.norm(v, np.inf)
                          * np.linalg.norm(vinv, 1) * np.linalg.norm(vinv, np.inf))
        if bound <= MAX_EIGENVECTOR_CONDITION or np.linalg.cond(v) <= MAX_EIGENVECTOR_CONDITION:
            return vinv
    raise ValueError(f"the sticking phase of this scene is ill-conditioned (eigenvector "
                     f"condition {np.linalg.cond(v):.3g}); reduce beam.damping or beam.modes")


def stick_system(phi_impact, omega, zeta, modal_force):
    """The StickSystem of the active modes (arrays in the order of the Model's modes).

    Cached per (stop, modes, damping, force): a sweep over e.g. the forcing frequency builds
    it once per distinct force vector.  The arrays are shared: kernels only read them."""
    return _stick_system(tuple(phi_impact), tuple(omega), float(zeta), tuple(modal_force))


@lru_cache(maxsize=16)
def _stick_system(phi_key, omega_key, zeta, force_key):
    phi_impact = np.array(phi_key)
    modal_force = np.array(force_key)
    touch, q, k, c, d, v, vinv = _held_beam(phi_key, omega_key, zeta)
    n = phi_impact.size
    pt = phi_impact[touch]
    u = float(pt @ pt)
    m = q.shape[1]
    eta_star_t = pt / u
    f0 = np.concatenate([np.zeros(m), -q.T @ k @ eta_star_t])
    f1 = np.concatenate([np.zeros(m), q.T @ modal_force[touch]])
    ell = np.concatenate([-(pt @ k @ q), -(pt @ c @ q)]) / u
    g0 = vinv @ f0
    g1 = vinv @ f1
    cvec = v.T @ ell
    basis = np.zeros((n, m))
    basis[touch] = q
    eta_star = np.zeros(n)
    eta_star[touch] = eta_star_t
    vectors, matrices = pack_modes(d, v, vinv, g0, g1, cvec)
    return StickSystem(
        touching=touch.astype(np.float64), basis=np.ascontiguousarray(basis), eta_star=eta_star,
        vectors=vectors, matrices=matrices,
        l0=float(-(pt @ k @ eta_star_t) / u), beta=float(pt @ modal_force[touch] / u),
    )
