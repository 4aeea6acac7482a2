"""The penalty law with the exact method as K grows: convergence to the impulse law with R = 1
(the paper's Figs. 9-11 claim), the contact itself, energy, and the cost of a contact.

    PYTHONPATH=src python benchmarks/penalty_limit.py [--repeats 7] [--kernel-repeats 101]
        [--out benchmarks/results/penalty_limit.json]

Scene: the paper's free vibration (Eq. 29: w(x, 0) = -1.01 sin(pi x), 4 modes, x_i = 0.5)
over t = 2 (3 impacts), and the forced case of Table 3 (F = 72 at x_f = 0.5, omega = pi^2)
over t = 1.  For each K: the largest difference of the first impact times from the impulse
law's, the contact duration against pi / sqrt(K U), the energy change across contacts, the
energy residual, and the warm run time (prepare + run, median of repeats) against impulse.
Last, the kernel alone (``engine.run`` on a prepared model, no ``prepare``) for the Fig. 13
case (Table 3 forcing from rest, K = 1e12, t = 2) at 4 and 9 modes, penalty and impulse
interleaved, median of --kernel-repeats (101) repeats, with each law's counters (steps, root
and deepest-point iterations) per contact.
"""

import argparse
import json
import math
import os
import platform
import time

import numpy as np

from vibroimpact import simulate
from vibroimpact.engine import prepare, run
from vibroimpact.scene import scene_from_dict

KS = [1e2, 1e4, 1e6, 1e8, 1e10, 1e12, 1e14, 1e15]
FREE = {"beam": {"modes": 4}, "initial": {"displacement": [-1.01]}, "solver": {"t_end": 2.0}}
FORCED = {"beam": {"modes": 4}, "forcing": {"amplitude": 72.0, "x": 0.5, "omega": math.pi**2},
          "solver": {"t_end": 1.0}}


def scene(base, law, k=None):
    obstacle = {"law": law} if k is None else {"law": law, "stiffness": k}
    return scene_from_dict({**base, "obstacle": obstacle})


def warm_time(s, repeats):
    prepare(s)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run(prepare(s), s, s.solver.t_end, energy_audit=False)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--kernel-repeats", type=int, default=101)
    ap.add_argument("--out", default="benchmarks/results/penalty_limit.json")
    args = ap.parse_args()
    rows = []
    for name, base in (("free", FREE), ("forced", FORCED)):
        ref = simulate(scene(base, "impulse"))
        t_ref = warm_time(scene(base, "impulse"), args.repeats)
        u = ref.unit_velocity
        for k in KS:
            s = scene(base, "penalty", k)
            ds = simulate(s)
            m = min(ds.impact_time.size, ref.impact_time.size, 3)
            dt = float(np.max(np.abs(ds.impact_time.values[:m] - ref.impact_time.values[:m])))
            de = float(np.max(np.abs(ds.energy_after - ds.energy_before)) / ds.energy_initial
                       ) if ds.energy_initial > 0 else float("nan")
            rows.append(dict(
                case=name, K=k, contacts=int(ds.impact_time.size), status=ds.status,
                impact_time_diff=dt,
                duration_ratio=float(ds.contact_duration[0]) * math.sqrt(k * u) / math.pi,
                max_penetration=float(ds.max_penetration[0]),
                energy_change=de, energy_residual=float(ds.energy_residual),
                steps=int(ds.steps), time_ratio=warm_time(s, args.repeats) / t_ref))
    print(f"{'case':7s} {'K':>8s} {'contacts':>8s} {'|dt| vs impulse':>16s} {'T*sqrt(KU)/pi':>14s} "
          f"{'dE/E contact':>12s} {'residual':>9s} {'steps':>6s} {'time/impulse':>12s}")
    for r in rows:
        print(f"{r['case']:7s} {r['K']:8.0e} {r['contacts']:8d} {r['impact_time_diff']:16.3e} "
              f"{r['duration_ratio']:14.6f} {r['energy_change']:12.1e} {r['energy_residual']:9.1e} "
              f"{r['steps']:6d} {r['time_ratio']:12.2f}")
    for case in ("free", "forced"):
        sel = [r for r in rows if r["case"] == case and r["K"] >= 1e6]
        slope = np.polyfit(np.log10([r["K"] for r in sel]),
                           np.log10([max(r["impact_time_diff"], 1e-17) for r in sel]), 1)[0]
        print(f"{case}: impact-time difference ~ K^{slope:.3f} (K >= 1e6)")
    kernel = []
    for modes in (4, 9):
        base = {"beam": {"modes": modes}, "solver": {"t_end": 2.0},
                "forcing": {"amplitude": 72.0, "x": 0.5, "omega": math.pi**2}}
        cases = {law: scene(base, law, 1e12 if law == "penalty" else None)
                 for law in ("impulse", "penalty")}
        models = {law: prepare(s) for law, s in cases.items()}
        times = {law: [] for law in cases}
        counts = {}
        for law, s in cases.items():
            r = run(models[law], s, 2.0, energy_audit=False)
            counts[law] = dict(impacts=int(r.impacts_total), steps=int(r.steps),
                               root_iterations=int(r.root_iterations),
                               graze_iterations=int(r.graze_iterations))
        for _ in range(args.kernel_repeats):
            for law, s in cases.items():
                t0 = time.perf_counter()
                run(models[law], s, 2.0, energy_audit=False)
                times[law].append(time.perf_counter() - t0)
        med = {law: float(np.median(v)) for law, v in times.items()}
        kernel.append(dict(modes=modes, impulse_ms=1e3 * med["impulse"],
                           penalty_ms=1e3 * med["penalty"],
                           ratio=med["penalty"] / med["impulse"], counters=counts,
                           repeats=args.kernel_repeats))
        print(f"kernel only, Fig. 13 case, N = {modes}: impulse {1e3 * med['impulse']:.3f} ms, "
              f"penalty {1e3 * med['penalty']:.3f} ms, ratio {med['penalty'] / med['impulse']:.2f}"
              f" (median of {args.kernel_repeats})")
        for law, c in counts.items():
            print(f"  {law:8s} {c['impacts']} impacts: {c['steps']} steps, "
                  f"{c['root_iterations']} root and {c['graze_iterations']} deepest-point "
                  f"iterations")
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump({"machine": platform.platform(), "date": time.strftime("%Y-%m-%d"),
                   "rows": rows, "kernel_only": kernel}, f, indent=1)


if __name__ == "__main__":
    main()
