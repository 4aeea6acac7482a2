"""Run speed of two source trees side by side (e.g. before and after a refactor): the default
``simulate`` path, the kernel alone (``engine.run``), dopri5, and a small sweep.

    PYTHONPATH=src python benchmarks/tree_speed.py --tree OLD/src [--rounds 7]

Every round runs each tree once, in turn, in its own process (kernels already compiled in
each tree's cache: run each once beforehand); within a process each case is timed as the
median of ``--repeats`` runs.  The table gives the medians over the rounds and new/old
ratios.  Cases (examples/bench_forced.toml: F = 72 at x_f = 0.5, Omega = 1.63 pi^2, R = 0.8,
4 modes, from rest):

- ``simulate``: ``vibroimpact.simulate`` with the scene's defaults over 200 forcing periods;
- ``run``: ``engine.run`` (no Dataset, no validation) over 1000 periods, audit off;
- ``dopri5``: ``engine.run`` with dopri5 at rtol = atol = 1e-9 over 20 periods;
- ``sweep``: a 200-point omega sweep, 100 + 16 periods per point, in-process (jobs 1).

Results go to ``benchmarks/results/tree_speed.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASES = ("simulate", "run", "dopri5", "sweep")
PROBE = """\
import json, math, statistics, time
import vibroimpact as vi
from vibroimpact.engine import prepare, run
from vibroimpact.scene import with_value
from vibroimpact.sweep import run_sweep, sweep_from_dict

scene = vi.load_scene({scene!r})
period = 2 * math.pi / scene.forcing.omega
quiet = with_value(scene, "solver.energy_audit", False)
model = prepare(quiet)
dopri = with_value(with_value(with_value(quiet, "solver.rtol", 1e-9), "solver.atol", 1e-9),
                   "solver.method", "dopri5")
sweep = sweep_from_dict({{"beam": {{"modes": 4, "damping": 0.02}},
                          "obstacle": {{"restitution": 0.8}},
                          "forcing": {{"amplitude": 72.0, "omega": 10.0}},
                          "sweep": {{"parameter": "forcing.omega", "start": 5.0, "stop": 30.0,
                                    "num": 200, "transient_periods": 100,
                                    "record_periods": 16}}}})
cases = {{
    "simulate": lambda: vi.simulate(scene, t_end=200 * period),
    "run": lambda: run(model, quiet, 1000 * period),
    "dopri5": lambda: run(model, dopri, 20 * period),
    "sweep": lambda: run_sweep(sweep, jobs=1),
}}
out = {{}}
for name, call in cases.items():
    call()
    times = []
    for _ in range({repeats}):
        t0 = time.perf_counter()
        call()
        times.append(time.perf_counter() - t0)
    out[name] = statistics.median(times)
print(json.dumps(out))
"""


def one_round(src: Path, repeats: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src)}
    code = PROBE.format(scene=str(ROOT / "src" / "vibroimpact" / "examples" / "bench_forced.toml"), repeats=repeats)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True, cwd=str(ROOT))
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tree", required=True, type=Path, help="the other (old) source folder")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/tree_speed.json")
    args = parser.parse_args(argv)
    trees = {"old": args.tree.resolve(), "new": ROOT / "src"}
    rows = {name: [] for name in trees}
    for _ in range(args.rounds):
        for name, src in trees.items():
            rows[name].append(one_round(src, args.repeats))
    med = {name: {c: statistics.median(r[c] for r in rows[name]) for c in CASES} for name in trees}
    print(f"{'case':<10} {'old ms':>10} {'new ms':>10} {'new/old':>8}")
    for c in CASES:
        print(f"{c:<10} {1e3 * med['old'][c]:10.2f} {1e3 * med['new'][c]:10.2f} "
              f"{med['new'][c] / med['old'][c]:8.3f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({
        "date": time.strftime("%Y-%m-%d"), "machine": platform.node(), "cpus": os.cpu_count(),
        "trees": {k: str(v) for k, v in trees.items()}, "rounds": args.rounds,
        "repeats": args.repeats, "median_seconds": med, "runs": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
