"""The per-call cost of ``simulate`` (issue 12, item 2): a very short run of a scene already
loaded, so that what is timed is the checks, the model, the kernel call and the Dataset.

    PYTHONPATH=src python benchmarks/per_call.py [--tree OLD/src] [--rounds 5] [--repeats 15]

Case: examples/bench_forced.toml (F = 72 at x_f = 0.5, Omega = 1.63 pi^2, R = 0.8, 4 modes,
from rest) with t_end = 1e-3.  Cases, each the median per-call time over ``--repeats``
batches of ``--calls`` calls, the cases interleaved batch by batch:

- ``simulate``: ``vibroimpact.simulate(scene)``, ``solver.energy_audit = false``;
- ``simulate_audit``: the same with the audit on (the default);
- ``simulate_t_end``: ``simulate(scene, t_end=1e-3)``, audit off: a new, validated scene per
  call (``with_value``), so only the Model comes from the cache;
- ``run``: ``engine.run(model, scene, t_end)`` (no Dataset, the model prepared beforehand);
- the breakdown of ``simulate``: ``model`` (what simulate calls to get its Model: ``prepare``
  before the cache, ``prepare_cached`` after), ``prepare`` (uncached), ``dataset``
  (``simulation_dataset`` of a finished run).

With ``--tree``, every round runs the other tree and this one, in turn, each in its own
process (kernels compiled beforehand: run each tree once first); the table gives the medians
over the rounds side by side.  Results go to ``benchmarks/results/per_call.json``.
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
SCENE = ROOT / "src" / "vibroimpact" / "examples" / "bench_forced.toml"
CASES = ("simulate", "simulate_audit", "simulate_t_end", "run", "model", "prepare", "dataset")
PROBE = """\
import json, statistics, time
import vibroimpact as vi
from vibroimpact.engine import prepare, run, runners
from vibroimpact.engine.dataset import simulation_dataset
from vibroimpact.scene import with_value

scene = with_value(vi.load_scene({scene!r}), "solver.t_end", 1e-3)
quiet = with_value(scene, "solver.energy_audit", False)
audit = with_value(scene, "solver.energy_audit", True)
model = prepare(quiet)
result = run(model, quiet, 1e-3)
model_of = getattr(runners, "prepare_cached", prepare)   # what simulate uses on this tree
cases = {{
    "simulate": lambda: vi.simulate(quiet),
    "simulate_audit": lambda: vi.simulate(audit),
    "simulate_t_end": lambda: vi.simulate(quiet, t_end=1e-3),
    "run": lambda: run(model, quiet, 1e-3),
    "model": lambda: model_of(quiet),
    "prepare": lambda: prepare(quiet),
    "dataset": lambda: simulation_dataset(quiet, model, result),
}}
times = {{name: [] for name in cases}}
for call in cases.values():
    call()
for _ in range({repeats}):
    for name, call in cases.items():
        t0 = time.perf_counter()
        for _ in range({calls}):
            call()
        times[name].append((time.perf_counter() - t0) / {calls})
print(json.dumps({{name: statistics.median(t) for name, t in times.items()}}))
"""


def one_round(src: Path, repeats: int, calls: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src)}
    code = PROBE.format(scene=str(SCENE), repeats=repeats, calls=calls)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True, cwd=str(ROOT))
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tree", type=Path, help="another (old) source folder, run beside this one")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--calls", type=int, default=200, help="calls per timed batch")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/per_call.json")
    args = parser.parse_args(argv)
    trees = {"new": ROOT / "src"}
    if args.tree is not None:
        trees = {"old": args.tree.resolve(), **trees}
    rows = {name: [] for name in trees}
    for _ in range(args.rounds):
        for name, src in trees.items():
            rows[name].append(one_round(src, args.repeats, args.calls))
    med = {name: {c: statistics.median(r[c] for r in rows[name]) for c in CASES} for name in trees}
    head = "".join(f" {name + ' us':>10}" for name in trees)
    print(f"{'per call':<16}{head}" + (f" {'new/old':>8}" if "old" in trees else ""))
    for c in CASES:
        line = "".join(f" {1e6 * med[name][c]:10.1f}" for name in trees)
        if "old" in trees:
            line += f" {med['new'][c] / med['old'][c]:8.3f}"
        print(f"{c:<16}{line}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({
        "date": time.strftime("%Y-%m-%d"), "machine": platform.node(), "cpus": os.cpu_count(),
        "scene": str(SCENE.relative_to(ROOT)), "t_end": 1e-3,
        "trees": {k: str(v) for k, v in trees.items()}, "rounds": args.rounds,
        "repeats": args.repeats, "calls": args.calls, "median_seconds": med,
        "runs": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
