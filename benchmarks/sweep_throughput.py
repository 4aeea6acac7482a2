"""Sweep throughput: 1000 omega values x (200 transient + 50 recorded periods), 4 modes,
continuation "none", with 1 and 2 local jobs side by side, warm.

    PYTHONPATH=src python benchmarks/sweep_throughput.py [--points 1000] [--repeats 3]
                      [--jobs 1 2] [--out benchmarks/results/sweep_throughput.json]

Problem: the base scene of ``examples/bifurcation_omega.toml`` (F = 72 at x_f = 0.5, stop at
x_i = 0.5, R = 0.8, 4 modes, zeta = 0.02), omega from 0.5 to 3 times pi^2.

What is measured (all warm: the kernels are compiled and the loky workers started by a small
sweep first, untimed):
- ``wall_s``: ``run_sweep`` end to end (planning, dispatch, the points, gathering the
  Dataset), median over ``--repeats``; no file is written.
- ``speedup``: wall(jobs = 1) / wall(jobs = N), of the medians; also of the minima (on a
  shared machine the minimum is the best estimate of the uncontended time).
- ``periods_per_s_per_core``: (points x 250 periods) / wall / N.
- ``point_s_sum``: sum of the per-point ``wall_time`` (prepare + kernel + reduction, measured
  inside the workers) -- the work; wall x N - point_s_sum is driver overhead and idle cores.
- ``cpu_s``: user + system CPU seconds of this process and its workers during the sweep
  (psutil); point_s_sum much larger than cpu_s means the points waited for a core (another
  process on the machine), not that they did more work.
- ``kernel_only_s``: the same 1000 points through ``simulate.prepare`` + ``simulate.run`` in a
  plain loop in this process (no sweep machinery): the floor for one core.
- memory (in one more, untimed run per job count: the sampler itself takes CPU): sampled
  every 20 ms with psutil while the sweep runs: peak PSS and RSS of this
  process plus its children (the loky workers; only for jobs > 1) -- PSS divides shared pages
  between processes, so its sum is the physical memory used; the RSS sum counts the shared
  libraries once per process.  Also ``ru_maxrss_self_mb`` (getrusage, this process alone).
- ``single_simulation``: one 250-period run of the core benchmark's scene (omega = 1.63 pi^2,
  R = 0.8, undamped) in this process, periods per second, next to the figure in
  ``benchmarks/results/vs_scipy.json`` when that file exists.
- ``parent_cpu_s``: CPU seconds of this process alone during a sweep: with 2 jobs on 2 cores
  it is taken from the workers (dispatch, pickling, loky's threads).
- ``diagnosis`` (needs no idle core): the sweep's chunks run through ``run_chunk`` in this
  process and in one loky worker, interleaved, CPU and wall seconds summed over the chunks
  (medians of ``--repeats``): what a worker adds per point; the pickled size of a task and of
  a chunk's result; and the first chunk in a fresh worker (loading the kernels from numba's
  cache).

The machine is shared: compare the columns of one run, not absolute times across runs.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import statistics
import sys
import threading
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, "src"))

import vibroimpact  # noqa: E402
from vibroimpact import sweep as sw  # noqa: E402
from vibroimpact.scene import scene_to_toml  # noqa: E402
from vibroimpact.engine import prepare, run  # noqa: E402

PI2 = math.pi**2


def make_spec(points: int, transient: int, record: int):
    base = sw.load_sweep(os.path.join(ROOT, "src", "vibroimpact", "examples", "bifurcation_omega.toml")).base
    text = (f"[sweep]\nparameter = \"forcing.omega\"\nstart = {0.5 * PI2!r}\nstop = {3.0 * PI2!r}\n"
            f"num = {points}\ncontinuation = \"none\"\ntransient_periods = {transient}\n"
            f"record_periods = {record}\n\n" + scene_to_toml(base))
    import tomllib

    return sw.sweep_from_dict(tomllib.loads(text), text=text, source="sweep_throughput")


class PeakMemory:
    """Sample memory every 20 ms in a thread (psutil): RSS and PSS of this process, and of
    this process plus its children (the loky workers).  PSS (proportional set size) splits
    shared pages (libLLVM, numpy, the numba cache) between the processes that map them, so
    the PSS sum is the physical memory the sweep occupies; the RSS sum counts shared pages
    once per process."""

    def __init__(self, children: bool):
        import psutil

        self.proc = psutil.Process()
        self.children = children
        self.peak = {"rss_self": 0, "pss_self": 0, "rss_total": 0, "pss_total": 0}
        self._stop = threading.Event()

    @staticmethod
    def _mem(p):
        try:
            info = p.memory_full_info()
            return info.rss, getattr(info, "pss", info.rss)
        except Exception:
            return 0, 0

    def _sample(self):
        rss, pss = self._mem(self.proc)
        rt, pt = rss, pss
        if self.children:
            for child in self.proc.children(recursive=True):
                r, q = self._mem(child)
                rt += r
                pt += q
        for key, value in (("rss_self", rss), ("pss_self", pss), ("rss_total", rt), ("pss_total", pt)):
            self.peak[key] = max(self.peak[key], value)

    def __enter__(self):
        self._sample()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()
        return self

    def _loop(self):
        while not self._stop.wait(0.02):
            self._sample()

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self._sample()

    def mb(self):
        return {k: v / 2**20 for k, v in self.peak.items()}


def cpu_seconds(children: bool) -> float:
    """user + system CPU time of this process, plus its live children (the loky workers)."""
    import psutil

    me = psutil.Process()
    procs = [me] + (me.children(recursive=True) if children else [])
    total = 0.0
    for p in procs:
        try:
            t = p.cpu_times()
            total += t.user + t.system
        except Exception:
            pass
    return total


def diagnose(spec, repeats):
    """Per-chunk cost in this process against one loky worker, pickled sizes, first chunk in a
    fresh worker (see the module docstring)."""
    import dataclasses
    import pickle

    from joblib.externals.loky import get_reusable_executor

    from vibroimpact.sweep.backends import run_chunk
    from vibroimpact.sweep.kinds import SWEEP_KINDS

    kind = SWEEP_KINDS[spec.kind]
    work = dataclasses.replace(spec, text="")
    tasks = [(kind.compute, work, spec.n_modes_max, c.id, tuple((p[0], p[1], None) for p in c.pieces))
             for c in kind.plan(spec)]
    executor = get_reusable_executor(max_workers=1, reuse=False)
    t0 = time.perf_counter()
    executor.submit(_timed_chunk, tasks[0]).result()
    first = time.perf_counter() - t0
    for task in tasks:                                  # warm both sides
        executor.submit(_timed_chunk, task).result()
        _timed_chunk(task)
    sums = {"in_process": [], "one_worker": []}
    for _ in range(repeats):
        sums["in_process"].append(np.sum([_timed_chunk(t)[:2] for t in tasks], axis=0))
        futures = [executor.submit(_timed_chunk, t) for t in tasks]
        sums["one_worker"].append(np.sum([f.result()[:2] for f in futures], axis=0))
    executor.shutdown()
    out = {k: {"wall_s": float(np.median([v[0] for v in vals])),
               "cpu_s": float(np.median([v[1] for v in vals]))} for k, vals in sums.items()}
    out["worker_cpu_over_in_process"] = out["one_worker"]["cpu_s"] / out["in_process"]["cpu_s"]
    result = run_chunk(*tasks[0])
    out.update(chunks=len(tasks), task_bytes=len(pickle.dumps(tasks[0], protocol=5)),
               result_bytes=len(pickle.dumps(result, protocol=5)),
               fresh_worker_first_chunk_s=first)
    return out


def _timed_chunk(task):
    """(wall s, CPU s) of ``run_chunk(*task)`` where it runs."""
    from vibroimpact.sweep.backends import run_chunk

    c0, w0 = time.process_time(), time.perf_counter()
    run_chunk(*task)
    return time.perf_counter() - w0, time.process_time() - c0


def kernel_only(spec):
    """prepare + run for every point in a plain loop (no reduction, no sweep machinery)."""
    t0 = time.perf_counter()
    for pid in range(spec.n_points):
        scene = sw.point_scene(spec, pid)
        model = prepare(scene)
        omega = scene.forcing.omega
        period = 2 * math.pi / omega
        times = sw.strobe_times(omega, spec.transient_periods, spec.record_periods)
        run(model, scene, (spec.transient_periods + spec.record_periods) * period,
            t_record=spec.transient_periods * period, sample_times=times,
            energy_audit=False)                       # as the sweep runs its points
    return time.perf_counter() - t0


def single_simulation(periods=250, repeats=5):
    scene = vibroimpact.load_scene(os.path.join(ROOT, "src", "vibroimpact", "examples", "bench_forced.toml"))
    model = prepare(scene)
    t_end = periods * 2 * math.pi / scene.forcing.omega
    run(model, scene, t_end)
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = run(prepare(scene), scene, t_end)
        walls.append(time.perf_counter() - t0)
    wall = statistics.median(walls)
    out = {"scene": "examples/bench_forced.toml", "periods": periods, "wall_s": wall,
           "periods_per_s": periods / wall, "impacts": res.impacts_total, "status": res.status_name}
    core = os.path.join(HERE, "results", "vs_scipy.json")
    if os.path.exists(core):
        with open(core) as fh:
            data = json.load(fh)
        per = data.get("methods", {}).get("vibroimpact engine", {}).get("wall_s_per_period_median")
        if per:
            out["core_benchmark_periods_per_s"] = 1.0 / per
            out["core_benchmark_file"] = "benchmarks/results/vs_scipy.json"
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1000)
    ap.add_argument("--transient", type=int, default=200)
    ap.add_argument("--record", type=int, default=50)
    ap.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=os.path.join(HERE, "results", "sweep_throughput.json"))
    args = ap.parse_args(argv)

    spec = make_spec(args.points, args.transient, args.record)
    periods = args.points * (args.transient + args.record)
    load_start = os.getloadavg()
    warm = make_spec(16, 5, 5)
    for jobs in args.jobs:                         # compile, start and warm the workers
        sw.run_sweep(warm, jobs=jobs)
    results = {}
    for r in range(args.repeats):
        for jobs in (args.jobs if r % 2 == 0 else args.jobs[::-1]):   # alternate the order
            c0 = cpu_seconds(jobs > 1)
            p0 = time.process_time()
            t0 = time.perf_counter()
            ds = sw.run_sweep(spec, jobs=jobs)
            wall = time.perf_counter() - t0
            parent = time.process_time() - p0
            cpu = cpu_seconds(jobs > 1) - c0
            entry = results.setdefault(jobs, {"wall_s_samples": [], "point_s_sum_samples": [],
                                              "memory_mb_samples": []})
            entry["wall_s_samples"].append(wall)
            entry.setdefault("cpu_s_samples", []).append(cpu)
            entry.setdefault("parent_cpu_s_samples", []).append(parent)
            entry["point_s_sum_samples"].append(float(ds.wall_time.sum()))
            statuses = ds.attrs["statuses"]
    # memory in separate, untimed runs: the sampler reads /proc/*/smaps every 20 ms, which
    # cost the parent ~0.3 s of CPU per 2-job sweep -- taken from the workers on 2 cores
    for jobs in args.jobs:
        with PeakMemory(children=jobs > 1) as mem:
            sw.run_sweep(spec, jobs=jobs)
        results[jobs]["memory_mb_samples"].append(mem.mb())
    base = statistics.median(results[args.jobs[0]]["wall_s_samples"])
    for jobs, e in results.items():
        e["wall_s"] = statistics.median(e["wall_s_samples"])
        e["wall_s_min"] = min(e["wall_s_samples"])
        e["point_s_sum"] = statistics.median(e["point_s_sum_samples"])
        e["cpu_s"] = statistics.median(e["cpu_s_samples"])
        e["parent_cpu_s"] = statistics.median(e["parent_cpu_s_samples"])
        for key in ("rss_self", "pss_self", "rss_total", "pss_total"):
            e[f"peak_{key}_mb"] = max(m[key] for m in e["memory_mb_samples"])
        e["speedup"] = base / e["wall_s"]
        e["speedup_of_minima"] = min(results[args.jobs[0]]["wall_s_samples"]) / e["wall_s_min"]
        e["periods_per_s_per_core"] = periods / e["wall_s"] / jobs
        e["overhead_and_idle_s"] = e["wall_s"] * jobs - e["point_s_sum"]
    diagnosis = diagnose(spec, args.repeats)
    k_only = kernel_only(spec)
    single = single_simulation()
    report = {
        "benchmark": "sweep_throughput",
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count(),
                    "loadavg_at_start": load_start, "loadavg_at_end": os.getloadavg()},
        "diagnosis": diagnosis,
        "versions": {"vibroimpact": vibroimpact.__version__, "python": platform.python_version(),
                     "numpy": np.__version__},
        "problem": {"points": args.points, "transient_periods": args.transient,
                    "record_periods": args.record, "modes": spec.base.beam.modes,
                    "damping": spec.base.beam.damping, "continuation": "none",
                    "omega_over_pi2": [0.5, 3.0], "forcing_periods_total": periods,
                    "statuses": statuses},
        "memory_method": "psutil memory_full_info every 20 ms: peak RSS and PSS of this process "
                         "(self) and of this process + its children (total; children counted "
                         "only for jobs > 1: with jobs = 1 the idle workers of the warm pool "
                         "do no work); ru_maxrss_self_mb: getrusage(RUSAGE_SELF)",
        "ru_maxrss_self_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "jobs": {str(k): v for k, v in results.items()},
        "kernel_only_s": k_only,
        "kernel_only_periods_per_s": periods / k_only,
        "single_simulation": single,
        "targets": {"wall_s_2_jobs": 4.0, "speedup_2_jobs": 1.8, "peak_rss_mb": 500},
    }
    print(f"sweep_throughput: {args.points} omega values x ({args.transient} + {args.record}) periods, "
          f"4 modes, continuation none, warm; 1 and 2 jobs interleaved, median of {args.repeats}; "
          f"load avg (1, 5, 15 min) at start {load_start}, at end {os.getloadavg()} on "
          f"{os.cpu_count()} cores")
    print(f"{'jobs':>4} {'wall s':>8} {'speedup':>8} {'min s':>7} {'speedup':>8} {'periods/s/core':>15} {'points sum s':>13} "
          f"{'CPU s':>7} {'parent CPU s':>13} {'overhead+idle s':>16} {'PSS MB':>7} {'RSS MB':>7}")
    for jobs, e in results.items():
        print(f"{jobs:>4} {e['wall_s']:>8.3f} {e['speedup']:>8.2f} {e['wall_s_min']:>7.3f} "
              f"{e['speedup_of_minima']:>8.2f} {e['periods_per_s_per_core']:>15.0f} "
              f"{e['point_s_sum']:>13.3f} {e['cpu_s']:>7.2f} {e['parent_cpu_s']:>13.3f} "
              f"{e['overhead_and_idle_s']:>16.3f} "
              f"{e['peak_pss_total_mb']:>7.0f} {e['peak_rss_total_mb']:>7.0f}")
    d = diagnosis
    print(f"diagnosis, {d['chunks']} chunks through run_chunk, summed: in this process CPU "
          f"{d['in_process']['cpu_s']:.3f} s (wall {d['in_process']['wall_s']:.3f}); in one loky "
          f"worker CPU {d['one_worker']['cpu_s']:.3f} s (wall {d['one_worker']['wall_s']:.3f}): "
          f"x{d['worker_cpu_over_in_process']:.3f}; pickled task {d['task_bytes']} B, result "
          f"{d['result_bytes']} B; first chunk in a fresh worker (its start, imports and kernels from the cache) {d['fresh_worker_first_chunk_s']:.3f} s")
    print(f"kernel only (prepare + run, plain loop, 1 core): {k_only:.3f} s = "
          f"{periods / k_only:.0f} periods/s")
    line = (f"single simulation ({single['scene']}, {single['periods']} periods): "
            f"{single['periods_per_s']:.0f} periods/s")
    if "core_benchmark_periods_per_s" in single:
        line += f"; core benchmark file: {single['core_benchmark_periods_per_s']:.0f} periods/s"
    print(line)
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(report, fh, indent=1)
    print(f"wrote {os.path.relpath(args.out)}")


if __name__ == "__main__":
    main()
