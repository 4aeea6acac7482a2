"""The kernel to beat (issue 12, item 4): a naive exact kernel against ``engine.run``.

    PYTHONPATH=src python benchmarks/naive_kernel.py [--t-end 200] [--repeats 21]
        [--tree OLD/src ... --rounds 5]

Case: examples/bench_forced.toml (F = 72 at x_f = 0.5, Omega = 1.63 pi^2, R = 0.8, 4 modes of
which the odd two move, undamped, from rest), 200 time units.  The naive kernel is what a
careful user would write with the closed form in hand: each moving mode's flight
eta_j = A cos omega_j s + B sin omega_j s + P_j sin(Omega t), P_j = b_j/(omega_j^2 - Omega^2)
(non-resonant only), a fixed scan at a sixteenth of the fastest moving mode's period with a
sign test of the gap at the scan points, Newton (bisection-safeguarded) on the bracket, and the
impulse map.  On this clean periodic case it misses no impact (the table says whether the
impact sequences agree).  Both are compiled first; each timing is the median of ``--repeats``
interleaved runs, the energy audit of the engine off (the naive kernel has none), and the
per-impact cost is wall time over impacts.  With ``--tree`` each of ``--rounds`` rounds runs
the measurement once per tree (this one first), each in its own process, in turn; the table
gives each tree's medians over the rounds (the host's slow phases hit all trees alike).
Results go to benchmarks/results/naive_kernel.json.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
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


def measure(t_end: float, repeats: int) -> dict:
    """Both kernels on the case, interleaved: {name: {ms, impacts, us_per_impact}} and the
    largest impact-time difference."""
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
            lambda: naive_run(omega, force, phi, big_omega, scene.obstacle.restitution, t_end, out),
        "engine.run (exact, audit off)":
            lambda: run(model, scene, t_end, energy_audit=False).impacts_total,
    }
    counts = {name: fn() for name, fn in cases.items()}         # compile, count
    naive_times = out[:counts["naive kernel (scan + Newton)"]].copy()
    engine_times = run(model, scene, t_end, energy_audit=False).impacts[:, 0]
    samples = {name: [] for name in cases}
    for _ in range(repeats):
        for name, fn in cases.items():
            t0 = time.perf_counter()
            fn()
            samples[name].append(time.perf_counter() - t0)
    same = naive_times.shape == engine_times.shape
    table = {}
    for name, s in samples.items():
        med = statistics.median(s)
        table[name] = {"ms": med * 1e3, "impacts": int(counts[name]),
                       "us_per_impact": med / counts[name] * 1e6}
    return {"table": table, "moving": int(moving.size), "modes": int(model.n_modes),
            "periods": t_end * big_omega / (2 * math.pi),
            "largest_impact_time_difference":
                float(np.max(np.abs(naive_times - engine_times))) if same else math.inf}


def _in_process(src: Path, t_end: float, repeats: int) -> dict:
    """``measure`` in a fresh process that imports the package from ``src``."""
    env = {**os.environ, "PYTHONPATH": str(src)}
    out = subprocess.run([sys.executable, __file__, "--t-end", str(t_end), "--repeats",
                          str(repeats), "--json"], env=env, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _print(label: str, result: dict) -> None:
    print(f"{label}")
    print(f"  {'kernel':32} {'ms':>8} {'impacts':>8} {'us/impact':>10}")
    for name, row in result["table"].items():
        print(f"  {name:32} {row['ms']:8.3f} {row['impacts']:8d} {row['us_per_impact']:10.3f}")
    print(f"  largest |dt| between the kernels' impact times: "
          f"{result['largest_impact_time_difference']:.2e}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-end", type=float, default=200.0)
    parser.add_argument("--repeats", type=int, default=21)
    parser.add_argument("--tree", action="append", default=[], type=Path,
                        help="another source folder to measure in the same run (repeatable)")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/naive_kernel.json")
    args = parser.parse_args(argv)
    if args.json:
        print(json.dumps(measure(args.t_end, args.repeats)))
        return
    if not args.tree:
        results = {"this tree": measure(args.t_end, args.repeats)}
    else:
        trees = [ROOT / "src"] + args.tree
        rounds = {str(tree): [] for tree in trees}
        for _ in range(args.rounds):
            for tree in trees:
                rounds[str(tree)].append(_in_process(tree, args.t_end, args.repeats))
        results = {}
        for tree, runs in rounds.items():
            first = runs[0]
            table = {name: {key: statistics.median(r["table"][name][key] for r in runs)
                            for key in row} for name, row in first["table"].items()}
            results[tree] = {**first, "table": table,
                             "rounds": [{name: row["us_per_impact"]
                                         for name, row in r["table"].items()} for r in runs]}
    first = next(iter(results.values()))
    print(f"case: {SCENE.name}, {first['moving']} moving of {first['modes']} modes, t_end = "
          f"{args.t_end:g} ({first['periods']:.0f} forcing periods); median of {args.repeats}"
          + (f", then over {args.rounds} rounds" if args.tree else ""))
    for label, result in results.items():
        _print(label, result)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"machine": platform.platform(), "cpus": os.cpu_count(),
                                    "t_end": args.t_end, "repeats": args.repeats,
                                    "rounds": args.rounds if args.tree else 1,
                                    "results": results}, indent=2))


if __name__ == "__main__":
    main()
