"""Where a sweep chunk's time goes by where it runs: the process's main thread, a second
thread, a Dask worker's task thread (issue 14: ``--dask-local 2`` against ``--jobs 2``), and
the same chunk on the tree before (``--baseline``).

    PYTHONPATH=src python benchmarks/task_thread.py [--baseline OLD/src] [--rounds 3]
        [--out benchmarks/results/task_thread.json]

The chunk: the first 4096 points of the atlas sweep of ``atlas_scaling.py`` (16 periods,
4 modes, stability off) through the sweep's worker function.  Each measurement runs in a
fresh process, the places (and trees) interleaved in rounds; each reports the median and the
minimum over 5 repeats of the chunk's thread CPU time per point (``time.thread_time``: what
the chunk's own thread computed, not what it waited for), and the table their medians over
the rounds.  The machine is shared: compare the columns of one run.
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

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from atlas_scaling import sweep_text  # noqa: E402

SRC = os.path.join(os.path.dirname(HERE), "src")

PROBE = """
import json, statistics, sys, threading, time
import numpy as np

def chunk(path):
    from vibroimpact.sweep import load_sweep
    from vibroimpact.sweep.kinds import SWEEP_KINDS
    spec = load_sweep(path)
    ids = np.arange(min(4096, spec.n_points))
    compute = SWEEP_KINDS["bifurcation"].compute
    compute(spec, spec.n_modes_max, ((ids, False, None),))       # loads the kernels
    cpu = []
    for _ in range(5):
        c = time.thread_time()
        compute(spec, spec.n_modes_max, ((ids, False, None),))
        cpu.append((time.thread_time() - c) / ids.size * 1e6)
    return cpu

def main(place, path):
    if place == "main":
        cpu = chunk(path)
    elif place == "thread":
        box = []
        t = threading.Thread(target=lambda: box.append(chunk(path)))
        t.start()
        t.join()
        cpu = box[0]
    else:
        from vibroimpact.sweep.backends import Backend
        with Backend(1, None, 1) as backend:
            cpu = backend.client.submit(chunk, path, pure=False).result()
    print(json.dumps(dict(median_us=statistics.median(cpu), min_us=min(cpu))))

if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
"""


def measure(src: str, place: str, path: str, probe: str) -> dict:
    env = dict(os.environ, PYTHONPATH=src)
    out = subprocess.run([sys.executable, probe, place, path], env=env, capture_output=True,
                         text=True, timeout=1800)
    if out.returncode != 0:
        raise RuntimeError(out.stderr[-3000:])
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline", help="src/ of the tree before (main thread only)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--out", default=os.path.join(HERE, "results", "task_thread.json"))
    args = ap.parse_args()
    runs = [("this", SRC, "main"), ("this", SRC, "thread"), ("this", SRC, "dask_worker")]
    if args.baseline:
        runs.insert(0, ("baseline", args.baseline, "main"))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "atlas.toml")
        probe = os.path.join(tmp, "probe.py")
        with open(path, "w") as fh:
            fh.write(sweep_text(1000, 200))
        with open(probe, "w") as fh:
            fh.write(PROBE)
        for tree, src, place in runs:              # compile or load each tree's kernels
            measure(src, "main", path, probe)
        for r in range(args.rounds):
            for tree, src, place in runs:
                row = dict(round=r, tree=tree, place=place, **measure(src, place, path, probe))
                print("  ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                                for k, v in row.items()), flush=True)
                rows.append(row)
    print(f"\n{'tree':10} {'place':12} {'median us/pt':>13} {'min us/pt':>10}")
    summary = []
    for tree, _, place in runs:
        mine = [x for x in rows if x["tree"] == tree and x["place"] == place]
        item = dict(tree=tree, place=place,
                    median_us=statistics.median(x["median_us"] for x in mine),
                    min_us=min(x["min_us"] for x in mine))
        summary.append(item)
        print(f"{tree:10} {place:12} {item['median_us']:13.1f} {item['min_us']:10.1f}")
    result = dict(date=time.strftime("%Y-%m-%d %H:%M"), machine=platform.platform(),
                  cpus=os.cpu_count(), python=platform.python_version(), rows=rows,
                  summary=summary)
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(result, fh, indent=1)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
