"""Million-point parameter atlases (issue 14): what grows with the number of points.

    PYTHONPATH=src python benchmarks/atlas_scaling.py [--baseline OLD/src] [--points 200000]
        [--parts load overhead memory backends kill] [--repeats 1]
        [--out benchmarks/results/atlas_scaling.json]

The sweep: the forced beam of ``examples/bifurcation_omega.toml`` (4 modes, R = 0.8,
zeta = 0.02, F at x_f = 0.5), a 2-D grid of forcing.omega in [10, 16] x forcing.amplitude in
[40, 100], 0 transient + 16 recorded periods, ``stability = false``: short points, where
everything but the kernel shows.  Each measurement runs in a fresh process (``--src`` picks
the tree: this one, or ``--baseline`` for the tree before, side by side in one run).

- ``load``: ``load_sweep`` + ``plan_chunks`` (64 workers) of 1000 x 1000 and 10000 x 1000
  grids (the baseline only at 1e6: it took a minute).
- ``overhead``: the points of one 4096-point chunk through the sweep's worker function
  (``compute``), and the same points through a plain loop of the exact kernel (``run_exact``
  with prebuilt constants: what any caller pays), interleaved, medians of 5; overhead =
  the difference per point; ``overhead_beyond_machine_code_us`` the same against that loop
  calling the compiled code without numba's per-call dispatch (the sweep does that now).
  Also the default path: ``vibroimpact sweep -o OUT.nc --jobs 1`` on ``--points`` points,
  wall time end to end (process start and kernel loading included), ``--repeats`` runs of
  each tree interleaved, and their medians.
- ``memory``: peak RSS of the client (``ru_maxrss`` of the ``vibroimpact sweep`` process)
  for 5e4 and ``--points`` points, ``--jobs 1``, output streamed to a file.
- ``client``: what the client does per point on a cluster: the pickled size of a chunk's
  result (what travels back), and the time to write it into the file of a 1e6-point sweep
  (and that file's creation).
- ``client_zarr`` (not in the default parts): the same write into a zarr store (``-o
  OUT.zarr``) against netCDF, on 5e4 points with the chunks of 1 and 64 workers and on 1e6.
- ``backends``: ``--jobs 1``, ``--jobs 2``, ``--dask-local 1`` and ``--dask-local 2`` on
  ``--points`` points, ``--repeats`` rounds of the four interleaved, their medians and the
  median of the rounds' dask-local 2 / jobs 2 ratios, and whether the jobs 2 and dask-local
  2 files are identical (``wall_time`` aside).
- ``kill``: SIGKILL at about half of a ``--jobs 1`` run, the killed file opened with xarray
  (points done / not run), ``--resume``, and the result against an uninterrupted run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SRC = os.path.join(ROOT, "src")

SCENE = """
[beam]
modes = 4
damping = 0.02
[obstacle]
x = 0.5
law = "impulse"
restitution = 0.8
[forcing]
amplitude = 72.0
x = 0.5
omega = 9.869604401089358
"""


def sweep_text(n1: int, n2: int) -> str:
    return SCENE + textwrap.dedent(f"""
        [sweep]
        parameter = "forcing.omega"
        start = 10.0
        stop = 16.0
        num = {n1}
        transient_periods = 0
        record_periods = 16
        stability = false
        [sweep.grid]
        parameter = "forcing.amplitude"
        start = 40.0
        stop = 100.0
        num = {n2}
        """)


def grid_for(points: int) -> tuple[int, int]:
    n2 = max(1, points // 1000)
    return points // n2, n2


def python(src: str, code: str, timeout: float = 3600) -> dict:
    """Run ``code`` in a fresh interpreter on tree ``src``; it prints one JSON line last."""
    env = dict(os.environ, PYTHONPATH=src)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=timeout)
    if out.returncode != 0:
        raise RuntimeError(out.stderr[-3000:])
    return json.loads(out.stdout.strip().splitlines()[-1])


LOAD = """
import json, time, sys
t0 = time.perf_counter()
from vibroimpact.sweep import load_sweep, plan_chunks
t1 = time.perf_counter()
spec = load_sweep(sys.argv[-1] if False else {path!r})
t2 = time.perf_counter()
try:
    chunks = plan_chunks(spec, 64)
except TypeError:                       # the tree before: chunks never followed the workers
    chunks = plan_chunks(spec)
