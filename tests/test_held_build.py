"""The held beam's eigenvector check (engine/held.py): the cheap norm bound decides as the
2-norm condition number would, on matrices whose condition is set just either side of the
limit, and the sticking system it builds is unchanged (its eigen-decomposition reproduces
the constrained system matrix)."""

import numpy as np
import pytest

from vibroimpact.engine.held import MAX_EIGENVECTOR_CONDITION, _held_beam, _inverse_if_conditioned
from vibroimpact.modal import frequencies, mode_shapes


@pytest.mark.parametrize("exponent", [9.0, 9.95, 10.05, 11.0])
@pytest.mark.parametrize("n", [4, 60])
def test_condition_check_decides_as_the_svd(n, exponent):
    rng = np.random.default_rng(n)
    u, _ = np.linalg.qr(rng.normal(size=(n, n)) + 1j * rng.normal(size=(n, n)))
    w, _ = np.linalg.qr(rng.normal(size=(n, n)) + 1j * rng.normal(size=(n, n)))
    sigma = np.logspace(0.0, -exponent, n)
    v = (u * sigma) @ w.conj().T
    if np.linalg.cond(v) > MAX_EIGENVECTOR_CONDITION:
        with pytest.raises(ValueError, match="ill-conditioned .* reduce beam.damping or beam.modes"):
            _inverse_if_conditioned(v)
    else:
        np.testing.assert_array_equal(_inverse_if_conditioned(v), np.linalg.inv(v))


def test_singular_eigenvectors_are_refused_as_ill_conditioned():
    with pytest.raises(ValueError, match="ill-conditioned"):
        _inverse_if_conditioned(np.ones((3, 3), complex))


def test_held_beam_decomposition_reproduces_the_constrained_system():
    n = 40
    phi = tuple(mode_shapes(0.37, n))
    omega = tuple(frequencies(n))
    touch, q, k, c, d, v, vinv = _held_beam(phi, omega, 0.02)
    m = q.shape[1]
    a = np.zeros((2 * m, 2 * m))
    a[:m, m:] = np.eye(m)
    a[m:, :m] = -q.T @ k @ q
    a[m:, m:] = -q.T @ c @ q
    scale = np.abs(a).max()
    np.testing.assert_allclose((v * d) @ vinv, a, atol=1e-9 * scale)
