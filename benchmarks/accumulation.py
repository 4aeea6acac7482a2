"""Accumulating impacts before sticking (issue 12, item 6): the slow push against the forced
benchmark case, per forcing period, and what the sticking intervals are on each tree.

    PYTHONPATH=src python benchmarks/accumulation.py [--tree OLD/src] [--rounds 5] [--repeats 11]

Cases (``engine.run``, energy audit off, 4 modes, kernels compiled beforehand):

- ``push``: the slow strong push, F = 200 at x_f = 0.5, Omega = 1, R = 0.8, from rest, 4
  forcing periods (t_end = 8 pi): every period the bounces accumulate into a sticking interval;
- ``forced``: examples/bench_forced.toml (F = 72, Omega = 1.63 pi^2, R = 0.8), 200 time units
  (519 forcing periods), the issue's reference case.

Each is the median over ``--repeats`` interleaved runs; with ``--tree`` each round runs every
tree in its own process, in turn, and the table gives medians over the rounds.  The sticking
intervals (start, end) and the impact times of the push are compared tree against tree: the
largest difference is printed.  Results go to ``benchmarks/results/accumulation.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROBE = """\
import json, math, statistics, time
import vibroimpact as vi
from vibroimpact.engine import prepare, run
from vibroimpact.scene import scene_from_dict

push = scene_from_dict({{"beam": {{"modes": 4}}, "obstacle": {{"x": 0.5, "restitution": 0.8}},
                        "forcing": {{"amplitude": 200.0, "x": 0.5, "omega": 1.0}},
                        "solver": {{"t_end": 8 * math.pi, "energy_audit": False}}}})
forced = vi.load_scene({forced!r})
cases = {{"push": (push, 8 * math.pi, 4.0), "forced": (forced, 200.0, 200.0 * forced.forcing.omega / (2 * math.pi))}}
models = {{name: prepare(scene) for name, (scene, _, _) in cases.items()}}
times = {{name: [] for name in cases}}
results = {{}}
for _ in range({repeats}):
    for name, (scene, t_end, periods) in cases.items():
        t0 = time.perf_counter()
        results[name] = run(models[name], scene, t_end, energy_audit=False)
        times[name].append((time.perf_counter() - t0) / periods * 1e6)
res = results["push"]
print(json.dumps({{
    "us_per_period": {{name: statistics.median(v) for name, v in times.items()}},
    "impacts": {{name: int(r.impacts_total) for name, r in results.items()}},
    "steps": {{name: int(r.steps) for name, r in results.items()}},
    "sticks": res.sticks[:, :2].tolist(),
    "impact_times": res.impacts[:, 0].tolist(),
}}))
"""


def one_run(src: Path, repeats: int) -> dict:
    code = PROBE.format(forced=str(ROOT / "src/vibroimpact/examples/bench_forced.toml"),
                        repeats=repeats)
    env = {**os.environ, "PYTHONPATH": str(src)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def largest_difference(a: list, b: list) -> float:
    """Largest |a - b| of two equally long lists of numbers (or lists of numbers); inf when
    their lengths differ."""
    if len(a) != len(b):
        return float("inf")
    flat = [(x, y) for u, v in zip(a, b) for x, y in (zip(u, v) if isinstance(u, list) else [(u, v)])]
    return max((abs(x - y) for x, y in flat), default=0.0)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tree", action="append", default=[], type=Path,
                        help="another source folder (the one holding vibroimpact/) to time")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=11)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/accumulation.json")
    args = parser.parse_args(argv)
    trees = [t.resolve() for t in args.tree] + [ROOT / "src"]
    for tree in trees:                 # compile (or load) every tree's kernels first
        one_run(tree, 1)
    rounds = {str(t): [one_run(t, args.repeats) for _ in range(1)] for t in trees}
    for _ in range(args.rounds - 1):
        for tree in trees:
            rounds[str(tree)].append(one_run(tree, args.repeats))
    table = {}
    for tree, runs in rounds.items():
        med = {case: statistics.median(r["us_per_period"][case] for r in runs)
               for case in ("push", "forced")}
        table[tree] = {**med, "ratio": med["push"] / med["forced"], **{
            f"{k}_{case}": runs[-1][k][case] for k in ("impacts", "steps") for case in ("push", "forced")}}
    print(f"{'tree':48} {'push us/period':>15} {'forced us/period':>17} {'push/forced':>12} "
          f"{'push impacts':>13} {'push steps':>11}")
    for tree, row in table.items():
        print(f"{tree[-48:]:48} {row['push']:15.1f} {row['forced']:17.2f} {row['ratio']:12.1f} "
              f"{row['impacts_push']:13d} {row['steps_push']:11d}")
    ref = rounds[str(trees[0])][-1]
    for tree in trees[1:]:
        run = rounds[str(tree)][-1]
        print(f"{tree}: sticking intervals differ from {trees[0]} by at most "
              f"{largest_difference(ref['sticks'], run['sticks']):.3g} "
              f"({len(run['sticks'])} against {len(ref['sticks'])} intervals); "
              f"impacts: {len(run['impact_times'])} against {len(ref['impact_times'])}")
        table[str(tree)]["stick_difference"] = largest_difference(ref["sticks"], run["sticks"])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"machine": platform.platform(), "processor": platform.processor(),
                                    "cpus": os.cpu_count(), "rounds": args.rounds,
                                    "repeats": args.repeats, "table": table,
                                    "sticks": {t: r[-1]["sticks"] for t, r in rounds.items()}},
                                   indent=2))


if __name__ == "__main__":
    main()
