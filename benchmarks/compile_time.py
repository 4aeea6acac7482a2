"""Cold-start compile time: the first ``simulate`` (exact) and the first ``dopri5`` simulate in
a fresh process with an empty numba cache, for one or more source trees side by side.

    PYTHONPATH=src python benchmarks/compile_time.py [--tree OTHER/src ...] [--repeats 2]
        [--main-job]

Each repeat runs every tree once, in turn, each in its own process with a fresh, empty
``NUMBA_CACHE_DIR`` (so nothing is loaded from any cache); the table gives the medians.
The first simulate compiles the exact driver with the energy audit (the default), the second
the integrators; a second fresh process times the first exact run with the audit off (what a
sweep compiles: ``engine.compile_kernels``).  ``--main-job`` also times the README's main job,
``vibroimpact sweep bifurcation_omega --jobs 2``, in a fresh process with an empty cache (the
whole command: compiling and the sweep's own ~6.5 s).  Results go to
``benchmarks/results/compile_time.json``.  Wall seconds, and the ``_cpu`` columns: CPU
seconds of the process (the main job: of the command and its workers), which a loaded
machine changes much less.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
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
t1, c1 = time.perf_counter(), time.process_time()
scene = vi.load_scene({scene!r})
vi.simulate(scene, t_end=0.5)
t2, c2 = time.perf_counter(), time.process_time()
vi.simulate(scene, t_end=0.5, method="dopri5")
t3, c3 = time.perf_counter(), time.process_time()
print(json.dumps({{"import": t1 - t0, "exact": t2 - t1, "dopri5": t3 - t2,
                  "exact_cpu": c2 - c1, "dopri5_cpu": c3 - c2}}))
"""
PROBE_NO_AUDIT = """\
import json, time
import vibroimpact as vi
from vibroimpact.engine import compile_kernels
t1, c1 = time.perf_counter(), time.process_time()
compile_kernels(vi.load_scene({scene!r}))
print(json.dumps({{"exact_no_audit": time.perf_counter() - t1,
                  "exact_no_audit_cpu": time.process_time() - c1}}))
"""
KEYS = ("import", "exact", "dopri5", "exact_no_audit", "exact_cpu", "dopri5_cpu",
        "exact_no_audit_cpu")


def _fresh(src: Path, args: list) -> str:
    """stdout of ``python ARGS`` with ``src`` on the path and an empty numba cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "PYTHONPATH": str(src), "NUMBA_CACHE_DIR": cache}
        out = subprocess.run([sys.executable, *args], env=env, capture_output=True,
                             text=True, check=True, cwd=cache)
    return out.stdout


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def one_run(src: Path, main_job: bool) -> dict:
    scene = str(ROOT / "src" / "vibroimpact" / "examples" / "forced_resonance.toml")
    row = {}
    for probe in (PROBE, PROBE_NO_AUDIT):
        row.update(json.loads(_fresh(src, ["-c", probe.format(scene=scene)]).splitlines()[-1]))
    if main_job:
        t0, c0 = time.perf_counter(), _children_cpu()
        _fresh(src, ["-m", "vibroimpact", "sweep", "bifurcation_omega", "-o", "main.nc",
                     "--jobs", "2", "--quiet"])
        row["main_job"] = time.perf_counter() - t0
        row["main_job_cpu"] = _children_cpu() - c0     # the command and its workers
    return row


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tree", action="append", default=[], type=Path,
                        help="another source folder (the one holding vibroimpact/) to time")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--main-job", action="store_true",
                        help="also time the README's main job (sweep bifurcation_omega, 2 jobs)")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/compile_time.json")
    args = parser.parse_args(argv)
    trees = [ROOT / "src"] + [t.resolve() for t in args.tree]
    runs = {str(t): [] for t in trees}
    for _ in range(args.repeats):
        for tree in trees:
            runs[str(tree)].append(one_run(tree, args.main_job))
    keys = KEYS + (("main_job", "main_job_cpu") if args.main_job else ())
    print(f"{'tree':<40}" + "".join(f" {k + ' s':>19}" for k in keys))
    summary = {}
    for tree, rows in runs.items():
        med = {k: statistics.median(r[k] for r in rows) for k in keys}
        summary[tree] = {"median": med, "runs": rows}
        print(f"{tree:<40}" + "".join(f" {med[k]:19.1f}" for k in keys))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"date": time.strftime("%Y-%m-%d"), "machine": platform.node(),
                                    "cpus": os.cpu_count(), "repeats": args.repeats,
                                    "trees": summary}, indent=2) + "\n")


if __name__ == "__main__":
    main()
