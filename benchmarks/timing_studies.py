"""Timing studies: the paper's Fig. 13 (penalty vs impulse law against modes) and a
work-precision diagram (every method along a ladder of its accuracy setting).

    PYTHONPATH=src python benchmarks/timing_studies.py [--quick] [--repeats N]
                      [--out benchmarks/results/timing_studies.json]

Runs ``examples/fig13_timing.toml`` and ``examples/work_precision.toml`` with ``run_sweep(jobs=1)``
(one process: the timed runs do not compete for the two cores), writes both figures next to
the JSON (``fig13_timing.png``, ``work_precision.png``; ``--quick``: ``*_quick.*``) and prints:

- Fig. 13: wall time (median over the repeats, warm) per (law, method) at the fewest and the
  most modes, and the penalty/impulse cost ratio at the most modes for each method -- the
  paper reports 9x at 9 modes with MATLAB ode45 (rtol = atol = 1e-9); the target for
  ``exact`` is <= 1.5x.
- work-precision: per method the wall time to reach an impact-time error of 1e-8
  (``--target``), interpolated log-log between the two ladder rungs that bracket it (the
  first rung if it is already below; "not reached" if no rung is), and its ratio to the wall
  time of ``exact`` (the reference, error 0 by definition).

``--quick`` is a smoke test (modes 1 and 9, t_end = 0.5, 2 repeats), not a result.
Timings come from a shared machine: compare the columns of one run.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import os
import platform
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, "src"))

import vibroimpact  # noqa: E402
from vibroimpact import sweep as sw  # noqa: E402
from vibroimpact.plot import plot_dataset  # noqa: E402
from vibroimpact.scene import with_value  # noqa: E402

PAPER_RATIO = 9.0
"""Penalty/impulse cost ratio at 9 modes in the paper (ode45, rtol = atol = 1e-9)."""


def load(name: str, quick: bool, repeats: int | None):
    spec = sw.load_sweep(os.path.join(ROOT, "src", "vibroimpact", "examples", name))
    changes = {}
    if repeats is not None:
        changes["repeats"] = repeats
    if quick:
        law, method, modes = spec.axes
        if len(modes.values) > 2:
            modes = dataclasses.replace(modes, values=(modes.values[0], modes.values[-1]))
        base = spec.base
        if base.solver.t_end > 0.5:
            base = with_value(base, "solver.t_end", 0.5)
        changes.update(axes=(law, method, modes), base=base, repeats=min(repeats or 2, 2),
                       error_samples=min(spec.error_samples, 200))
    return dataclasses.replace(spec, **changes) if changes else spec


def sel(da, **where):
    return da.sel(where)


def time_to_reach(times, errors, target):
    """Wall time at which the ladder reaches ``target`` error (log-log interpolation), with
    a note: 'interpolated', 'first rung' (already below at the cheapest rung) or None."""
    pts = [(t, e) for t, e in zip(times, errors) if np.isfinite(t) and np.isfinite(e)]
    for j, (t, e) in enumerate(pts):
        if e <= target:
            if j == 0 or e <= 0.0:
                return t, "first rung" if j == 0 else "rung"
            t0, e0 = pts[j - 1]
            if e0 <= 0.0:
                return t, "rung"
            f = (math.log(target) - math.log(e0)) / (math.log(e) - math.log(e0))
            return math.exp(math.log(t0) + f * (math.log(t) - math.log(t0))), "interpolated"
    return None, None


def fig13_summary(ds):
    modes = [int(m) for m in ds.modes.values]
    n_lo, n_hi = min(modes), max(modes)
    wall = ds.wall_time_median.isel(setting=0)
    rows, ratios = [], {}
    for method in [str(m) for m in ds.solver.values]:
        for law in [str(v) for v in ds.law.values]:
            w = sel(wall, law=law, solver=method)
            st = sel(ds.status.isel(setting=0), law=law, solver=method)
            rows.append(dict(method=method, law=law,
                             settings=str(sel(ds.solver_settings, solver=method).values[0]),
                             wall_lo_s=float(sel(w, modes=n_lo)), wall_hi_s=float(sel(w, modes=n_hi)),
                             impacts_hi=int(sel(sel(ds.impacts.isel(setting=0), law=law, solver=method), modes=n_hi)),
                             steps_hi=int(sel(sel(ds.steps.isel(setting=0), law=law, solver=method), modes=n_hi)),
                             error_hi=float(sel(sel(ds.error.isel(setting=0), law=law, solver=method), modes=n_hi)),
                             all_ok=bool(np.all(st.values == 0))))
        if {"impulse", "penalty"} <= set(map(str, ds.law.values)):
            ratio = (sel(wall, law="penalty", solver=method) / sel(wall, law="impulse", solver=method))
            ratios[method] = {int(m): float(ratio.sel(modes=m)) for m in modes}
    return dict(modes_lo=n_lo, modes_hi=n_hi, rows=rows, penalty_over_impulse=ratios)


def wp_summary(ds, target):
    law = str(ds.law.values[0])
    n = int(ds.modes.values[0])
    out = {}
    exact_time = float(sel(ds.wall_time_median, law=law, modes=n, solver="exact").isel(setting=0))
    for method in [str(m) for m in ds.solver.values]:
        t = sel(ds.wall_time_median, law=law, modes=n, solver=method).values
        e = sel(ds.impact_time_error, law=law, modes=n, solver=method).values
        ladder = [
            dict(setting=str(sel(ds.solver_settings, solver=method).values[r]), wall_s=float(t[r]),
                 impact_time_error=float(e[r]),
                 energy_error=float(sel(ds.energy_error, law=law, modes=n, solver=method).values[r]),
                 missed_impacts=float(sel(ds.missed_impacts, law=law, modes=n, solver=method).values[r]),
                 extra_impacts=float(sel(ds.extra_impacts, law=law, modes=n, solver=method).values[r]),
                 steps=int(sel(ds.steps, law=law, modes=n, solver=method).values[r]))
            for r in range(t.size) if np.isfinite(t[r])]
        reach, how = (exact_time, "reference") if method == "exact" else time_to_reach(t, e, target)
        out[method] = dict(ladder=ladder, time_to_target_s=reach, how=how,
                           over_exact=None if reach is None else reach / exact_time)
    return dict(law=law, modes=n, target=target, exact_wall_s=exact_time, methods=out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a small smoke-test version")
    ap.add_argument("--repeats", type=int, default=None, help="override the sweep files' repeats")
    ap.add_argument("--target", type=float, default=1e-8, help="impact-time error to reach")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    suffix = "_quick" if args.quick else ""
    out = args.out or os.path.join(HERE, "results", f"timing_studies{suffix}.json")
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    fig_dir = os.path.dirname(os.path.abspath(out))
    result = dict(date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                  machine=platform.platform(), cpus=os.cpu_count(), python=platform.python_version(),
                  vibroimpact=vibroimpact.__version__, command=" ".join(sys.argv), quick=args.quick)
    for key, name in (("fig13", "fig13_timing.toml"), ("work_precision", "work_precision.toml")):
        spec = load(name, args.quick, args.repeats)
        t0 = time.perf_counter()
        ds = sw.run_sweep(spec, jobs=1)
        elapsed = time.perf_counter() - t0
        fig = plot_dataset(ds, os.path.join(fig_dir, f"{os.path.splitext(name)[0]}{suffix}.png"))
        summary = fig13_summary(ds) if key == "fig13" else wp_summary(ds, args.target)
        result[key] = dict(sweep=name, t_end=spec.base.solver.t_end, repeats=spec.repeats,
                           mode_counts=list(spec.axes[2].values), elapsed_s=elapsed, figure=fig,
                           skipped=ds.attrs["skipped"], **summary)

    f = result["fig13"]
    print(f"Fig. 13: {f['sweep']}, t_end = {f['t_end']:g}, {f['repeats']} repeats, "
          f"modes {f['mode_counts']}, {f['elapsed_s']:.0f} s")
    print(f"{'method':<34} {'law':<8} {'ms @N=' + str(f['modes_lo']):>10} "
          f"{'ms @N=' + str(f['modes_hi']):>10} {'impacts':>8} {'steps':>9} {'max|w-w_ex|':>12}")
    for r in f["rows"]:
        label = r["method"] + (f" ({r['settings']})" if r["settings"] else "")
        print(f"{label:<34} {r['law']:<8} {1e3 * r['wall_lo_s']:>10.3f} {1e3 * r['wall_hi_s']:>10.3f} "
              f"{r['impacts_hi']:>8d} {r['steps_hi']:>9d} {r['error_hi']:>12.2e}"
              + ("" if r["all_ok"] else "  (a run did not finish ok)"))
    for method, ratio in f["penalty_over_impulse"].items():
        print(f"penalty / impulse at {f['modes_hi']} modes, {method}: {ratio[f['modes_hi']]:.2f}x "
              f"(paper, ode45: {PAPER_RATIO:g}x)")
    w = result["work_precision"]
    print(f"\nwork-precision: {w['sweep']}, law {w['law']}, {w['modes']} modes, t_end = {w['t_end']:g}, "
          f"{w['repeats']} repeats, {w['elapsed_s']:.0f} s; exact {1e3 * w['exact_wall_s']:.3f} ms")
    print(f"{'method':<8} {'time to impact-time error ' + format(w['target'], 'g'):>34} {'x exact':>8}  ladder")
    for method, m in w["methods"].items():
        t = m["time_to_target_s"]
        ladder = ", ".join(f"{r['setting'] or '-'}: {1e3 * r['wall_s']:.3g} ms {r['impact_time_error']:.1e}"
                           + (f" missed {int(r['missed_impacts'])}" if r["missed_impacts"] else "")
                           + (f" extra {int(r['extra_impacts'])}" if r["extra_impacts"] else "")
                           for r in m["ladder"])
        shown = "not reached" if t is None else f"{1e3 * t:.3f} ms ({m['how']})"
        ratio = "" if m["over_exact"] is None else f"{m['over_exact']:.1f}"
        print(f"{method:<8} {shown:>34} {ratio:>8}  {ladder}")
    with open(out, "w", encoding="utf-8") as fh:
        json.dump(result, fh, indent=1, default=float)
    print(f"\nwrote {out} and the figures {result['fig13']['figure']}, {w['figure']}")


if __name__ == "__main__":
    main()