t3 = time.perf_counter()
print(json.dumps(dict(points=spec.n_points, load_s=t2 - t1, plan_s=t3 - t2,
                      load_and_plan_s=t3 - t1, chunks=len(chunks))))
"""

OVERHEAD = """
import json, math, statistics, time
import numpy as np
from vibroimpact.sweep import load_sweep, plan_chunks
from vibroimpact.sweep.kinds import SWEEP_KINDS
from vibroimpact.sweep.bifurcation import point_scene
from vibroimpact.engine import prepare
from vibroimpact.engine.closed_form import driver_constants
from vibroimpact.kernels.exact import run_exact
from vibroimpact.kernels.exact_state import Limits, Output
from vibroimpact.kernels import records as rec
spec = load_sweep({path!r})
ids = np.arange(min(4096, spec.n_points))
compute = SWEEP_KINDS["bifurcation"].compute
pieces = ((ids, False, None),)
if {old!r}:
    pieces = ((tuple(int(i) for i in ids), False, None),)
tr, nr = spec.transient_periods, spec.record_periods
setup = []
for pid in ids:
    scene = point_scene(spec, int(pid))
    model = prepare(scene)
    period = 2 * math.pi / scene.forcing.omega
    setup.append((driver_constants(model, scene, False), model,
                  np.arange(tr, tr + nr) * period, (tr + nr) * period, tr * period))

def arguments(constants, m, times, t_end, t_record):
    samples = np.full((times.size, 2 * m.active.size), np.nan)
    out = Output(sample_times=times, samples=samples,
                 impacts=np.empty((256, rec.N_IMPACT_FIELDS)),
                 sticks=np.empty((256, rec.N_STICK_FIELDS)),
                 counters=np.array(rec.COUNTER_DEFAULTS))
    limits = Limits(t_start=0.0, t_end=t_end, t_record=t_record, max_impacts=10**6,
                    max_steps=10**8)
    return (*constants, limits, out, m.eta0[m.active].copy(), m.deta0[m.active].copy())

def kernel_loop():
    for point in setup:
        run_exact(*arguments(*point))

# the machine code alone: numba's per-call type dispatch (~8 us here) counted as overhead
import numba
machine = run_exact
def machine_loop():
    for point in setup:
        machine(*arguments(*point))

kernel_loop()
machine = run_exact.get_overload(tuple(numba.typeof(a) for a in arguments(*setup[0])))
compute(spec, spec.n_modes_max, pieces)
tk, tm, tc = [], [], []
for _ in range(5):
    t = time.perf_counter(); kernel_loop(); tk.append(time.perf_counter() - t)
    t = time.perf_counter(); machine_loop(); tm.append(time.perf_counter() - t)
    t = time.perf_counter(); compute(spec, spec.n_modes_max, pieces); tc.append(time.perf_counter() - t)
n = len(ids)
k, m, c = (statistics.median(x) / n for x in (tk, tm, tc))
print(json.dumps(dict(points=n, kernel_us=k * 1e6, chunk_us=c * 1e6, overhead_us=(c - k) * 1e6,
                      machine_code_us=m * 1e6, overhead_beyond_machine_code_us=(c - m) * 1e6)))
"""

CLI = """
import json, resource, subprocess, sys, time
t = time.perf_counter()
proc = subprocess.run([sys.executable, "-m", "vibroimpact", "sweep", {path!r}, "-o", {out!r},
                       "--quiet", *{args!r}], capture_output=True, text=True)
