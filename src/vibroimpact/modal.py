"""Modal basis of the pinned-pinned beam: shapes, frequencies, projections (numpy, once per scene).

phi_j(x) = sqrt(2) sin(j pi x) (mass-normalised on [0, 1]), omega_j = (j pi)^2.
"""

import math

import numpy as np

SQRT2 = math.sqrt(2.0)
NODE_TOL = 1e-13


def frequencies(n_modes):
    """Natural frequencies omega_j = (j pi)^2, j = 1..n_modes."""
    j = np.arange(1, n_modes + 1, dtype=np.float64)
    return (j * np.pi) ** 2


def mode_shapes(x, n_modes):
    """phi_j(x) for j = 1..n_modes; exactly 0 where x is a node (j x an integer).

    Returns shape (n_modes,) for scalar x, (len(x), n_modes) for an array.
    """
    xs = np.asarray(x, dtype=np.float64)
    jx = np.multiply.outer(xs, np.arange(1, n_modes + 1, dtype=np.float64))
    node = np.abs(jx - np.round(jx)) < NODE_TOL
    return np.where(node, 0.0, SQRT2 * np.sin(np.pi * jx))


def sine_series_to_modal(coeffs, n_modes):
    """w(x) = sum_k a_k sin(k pi x)  ->  eta_j = a_j / sqrt(2) (exact; k > n_modes dropped)."""
    eta = np.zeros(n_modes)
    a = np.asarray(coeffs, dtype=np.float64)[:n_modes]
    eta[: a.size] = a / SQRT2
    return eta


def project(shape, n_modes, nodes=None):
    """Eq. 9 for an arbitrary shape: eta_j = int_0^1 shape(x) phi_j(x) dx by Gauss-Legendre.

    ``shape`` is a vectorised callable of x in [0, 1].  The default node count integrates
    products with modes up to n_modes exactly for shapes that are polynomials of degree
    below ~ 2*nodes - 2*n_modes; pass more ``nodes`` for rough shapes.
    """
    if nodes is None:
        nodes = max(64, 4 * n_modes)
    xg, wg = np.polynomial.legendre.leggauss(int(nodes))
    x = 0.5 * (xg + 1.0)
    w = 0.5 * wg
    values = np.asarray(shape(x), dtype=np.float64)
    if values.shape != x.shape:
        raise ValueError(f"shape(x) must return an array of shape {x.shape}, got {values.shape}")
    return (w * values) @ mode_shapes(x, n_modes)


def collocation_matrix(points, x_impact, n_modes, restitution):
    """Eq. 16: C = Phi^-1 D Phi with Phi's rows phi(x) at the points and at x_i."""
    rows = np.vstack([mode_shapes(np.asarray(points, dtype=np.float64), n_modes).reshape(-1, n_modes),
                      mode_shapes(x_impact, n_modes)[None, :]])
    d = np.ones(n_modes)
    d[-1] = -restitution
    return np.linalg.solve(rows, d[:, None] * rows)


def energy(eta, deta, omega):
    """E = 1/2 sum (eta'^2 + omega^2 eta^2), along the last axis."""
    eta = np.asarray(eta)
    deta = np.asarray(deta)
    return 0.5 * np.sum(deta**2 + (omega * eta) ** 2, axis=-1)


def excitable_modes(phi_impact, phi_force, eta0, deta0, coupled):
    """Boolean mask of modes the stop, the force or the initial state can excite.

    A mode with phi_j(x_i) = 0 never feels an impulse at x_i, one with phi_j(x_f) F = 0 never
    feels the force, and one at rest stays at rest: such modes are dropped without changing
    the result.  ``coupled`` (the collocation law mixes all modes) keeps every mode.
    """
    if coupled:
        return np.ones(phi_impact.shape[0], dtype=bool)
    return (phi_impact != 0.0) | (phi_force != 0.0) | (eta0 != 0.0) | (deta0 != 0.0)
