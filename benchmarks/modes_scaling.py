"""Cost of the exact method per impact against the number of modes, over two fixed horizons,
and of the sticking case (issues 5 and 12, item 5), warm, median of repeats.

    PYTHONPATH=src python benchmarks/modes_scaling.py [--repeats 5] [--baseline OTHER/src]
        [--out benchmarks/results/modes_scaling.json]

Scenes: the paper's forcing (F = 72 at x_f = 0.5, omega = 1.63 pi^2, R = 0.8, from rest)
with N = 4, 16, 64, 200 modes over 50 forcing periods and over 6; and the slow strong push
(F = 200, omega = 1, R = 0.8, 4 modes) over one forcing period, which chatters into a long
sticking phase.  ``prepare`` (once per scene: modal arrays, held-beam eigenproblem; its first
call in the process, then cached) and ``run`` (the kernel, energy audit off) are timed
separately; the kernel's time is CPU time of the process (``time.process_time``: on a shared
machine wall time also counts the other processes) with the wall time beside it.  The cost
per impact is fitted as c N^p between N = 16 and 200, per horizon.

``--baseline OTHER/src`` runs every case also on another source tree (e.g. a worktree of the
commit before), alternating the two case by case in separate processes, so the ratio is of
one run.
"""

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time

import numpy as np

W1 = math.pi**2
MODES = (4, 16, 64, 200)
HORIZONS = (50.0, 6.0)
FIT_MODES = (16, 64, 200)


def forced(n, periods):
    from vibroimpact.scene import scene_from_dict
    omega = 1.63 * W1
    return scene_from_dict({"beam": {"modes": n}, "obstacle": {"x": 0.5, "restitution": 0.8},
                            "forcing": {"amplitude": 72.0, "x": 0.5, "omega": omega},
                            "solver": {"t_end": periods * 2 * math.pi / omega}})


def push():
    from vibroimpact.scene import scene_from_dict
    return scene_from_dict({"beam": {"modes": 4}, "obstacle": {"x": 0.5, "restitution": 0.8},
                            "forcing": {"amplitude": 200.0, "x": 0.5, "omega": 1.0},
                            "solver": {"t_end": 2 * math.pi}})


CASES = {**{f"forced N={n}, {p:g} periods": (lambda n=n, p=p: forced(n, p), n, p)
            for p in HORIZONS for n in MODES},
         "slow push, sticking (4 modes)": (push, 4, 1.0)}


def median_times(fn, repeats):
    """(median CPU seconds, median wall seconds) of ``fn()`` after one warm-up call."""
    fn()
    cpu, wall = [], []
    for _ in range(repeats):
        c, w = time.process_time(), time.perf_counter()
        fn()
        cpu.append(time.process_time() - c)
        wall.append(time.perf_counter() - w)
    return float(np.median(cpu)), float(np.median(wall))