wall = time.perf_counter() - t
assert proc.returncode == 0, proc.stderr
peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
print(json.dumps(dict(wall_s=wall, client_peak_rss_mb=peak)))
"""

SAME = """
import json, xarray as xr
a = xr.open_dataset({a!r}).drop_vars("wall_time").load()
b = xr.open_dataset({b!r}).drop_vars("wall_time").load()
print(json.dumps(dict(identical=bool(a.identical(b)))))
"""


def write_sweep(directory: str, points: int) -> str:
    n1, n2 = grid_for(points)
    path = os.path.join(directory, f"atlas_{points}.toml")
    with open(path, "w") as fh:
        fh.write(sweep_text(n1, n2))
    return path


def part_load(src, baseline, tmp, rows):
    for points, n1, n2 in ((10**6, 1000, 1000), (10**7, 10000, 1000)):
        path = os.path.join(tmp, f"load_{points}.toml")
        with open(path, "w") as fh:
            fh.write(sweep_text(n1, n2))
        rows.append(dict(part="load", tree="this", **python(src, LOAD.format(path=path))))
        if baseline and points == 10**6:
            rows.append(dict(part="load", tree="baseline",
                             **python(baseline, LOAD.format(path=path))))


def part_overhead(src, baseline, tmp, rows, points, repeats):
    path = write_sweep(tmp, 4096)
    trees = [("this", src)] + ([("baseline", baseline)] if baseline else [])
    for name, tree in trees:
        rows.append(dict(part="overhead", tree=name,
                         **python(tree, OVERHEAD.format(path=path, old=name == "baseline"))))
    path = write_sweep(tmp, points)
    out = os.path.join(tmp, "overhead.nc")
    walls = {name: [] for name, _ in trees}
    for repeat in range(repeats):                 # interleaved: this tree, the one before
        for name, tree in trees:
            row = python(tree, CLI.format(path=path, out=out, args=["--jobs", "1"]))
            walls[name].append(row["wall_s"])
            rows.append(dict(part="default_path_jobs1", tree=name, points=points,
                             repeat=repeat, **row))
    for name, _ in trees:
        rows.append(dict(part="default_path_jobs1_median", tree=name, points=points,
                         runs=repeats, wall_s=statistics.median(walls[name])))


def part_memory(src, tmp, rows, points):
    for n in (50_000, points):
        path = write_sweep(tmp, n)
        out = os.path.join(tmp, f"memory_{n}.nc")
        rows.append(dict(part="memory", tree="this", points=n,
                         **python(src, CLI.format(path=path, out=out, args=["--jobs", "1"]))))


CLIENT = """
import json, pickle, statistics, time
import numpy as np
from vibroimpact.sweep import load_sweep, plan_chunks
from vibroimpact.sweep.kinds import SWEEP_KINDS
from vibroimpact.sweep.stream import SweepFile
spec = load_sweep({path!r})
t = time.perf_counter()
sink = SweepFile.open({out!r}, spec, False)
create = time.perf_counter() - t
chunks = plan_chunks(spec, {workers})
compute = SWEEP_KINDS["bifurcation"].compute
arrays = [compute(spec, spec.n_modes_max, tuple((p[0], p[1], None) for p in c.pieces))
          for c in chunks[:6]]
sizes = [len(pickle.dumps((c.id, a), protocol=5)) for c, a in zip(chunks, arrays)]
times = []
for a in arrays:
    t = time.perf_counter(); sink.write(a); times.append(time.perf_counter() - t)
sink.close()
n = int(np.mean([a["pid"].size for a in arrays]))
print(json.dumps(dict(points=spec.n_points, workers={workers}, create_file_s=create, chunk_points=n,
                      result_bytes_per_point=statistics.median(sizes) / n,
                      write_us_per_point=statistics.median(times) / n * 1e6)))
