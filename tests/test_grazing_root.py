"""Near-grazing impact times against an extended-precision root (tests/naive.py).

Near grazing the gap's slope g' is tiny, so the time error is the gap's rounding error over
|g'|: time_rtol cannot hold there.  The bound is 4 u (1 + sum |phi_j eta_j|) / |g'| (u the
unit roundoff), and the state handed to the impact map must have g <= 0 (never inside the
stop).
"""

import math
from decimal import Decimal

import numpy as np
import pytest

import vibroimpact as vi
from vibroimpact.kernels.decisions import GAP_NOISE
from vibroimpact.kernels.dense import Functional, evaluate, locate
from vibroimpact.kernels.events import refine_gap_root
from vibroimpact.kernels.flight import FlightBase, Modes, flight_model
from vibroimpact.kernels.steppers import RK4, Step
from vibroimpact.modal import frequencies, mode_shapes
from vibroimpact.scene import Beam, Initial, Obstacle, Scene, Solver

import naive

U = 2.0 ** -53
TIME_RTOL = 1e-15


def _gap(phi, eta):
    """g = phi . eta - 1 summed in the kernels' order."""
    s = 0.0
    for p, e in zip(phi, eta):
        s += p * e
    return s - 1.0


def _grazing_case(n_modes, depth, x_i=0.4):
    """A free beam released at rest whose gap peaks ``depth`` above the stop: (eta0, phi,
    omega, t_max), the stop reached first near t_max."""
    phi = mode_shapes(x_i, n_modes)
    omega = frequencies(n_modes)
    shape = np.array([-1.0, 0.01, -0.002])[:n_modes]
    t = np.linspace(0.0, 0.5, 200001)
    t_max = t[np.argmax(np.cos(np.outer(t, omega)) @ (phi * shape))]
    for _ in range(60):      # Newton on w' = 0 at the peak
        rate = -(omega * np.sin(omega * t_max)) @ (phi * shape)
        curvature = -(omega ** 2 * np.cos(omega * t_max)) @ (phi * shape)
        t_max -= rate / curvature
    h_max = np.cos(omega * t_max) @ (phi * shape)
    return shape * (1.0 + depth) / h_max, phi, omega, float(t_max)


def _reference(eta0, phi, omega, t_max, depth):
    """The exact first crossing (Decimal) and |g'| and S = sum |phi eta| there."""
    curvature = float(np.abs(omega ** 2 * phi * eta0).sum())
    lo = t_max - 4.0 * math.sqrt(2.0 * depth / curvature) - 1e-6
    root, rate = naive.naive_free_root(eta0, np.zeros_like(eta0), omega, phi, lo, t_max)
    eta = eta0 * np.cos(omega * float(root))
    return root, abs(rate), float(np.abs(phi * eta).sum()), lo


def _scene(eta0, x_i, t_end):
    return Scene(beam=Beam(modes=len(eta0)), obstacle=Obstacle(x=x_i),
                 initial=Initial(modal_displacement=tuple(float(v) for v in eta0)),
                 solver=Solver(t_end=t_end, time_rtol=TIME_RTOL))


def _time_error(t, root):
    return abs(float(Decimal(float(t)) - root))


def test_the_reported_case_is_within_the_rounding_bound():
    """1 mode, 1e-11 deep: the engine was 1.6e-10 late (g = +7e-15 at its time)."""
    eta0 = np.array([-0.7071067811936186])
    phi, omega = mode_shapes(0.5, 1), frequencies(1)
    root, rate, s, _ = _reference(eta0, phi, omega, 1.0 / math.pi, 1e-11)
    ds = vi.simulate(Scene(beam=Beam(modes=1), initial=Initial(modal_displacement=tuple(eta0)),
                           solver=Solver(t_end=0.5)))
    assert ds.impact_time.size == 1
    bound = 4.0 * U * (1.0 + s) / rate
    assert bound == pytest.approx(2.0e-11, rel=0.01)
    assert _time_error(ds.impact_time.values[0], root) <= bound


DEPTHS = [1e-14, 1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-3]