def measure(name, repeats):
    """One case in this process: its timings, counts and its first impact times."""
    from vibroimpact.engine import prepare, run
    build, modes, periods = CASES[name]
    scene = build()
    t = time.perf_counter()
    model = prepare(scene)
    t_prep = time.perf_counter() - t
    t_end = scene.solver.t_end
    res = run(model, scene, t_end, energy_audit=False)
    reps = repeats if modes < 200 else max(1, (repeats + 1) // 2)
    cpu, wall = median_times(lambda: run(model, scene, t_end, energy_audit=False), reps)
    impacts = max(1, res.impacts_total)
    return dict(case=name, modes=modes, active=int(model.active.size), periods=periods,
                prepare_s=t_prep, run_cpu_s=cpu, run_wall_s=wall,
                us_per_period=cpu / periods * 1e6, us_per_impact=cpu / impacts * 1e6,
                impacts=res.impacts_total, sticks=int(res.sticks.shape[0]), steps=res.steps,
                root_iterations=res.root_iterations, steps_per_impact=res.steps / impacts,
                status=res.status_name, first_impacts=res.impacts[:50, 0].tolist())


def in_tree(src, name, repeats):
    """``measure`` in a fresh process on the source tree ``src``."""
    env = dict(os.environ, PYTHONPATH=os.path.abspath(src))
    out = subprocess.run([sys.executable, __file__, "--worker", name, "--repeats", str(repeats)],
                         env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def exponent(rows, periods):
    """p of the least-squares fit c N^p of the cost per impact over FIT_MODES."""
    sel = [r for r in rows if r["periods"] == periods and r["modes"] in FIT_MODES]
    n = np.log([r["modes"] for r in sel])
    c = np.log([r["us_per_impact"] for r in sel])
    return float(np.polyfit(n, c, 1)[0])


def two_point(rows, periods):
    """p of the cost per impact from N = 16 to N = 200."""
    by_n = {r["modes"]: r["us_per_impact"] for r in rows if r["periods"] == periods}
    return math.log(by_n[200] / by_n[16]) / math.log(200 / 16)


def print_table(label, rows):
    print(f"\n{label}")
    print(f"{'case':32s} {'active':>6s} {'prepare ms':>10s} {'us/period':>10s} {'impacts':>8s} "
          f"{'us/impact':>9s} {'steps/imp':>9s} {'sticks':>6s} {'wall/cpu':>8s}")
    for r in rows:
        print(f"{r['case']:32s} {r['active']:6d} {r['prepare_s'] * 1e3:10.2f} "
              f"{r['us_per_period']:10.1f} {r['impacts']:8d} {r['us_per_impact']:9.2f} "
              f"{r['steps_per_impact']:9.1f} {r['sticks']:6d} "
              f"{r['run_wall_s'] / max(r['run_cpu_s'], 1e-9):8.2f}")
    fits = {}
    for p in HORIZONS:
        fits[f"{p:g} periods"] = dict(fit_16_64_200=exponent(rows, p), two_point_16_200=two_point(rows, p))
        print(f"{p:g} periods: cost per impact ~ N^{fits[f'{p:g} periods']['fit_16_64_200']:.2f} "
              f"(fit over N = 16, 64, 200), N^{fits[f'{p:g} periods']['two_point_16_200']:.2f} "
              "(N = 16 to 200)")
    return fits


def agreement(new, old):
    """Impact counts and the first impact times of two runs of the same cases."""
    lines = []
    for a, b in zip(new, old):
        k = min(len(a["first_impacts"]), len(b["first_impacts"]))
        d = float(np.max(np.abs(np.subtract(a["first_impacts"][:k], b["first_impacts"][:k])))) if k else 0.0
        lines.append(dict(case=a["case"], impacts=a["impacts"], impacts_baseline=b["impacts"],
                          first_impacts_compared=k, max_time_difference=d,
                          kernel_speedup=b["run_cpu_s"] / a["run_cpu_s"]))
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--baseline", help="another source tree (its src/) to run side by side")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results",
                                                  "modes_scaling.json"))
    opts = ap.parse_args(argv)
    if opts.worker:
        print(json.dumps(measure(opts.worker, opts.repeats)))
        return
    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir, "src")
    trees = {"this tree": here, **({"baseline": opts.baseline} if opts.baseline else {})}
    rows = {label: [] for label in trees}
    for name in CASES:
        for label, src in trees.items():
            rows[label].append(in_tree(src, name, opts.repeats))
    result = {"load_average": os.getloadavg(), "machine": platform.platform(),
              "cpus": os.cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
              "repeats": opts.repeats}
    for label in trees:
        result[label] = {"rows": rows[label], "exponents": print_table(label, rows[label])}
    if opts.baseline:
        result["against_baseline"] = agreement(rows["this tree"], rows["baseline"])
        print("\nagainst the baseline: kernel CPU-time ratio (baseline / this), impact counts, "
              "largest difference of the first 50 impact times")
        for a in result["against_baseline"]:
            print(f"{a['case']:32s} {a['kernel_speedup']:6.2f}x  impacts {a['impacts']:6d} vs "
                  f"{a['impacts_baseline']:6d}  first {a['first_impacts_compared']}: "
                  f"{a['max_time_difference']:.1e}")
    print(f"load average {result['load_average']}")
    os.makedirs(os.path.dirname(opts.out), exist_ok=True)
    with open(opts.out, "w") as fh:
        json.dump(result, fh, indent=1)
    print(f"saved {opts.out}")


if __name__ == "__main__":
    main()
