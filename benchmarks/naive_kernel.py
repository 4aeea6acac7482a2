"""The kernel to beat (issue 12, item 4): a naive exact kernel against ``engine.run``.

    PYTHONPATH=src python benchmarks/naive_kernel.py [--periods 519] [--repeats 21]

Case: examples/bench_forced.toml (F = 72 at x_f = 0.5, Omega = 1.63 pi^2, R = 0.8, 4 modes of
which the odd two move, undamped, from rest), 200 time units.  The naive kernel is what a
careful user would write with the closed form in hand: each moving mode's flight
eta_j = A cos omega_j s + B sin omega_j s + P_j sin(Omega t), P_j = b_j/(omega_j^2 - Omega^2)
(non-resonant only), a fixed scan at a sixteenth of the fastest moving mode's period with a
sign test of the gap at the scan points, Newton (bisection-safeguarded) on the bracket, and the
impulse map.  On this clean periodic case it misses no impact (the table says whether the
impact sequences agree).  Both are compiled first; each timing is the median of ``--repeats``
interleaved runs, the energy audit of the engine off (the naive kernel has none), and the
per-impact cost is wall time over impacts.  Results go to benchmarks/results/naive_kernel.json.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np
from numba import njit

import vibroimpact as vi
from vibroimpact.engine import prepare, run

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "src" / "vibroimpact" / "examples" / "bench_forced.toml"


@njit(cache=True)
def _state(s, t, a, b, p, omega, big_omega, eta, deta):
    """Modal state at t = t0 + s from the flight constants (A, B) fixed at t0."""
    for j in range(omega.shape[0]):
        c = math.cos(omega[j] * s)
        n = math.sin(omega[j] * s)
        eta[j] = a[j] * c + b[j] * n + p[j] * math.sin(big_omega * t)
        deta[j] = omega[j] * (b[j] * c - a[j] * n) + p[j] * big_omega * math.cos(big_omega * t)


@njit(cache=True)
def _constants(t0, eta, deta, p, omega, big_omega, a, b):
    """(A, B) of the flight that starts from (eta, deta) at t0."""
    for j in range(omega.shape[0]):
        a[j] = eta[j] - p[j] * math.sin(big_omega * t0)
        b[j] = (deta[j] - p[j] * big_omega * math.cos(big_omega * t0)) / omega[j]


@njit(cache=True)
def naive_run(omega, modal_force, phi, big_omega, restitution, t_end, out):
    """Impacts of the forced beam from rest up to t_end into ``out``; returns how many."""
    n = omega.shape[0]
    p = modal_force / (omega * omega - big_omega * big_omega)
    u = np.sum(phi * phi)
    dt = 2.0 * math.pi / omega.max() / 16.0
    eta = np.zeros(n)
    deta = np.zeros(n)
    a = np.empty(n)
    b = np.empty(n)
    t0 = 0.0
    _constants(t0, eta, deta, p, omega, big_omega, a, b)
    t = 0.0
    g = -1.0
    count = 0
    while t < t_end and count < out.shape[0]:
        t_next = min(t + dt, t_end)
        _state(t_next - t0, t_next, a, b, p, omega, big_omega, eta, deta)
        g_next = np.dot(phi, eta) - 1.0
        if g_next <= 0.0:
            t, g = t_next, g_next
            continue
        lo, hi, x = t, t_next, t_next
        for _ in range(60):                       # Newton on [lo, hi], bisection if it leaves
            _state(x - t0, x, a, b, p, omega, big_omega, eta, deta)
            gx = np.dot(phi, eta) - 1.0
            if gx > 0.0:
                hi = x
            else:
                lo = x
            x_new = x - gx / np.dot(phi, deta)
            if not lo < x_new < hi:
                x_new = 0.5 * (lo + hi)
            converged = abs(x_new - x) <= 1e-14 * (1.0 + abs(x))
            x = x_new
            if converged:
                break
        _state(x - t0, x, a, b, p, omega, big_omega, eta, deta)
        v = np.dot(phi, deta)
        deta -= (1.0 + restitution) * v / u * phi
        out[count] = x
        count += 1
        t0 = x
        t = x
        _constants(t0, eta, deta, p, omega, big_omega, a, b)
    return count


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-end", type=float, default=200.0)
    parser.add_argument("--repeats", type=int, default=21)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/naive_kernel.json")
    args = parser.parse_args(argv)
    scene = vi.load_scene(str(SCENE))
    model = prepare(scene)
    moving = model.active
    omega = model.omega
    force = model.modal_force
    phi = model.phi_impact
    big_omega = float(scene.forcing.omega)
    out = np.empty(100_000)
    cases = {
        "naive kernel (scan + Newton)":
            lambda: naive_run(omega, force, phi, big_omega, scene.obstacle.restitution, args.t_end, out),
        "engine.run (exact, audit off)":
            lambda: run(model, scene, args.t_end, energy_audit=False).impacts_total,
    }
    counts = {name: fn() for name, fn in cases.items()}         # compile, count
    naive_times = out[:counts["naive kernel (scan + Newton)"]].copy()
    engine_times = run(model, scene, args.t_end, energy_audit=False).impacts[:, 0]
    samples = {name: [] for name in cases}
    for _ in range(args.repeats):
        for name, fn in cases.items():
            t0 = time.perf_counter()
            fn()
            samples[name].append(time.perf_counter() - t0)
    same = naive_times.shape == engine_times.shape
    worst = float(np.max(np.abs(naive_times - engine_times))) if same else math.inf
    print(f"case: {SCENE.name}, {moving.size} moving of {model.n_modes} modes, t_end = {args.t_end:g} "
          f"({args.t_end * big_omega / (2 * math.pi):.0f} forcing periods); median of {args.repeats}")
    print(f"{'kernel':32} {'ms':>8} {'impacts':>8} {'us/impact':>10}")
    table = {}
    for name, s in samples.items():
        med = statistics.median(s)
        table[name] = {"ms": med * 1e3, "impacts": int(counts[name]),
                       "us_per_impact": med / counts[name] * 1e6}
        print(f"{name:32} {med * 1e3:8.3f} {counts[name]:8d} {med / counts[name] * 1e6:10.3f}")
    print(f"impact sequences {'agree' if same else 'differ in length'}; largest |dt| {worst:.2e}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"machine": platform.platform(), "cpus": os.cpu_count(),
                                    "t_end": args.t_end, "repeats": args.repeats, "table": table,
                                    "largest_impact_time_difference": worst}, indent=2))


if __name__ == "__main__":
    main()
