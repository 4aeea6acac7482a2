"""The contact rules both drivers share (kernels/impact.py, kernels/decisions.py), each
against its naive twin in tests/naive.py: a bug here would pass on exact and rk4/dopri5
alike, so it is tested on its own."""

import math
import os
import sys

import numpy as np
import pytest

from vibroimpact import modal
from vibroimpact.kernels.decisions import (accumulation_point, holds_after_impact,
                                           project_to_stop)
from vibroimpact.kernels.impact import COLLOCATION, IMPULSE, apply_impact

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import naive  # noqa: E402

RNG = np.random.default_rng(20261216)


@pytest.mark.parametrize("n, x_i", [(1, 0.5), (4, 0.5), (7, 0.3), (12, 0.71)])
@pytest.mark.parametrize("R", [0.0, 0.5, 0.8, 1.0])
def test_impulse_map_against_naive(n, x_i, R):
    phi_i = modal.mode_shapes(x_i, n)
    unit_u = math.fsum(phi_i**2)
    for _ in range(5):
        deta = RNG.normal(size=n)
        want, p_want = naive.impact_map(deta.copy(), n, x_i, "impulse", R)
        got = deta.copy()
        p = apply_impact(IMPULSE, got, phi_i, unit_u, R, np.zeros((0, 0)), np.zeros(n),
                         float(phi_i @ deta))
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)
        assert p == pytest.approx(p_want, rel=1e-13)
        assert phi_i @ got == pytest.approx(-R * (phi_i @ deta), rel=1e-12, abs=1e-13)


@pytest.mark.parametrize("points", [(0.25,), (0.2, 0.7, 0.9), (0.1, 0.3, 0.6, 0.8, 0.95)])
def test_collocation_map_against_naive(points):
    n, x_i, R = len(points) + 1, 0.5, 0.8
    phi_i = modal.mode_shapes(x_i, n)
    colloc = modal.collocation_matrix(points, x_i, n, R)
    for _ in range(5):
        deta = RNG.normal(size=n)
        want, p_want = naive.impact_map(deta.copy(), n, x_i, "collocation", R, points)
        got = deta.copy()
        p = apply_impact(COLLOCATION, got, phi_i, math.fsum(phi_i**2), R, colloc, np.zeros(n),
                         float(phi_i @ deta))
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)
        assert p == pytest.approx(p_want, rel=1e-10, abs=1e-12)


@pytest.mark.parametrize("n, x_i", [(1, 0.5), (5, 0.5), (6, 0.37), (20, 0.83)])
def test_project_to_stop_against_naive(n, x_i):
    phi_i = modal.mode_shapes(x_i, n)
    unit_u = math.fsum(phi_i**2)
    omega = modal.frequencies(n)
    for _ in range(5):
        eta = RNG.normal(size=n) * 0.1
        eta += phi_i * (1.0 - phi_i @ eta) / unit_u * (1 + 1e-3 * RNG.normal())   # near it
        deta = RNG.normal(size=n)
        e_want, d_want, lost_want = naive.naive_project_to_stop(eta, deta, x_i)
        e, d = eta.copy(), deta.copy()
        lost = project_to_stop(e, d, phi_i, unit_u, omega)
        np.testing.assert_allclose(e, e_want, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(d, d_want, rtol=1e-12, atol=1e-14)
        assert phi_i @ e == pytest.approx(1.0, abs=1e-14)
        assert phi_i @ d == pytest.approx(0.0, abs=1e-13)
        assert lost == pytest.approx(lost_want, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("R", [0.1, 0.5, 0.8, 0.95])
def test_accumulation_point_is_where_the_bounces_end(R):
    d1 = 0.37e-3
    t1 = 2.0
    want = naive.naive_bounce_accumulation(t1, d1, R)
    assert accumulation_point(t1, t1, t1 - d1, R) == pytest.approx(want, rel=1e-14)
    # the held phase may only start later than the reported accumulation, never earlier
    assert accumulation_point(t1 + d1, t1, t1 - d1, R) >= t1 + d1


def test_accumulation_point_only_for_geometric_bounces():
    assert accumulation_point(5.0, 4.0, 3.99, 0.8) == 5.0      # last flight too long ago
    assert accumulation_point(4.0, 4.0, -math.inf, 0.8) == 4.0  # one impact only
    assert accumulation_point(4.0, 4.0, 3.99, 1.0) == 4.0      # elastic: no accumulation
    assert accumulation_point(4.0, 4.0, 3.99, 0.0) == 4.0      # plastic: already at rest


def test_holds_after_impact_against_the_bounce_it_would_make():
    unit_u, chatter_tol, pen_tol = 2.0, 1e-9, 1e-12
    energy = 10.0
    speed_scale = math.sqrt(2.0 * unit_u * energy)
    for _ in range(2000):
        R = RNG.choice([0.0, 0.3, 0.8, 1.0])
        v = 10.0 ** RNG.uniform(-14, 1)
        curvature = 10.0 ** RNG.uniform(-3, 4)
        height = naive.naive_bounce_height(v, curvature)
        if abs(math.log(height / pen_tol)) < 1e-9 or abs(math.log(v / (chatter_tol * speed_scale))) < 1e-9:
            continue                                  # on a threshold: either answer is right
        want = R == 0.0 or v <= chatter_tol * speed_scale or height <= pen_tol
        assert holds_after_impact(R, v, energy, curvature, unit_u, chatter_tol, pen_tol) == want