"""


def part_client(src, tmp, rows):
    """What the client does per point on a cluster: receive a chunk's arrays (their pickled
    size) and write them into a 1e6-point file (and that file's creation)."""
    path = os.path.join(tmp, "client.toml")
    with open(path, "w") as fh:
        fh.write(sweep_text(1000, 1000))
    rows.append(dict(part="client", tree="this",
                     **python(src, CLIENT.format(path=path, out=os.path.join(tmp, "c.nc"),
                                                 workers=64))))


def part_client_zarr(src, tmp, rows):
    """The client's write per point, netCDF against zarr (``-o OUT.zarr``), on a 50 000-point
    grid (1000 x 50) with the chunks planned for 1 and for 64 workers, and on the 1e6-point
    grid of ``client`` (64 workers)."""
    for n1, n2, workers in ((1000, 50, 1), (1000, 50, 64), (1000, 1000, 64)):
        path = os.path.join(tmp, f"client_{n1}x{n2}.toml")
        with open(path, "w") as fh:
            fh.write(sweep_text(n1, n2))
        for ext in ("nc", "zarr"):
            out = os.path.join(tmp, f"c_{n1}x{n2}_{workers}.{ext}")
            rows.append(dict(part="client_zarr", tree="this", format=ext, **python(
                src, CLIENT.format(path=path, out=out, workers=workers))))


BACKENDS = {"jobs1": ["--jobs", "1"], "jobs2": ["--jobs", "2"],
            "dask_local1": ["--dask-local", "1"], "dask_local2": ["--dask-local", "2"]}


def part_backends(src, tmp, rows, points, repeats, which):
    path = write_sweep(tmp, points)
    files = {}
    walls = {}
    for repeat in range(repeats):                 # interleaved, so drifts hit all alike
        for label in which:
            args = BACKENDS[label]
            files[label] = os.path.join(tmp, f"{label}.nc")
            row = python(src, CLI.format(path=path, out=files[label], args=args))
            walls.setdefault(label, []).append(row["wall_s"])
            rows.append(dict(part="backends", tree="this", backend=label, points=points,
                             repeat=repeat, **row))
    for label, values in walls.items():
        rows.append(dict(part="backends_median", tree="this", backend=label, points=points,
                         runs=repeats, wall_s=statistics.median(values)))
    rows.append(dict(part="backends_ratio", tree="this", points=points, runs=repeats,
                     dask_local2_over_jobs2=statistics.median(
                         d / j for d, j in zip(walls["dask_local2"], walls["jobs2"])),
                     of_minima=min(walls["dask_local2"]) / min(walls["jobs2"])))
    rows.append(dict(part="backends", tree="this", backend="same_result",
                     **python(src, SAME.format(a=files["jobs2"], b=files["dask_local2"]))))


def part_kill(src, tmp, rows, points):
    path = write_sweep(tmp, points)
    env = dict(os.environ, PYTHONPATH=src)
    full = os.path.join(tmp, "full.nc")
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "vibroimpact", "sweep", path, "-o", full, "--quiet"],
                   env=env, check=True)
    whole = time.perf_counter() - start
    killed = os.path.join(tmp, "killed.nc")
    proc = subprocess.Popen([sys.executable, "-m", "vibroimpact", "sweep", path, "-o", killed,
                             "--quiet"], env=env)
    time.sleep(whole / 2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    count = python(src, f"""
import json, numpy as np, xarray as xr
with xr.open_dataset({killed!r}) as ds:
    print(json.dumps(dict(not_run=int(np.sum(ds.status.values == -3)), in_file=int(ds.status.size))))
""")
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "vibroimpact", "sweep", path, "-o", killed, "--quiet",
                    "--resume"], env=env, check=True)
    resumed = time.perf_counter() - start
    rows.append(dict(part="kill", tree="this", points=points, uninterrupted_s=whole,
                     killed_after_s=whole / 2, resume_s=resumed, **count,
                     **python(src, SAME.format(a=killed, b=full))))


class Rows(list):
    """The table's rows, each printed as it comes (a long run shows its progress)."""

    def append(self, row):
        print("  ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                        for k, v in row.items()), flush=True)
        super().append(row)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline", help="src/ of the tree before, measured side by side")
    ap.add_argument("--points", type=int, default=200_000)
    ap.add_argument("--parts", nargs="*", default=["load", "overhead", "client", "memory",
                                                    "backends", "kill"])
    ap.add_argument("--repeats", type=int, default=1,
                    help="interleaved runs of the end-to-end sweeps (medians reported)")
    ap.add_argument("--backends", nargs="*", default=list(BACKENDS), choices=list(BACKENDS),
                    help="the backends part's runs (jobs2 and dask_local2 always)")
    ap.add_argument("--out", default=os.path.join(HERE, "results", "atlas_scaling.json"))
    args = ap.parse_args()
    args.backends = [b for b in BACKENDS if b in {*args.backends, "jobs2", "dask_local2"}]
    rows = Rows()
    with tempfile.TemporaryDirectory() as tmp:
        if "load" in args.parts:
            part_load(SRC, args.baseline, tmp, rows)
        if "overhead" in args.parts:
            part_overhead(SRC, args.baseline, tmp, rows, args.points, args.repeats)
        if "client" in args.parts:
            part_client(SRC, tmp, rows)
        if "client_zarr" in args.parts:
            part_client_zarr(SRC, tmp, rows)
        if "memory" in args.parts:
            part_memory(SRC, tmp, rows, args.points)
        if "backends" in args.parts:
            part_backends(SRC, tmp, rows, args.points, args.repeats, args.backends)
        if "kill" in args.parts:
            part_kill(SRC, tmp, rows, max(20_000, args.points // 10))
    result = dict(date=time.strftime("%Y-%m-%d"), machine=platform.platform(),
                  cpus=os.cpu_count(), python=platform.python_version(), rows=rows)
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(result, fh, indent=1)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
