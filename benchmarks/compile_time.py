"""Cold-start compile time: the first ``simulate`` (exact) and the first ``dopri5`` simulate in
a fresh process with an empty numba cache, for one or more source trees side by side.

    PYTHONPATH=src python benchmarks/compile_time.py [--tree OTHER/src ...] [--repeats 2]

Each repeat runs every tree once, in turn, each in its own process with a fresh, empty
``NUMBA_CACHE_DIR`` (so nothing is loaded from any cache); the table gives the medians.
The first simulate compiles the exact driver (what the README's main job needs), the second
the integrators.  Results go to ``benchmarks/results/compile_time.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROBE = """\
import json, time
t0 = time.perf_counter()
import vibroimpact as vi
t1 = time.perf_counter()
scene = vi.load_scene({scene!r})
vi.simulate(scene, t_end=0.5)
t2 = time.perf_counter()
vi.simulate(scene, t_end=0.5, method="dopri5")
t3 = time.perf_counter()
print(json.dumps({{"import": t1 - t0, "exact": t2 - t1, "dopri5": t3 - t2}}))
"""


def one_run(src: Path) -> dict:
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "PYTHONPATH": str(src), "NUMBA_CACHE_DIR": cache}
        code = PROBE.format(scene=str(ROOT / "src" / "vibroimpact" / "examples" / "forced_resonance.toml"))
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, check=True, cwd=tempfile.gettempdir())
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tree", action="append", default=[], type=Path,
                        help="another source folder (the one holding vibroimpact/) to time")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/compile_time.json")
    args = parser.parse_args(argv)
    trees = [ROOT / "src"] + [t.resolve() for t in args.tree]
    runs = {str(t): [] for t in trees}
    for _ in range(args.repeats):
        for tree in trees:
            runs[str(tree)].append(one_run(tree))
    print(f"{'tree':<40} {'import s':>9} {'exact s':>9} {'dopri5 s':>9}")
    summary = {}
    for tree, rows in runs.items():
        med = {k: statistics.median(r[k] for r in rows) for k in ("import", "exact", "dopri5")}
        summary[tree] = {"median": med, "runs": rows}
        print(f"{tree:<40} {med['import']:9.1f} {med['exact']:9.1f} {med['dopri5']:9.1f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"date": time.strftime("%Y-%m-%d"), "machine": platform.node(),
                                    "cpus": os.cpu_count(), "repeats": args.repeats,
                                    "trees": summary}, indent=2) + "\n")


if __name__ == "__main__":
    main()