@pytest.mark.parametrize("n_modes", [1, 2, 3])
@pytest.mark.parametrize("depth", DEPTHS)
def test_impact_time_within_the_rounding_bound(n_modes, depth):
    """simulate: |t - t*| <= 4 u (1 + S) / |g'| (or time_rtol, where that is larger)."""
    eta0, phi, omega, t_max = _grazing_case(n_modes, depth)
    root, rate, s, _ = _reference(eta0, phi, omega, t_max, depth)
    ds = vi.simulate(_scene(eta0, 0.4, t_max))
    assert ds.impact_time.size == 1, ds.attrs["status"]
    t = ds.impact_time.values[0]
    bound = max(4.0 * U * (1.0 + s) / rate, TIME_RTOL * (abs(t) + 1.0 / omega.max()))
    assert _time_error(t, root) <= bound, (_time_error(t, root), bound)


@pytest.mark.parametrize("n_modes", [1, 2, 3])
@pytest.mark.parametrize("depth", DEPTHS)
def test_root_state_is_outside_the_stop(n_modes, depth):
    """refine_gap_root: the state it returns has g <= 0 and its time meets the bound."""
    eta0, phi, omega, t_max = _grazing_case(n_modes, depth)
    root, rate, s, lo = _reference(eta0, phi, omega, t_max, depth)
    zeros = np.zeros_like(omega)
    flight = flight_model(Modes(omega, zeros, omega.copy(), zeros, 0.0, False))
    base = FlightBase(0.0, complex(1.0, 0.0), eta0, zeros)
    eta, deta = np.empty_like(omega), np.empty_like(omega)
    g_lo = _gap(phi, eta0 * np.cos(omega * lo))
    g_hi = _gap(phi, eta0 * np.cos(omega * t_max))
    assert g_lo < 0.0 < g_hi
    t, ok, its = refine_gap_root(lo, t_max, g_lo, g_hi, np.nan, base, flight, phi, TIME_RTOL,
                                 flight.time_scale, eta, deta)
    assert ok and its < 60
    assert _gap(phi, eta) <= 0.0
    bound = max(4.0 * U * (1.0 + s) / rate, TIME_RTOL * (abs(t) + flight.time_scale))
    assert _time_error(t, root) <= bound, (_time_error(t, root), bound)


def _hermite_root(p, h, lo, hi, digits=40):
    """Root in [lo, hi] of the cubic Hermite gap sum_m w_m(theta) p_m - 1 (RK4's interpolant,
    the float64 values taken exactly), by bisection in Decimal; returns (root, |f'| there)."""
    from decimal import localcontext

    with localcontext() as ctx:
        ctx.prec = digits + 10
        p0, p1, p2, p3 = (Decimal(float(v)) for v in p)
        hd = Decimal(float(h))

        def f(x):
            x2, x3 = x * x, x * x * x
            return ((2 * x3 - 3 * x2 + 1) * p0 + hd * (x3 - 2 * x2 + x) * p1
                    + (-2 * x3 + 3 * x2) * p2 + hd * (x3 - x2) * p3 - 1)

        a, b = Decimal(float(lo)), Decimal(float(hi))
        assert f(a) < 0 < f(b)
        while b - a > Decimal(10) ** -digits:
            m = (a + b) / 2
            a, b = (m, b) if f(m) < 0 else (a, m)
        slope = (f(a + Decimal(10) ** -20) - f(a)) * Decimal(10) ** 20
        return a, abs(float(slope))


@pytest.mark.parametrize("depth", DEPTHS)
def test_interpolant_root_within_the_rounding_bound(depth):
    """dense.locate on an RK4 interpolant peaking ``depth`` above the stop at theta = 1/2:
    the root of the interpolant itself to 4 u (1 + S) / |f'|, and f <= 0 where it ends."""
    c, h = 1e-2, 1e-2                      # f = depth - c (theta - 1/2)^2 near the peak
    edge = 1.0 + depth - c / 4.0
    proj = np.array([edge, c / h, edge, -c / h])
    step = Step(RK4, 0.0, h, h, 0.0)
    fn = Functional(proj, 0.0, -1.0, 0.0)
    w, dw = np.empty(8), np.empty(8)
    f_lo, _ = evaluate(0.0, step, fn, w, dw)
    f_hi, _ = evaluate(0.5, step, fn, w, dw)
    noise = GAP_NOISE * 2.0                # S = |w(x_i)| = 1 at the stop
    xtol = 1e-15 / h
    theta, its, ok = locate(0.0, 0.5, f_lo, f_hi, step, fn, noise, xtol, w, dw)
    assert ok and its < 60
    assert evaluate(theta, step, fn, w, dw)[0] <= 0.0
    root, slope = _hermite_root(proj, h, 0.0, 0.5)
    bound = max(4.0 * U * 2.0 / slope, xtol)
    assert _time_error(theta, root) <= bound, (_time_error(theta, root), bound)
