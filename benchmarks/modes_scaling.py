"""Cost of the exact method per forcing period against the number of modes, and of the
sticking case (issue 5), warm, median of repeats.

    PYTHONPATH=src python benchmarks/modes_scaling.py [--repeats 5] [--out benchmarks/results/modes_scaling.json]

Scenes: the paper's forcing (F = 72 at x_f = 0.5, omega = 1.63 pi^2, R = 0.8, from rest)
with N = 4, 16, 64, 200 modes over 50 forcing periods; and the slow strong push (F = 200,
omega = 1, R = 0.8, 4 modes) over one forcing period, which chatters into a long sticking
phase.  Times are of ``prepare`` (once per scene: modal arrays, held-beam eigenproblem) and
of ``run`` (the kernel) separately, energy audit off and on.
"""

import argparse
import json
import math
import os
import platform
import time

import numpy as np

from vibroimpact.scene import scene_from_dict
from vibroimpact.engine import prepare, run

W1 = math.pi**2


def forced(n, periods):
    omega = 1.63 * W1
    return scene_from_dict({"beam": {"modes": n}, "obstacle": {"x": 0.5, "restitution": 0.8},
                            "forcing": {"amplitude": 72.0, "x": 0.5, "omega": omega},
                            "solver": {"t_end": periods * 2 * math.pi / omega}}), periods


def push():
    return scene_from_dict({"beam": {"modes": 4}, "obstacle": {"x": 0.5, "restitution": 0.8},
                            "forcing": {"amplitude": 200.0, "x": 0.5, "omega": 1.0},
                            "solver": {"t_end": 2 * math.pi}}), 1


def median_time(fn, repeats):
    fn()
    samples = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t)
    return float(np.median(samples))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--periods", type=float, default=50.0)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results",
                                                  "modes_scaling.json"))
    opts = ap.parse_args(argv)
    cases = [(f"forced N={n}", *forced(n, opts.periods)) for n in (4, 16, 64, 200)]
    cases.append(("slow push, sticking (4 modes)", *push()))
    rows = []
    print(f"{'case':32s} {'active':>6s} {'prepare ms':>11s} {'us/period':>10s} {'audit on':>10s} "
          f"{'impacts':>8s} {'us/impact':>9s} {'sticks':>6s} {'steps/period':>12s}")
    for name, scene, periods in cases:
        t_prep = median_time(lambda: prepare(scene), max(1, opts.repeats // 2))
        model = prepare(scene)
        t_end = scene.solver.t_end
        res = run(model, scene, t_end, energy_audit=False)
        t_off = median_time(lambda: run(model, scene, t_end, energy_audit=False), opts.repeats)
        t_on = median_time(lambda: run(model, scene, t_end, energy_audit=True), opts.repeats)
        row = dict(case=name, modes=scene.beam.modes, active=int(model.active.size),
                   periods=periods, prepare_s=t_prep, run_s=t_off, run_audit_s=t_on,
                   us_per_period=t_off / periods * 1e6, us_per_period_audit=t_on / periods * 1e6,
                   impacts=res.impacts_total, sticks=int(res.sticks.shape[0]),
                   steps_per_period=res.steps / periods, status=res.status_name)
        rows.append(row)
        row["us_per_impact"] = t_off / max(1, res.impacts_total) * 1e6
        print(f"{name:32s} {row['active']:6d} {t_prep * 1e3:11.2f} {row['us_per_period']:10.1f} "
              f"{row['us_per_period_audit']:10.1f} {row['impacts']:8d} {row['us_per_impact']:9.1f} "
              f"{row['sticks']:6d} {row['steps_per_period']:12.1f}")
    forced_rows = [r for r in rows if r["case"].startswith("forced")]
    n = np.array([r["modes"] for r in forced_rows], float)
    c = np.array([r["us_per_period"] for r in forced_rows])
    slope = float(np.polyfit(np.log(n), np.log(c), 1)[0])
    ci = np.array([r["us_per_impact"] for r in forced_rows])
    slope_impact = float(np.polyfit(np.log(n), np.log(ci), 1)[0])
    print(f"cost per period ~ N^{slope:.2f}, per impact ~ N^{slope_impact:.2f} (fit over N = 4..200: "
          "impacts per period grow with N -- more modes resolve more contacts -- so per impact "
          "is the engine's own scaling)")
    os.makedirs(os.path.dirname(opts.out), exist_ok=True)
    with open(opts.out, "w") as fh:
        json.dump({"rows": rows, "slope_log_cost_log_modes": slope,
                   "slope_log_cost_per_impact_log_modes": slope_impact,
                   "machine": platform.platform(), "cpus": os.cpu_count(),
                   "date": time.strftime("%Y-%m-%d")}, fh, indent=1)
    print(f"saved {opts.out}")


if __name__ == "__main__":
    main()
