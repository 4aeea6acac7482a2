"""The energy audit's cost on the default ``simulate`` path (issue 12, item 1).

Case: F = 72 at x_f = 0.5, Omega = 1.63 pi^2, R = 0.8, 4 modes, from rest, t_end = 200.
Prints the median of interleaved repeats of ``simulate`` with the audit on and off, and of
the closed-form and the Gauss-Legendre audits through ``engine.closed_form.run_closed_form``
(the kernel alone); writes benchmarks/results/audit_cost.json.

    PYTHONPATH=src python benchmarks/audit_cost.py [--repeats 15]
"""

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

import vibroimpact as vi
from vibroimpact.engine import prepare
from vibroimpact.engine.closed_form import run_closed_form
from vibroimpact.scene import scene_from_dict, with_value

T_END = 200.0
OMEGA = 1.63 * math.pi**2


def case(audit):
    return scene_from_dict({
        "beam": {"modes": 4}, "obstacle": {"x": 0.5, "law": "impulse", "restitution": 0.8},
        "forcing": {"amplitude": 72.0, "x": 0.5, "omega": OMEGA},
        "solver": {"method": "exact", "t_end": T_END, "energy_audit": audit}})


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    on, off = case(True), case(False)
    model = prepare(on)
    runs = {
        "simulate, audit on": lambda: vi.simulate(on),
        "simulate, audit off": lambda: vi.simulate(off),
        "kernel, closed-form audit": lambda: run_closed_form(model, on, T_END),
        "kernel, Gauss-Legendre audit": lambda: run_closed_form(model, on, T_END,
                                                                audit_quadrature=True),
        "kernel, audit off": lambda: run_closed_form(model, on, T_END, energy_audit=False),
    }
    for fn in runs.values():        # compile and warm
        fn()
    times = {name: [] for name in runs}
    for _ in range(args.repeats):   # interleaved
        for name, fn in runs.items():
            times[name].append(timed(fn)[0])
    ds = vi.simulate(on)
    periods = T_END * OMEGA / (2 * math.pi)
    median = {name: float(np.median(t)) for name, t in times.items()}
    print(f"case: {periods:.0f} forcing periods, {int(ds.attrs['impacts_total'])} impacts, "
          f"energy_residual {ds.attrs['energy_residual']:.2e}; median of {args.repeats} "
          "interleaved repeats")
    print(f"{'run':32s} {'ms':>8s} {'us/period':>10s}")
    for name, t in median.items():
        print(f"{name:32s} {1e3 * t:8.3f} {1e6 * t / periods:10.2f}")
    ratios = {
        "simulate audit on / off": median["simulate, audit on"] / median["simulate, audit off"],
        "kernel closed-form / off": (median["kernel, closed-form audit"]
                                     / median["kernel, audit off"]),
        "kernel Gauss-Legendre / off": (median["kernel, Gauss-Legendre audit"]
                                        / median["kernel, audit off"]),
    }
    for name, r in ratios.items():
        print(f"{name:32s} {r:8.3f}x")
    out = Path(__file__).resolve().parent / "results" / "audit_cost.json"
    out.write_text(json.dumps({"case": {"t_end": T_END, "omega": OMEGA, "periods": periods,
                                        "impacts": int(ds.attrs["impacts_total"]),
                                        "energy_residual": float(ds.attrs["energy_residual"])},
                               "repeats": args.repeats, "median_s": median,
                               "ratios": ratios}, indent=2) + "\n")
    print(f"written {out}")


if __name__ == "__main__":
    main()
