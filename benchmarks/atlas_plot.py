"""How long the 2-D atlas (``plot.bifurcation.bifurcation_2d``) takes at 1e6 points, and how
large its files are.

    PYTHONPATH=src python benchmarks/atlas_plot.py [--n 1000] [--repeats 3]

A synthetic n x n bifurcation dataset (forcing.omega x forcing.amplitude, 8 recorded periods,
stability variables on): regions of 1/0, 1/1, 1/2, 2/4 and 3/6 orbits, chaos and no-period
points, with 5 % of the points scattered at random over 14 rarer p/n orbits, failed and
not-run points.  Timed, each the median over ``--repeats``: ``orbit_types`` alone, the
figure (``figure_of``: classification and drawing, no rendering), and the whole
``plot_dataset`` to PNG (200 dpi) and to vector PDF, on a uniform grid (an image) and on a
non-uniform one (geometric amplitudes: a mesh of cells).  Results go to
benchmarks/results/atlas_plot.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import xarray as xr

from vibroimpact.io import cf_flags
from vibroimpact.plot import figure_of, plot_dataset
from vibroimpact.plot.bifurcation import orbit_types
from vibroimpact.sweep import STATUS_NAMES

ROOT = Path(__file__).resolve().parents[1]
PI2 = np.pi ** 2


def synthetic(n: int, uniform: bool, seed: int = 0) -> xr.Dataset:
    """An n x n atlas-like dataset (see the module docstring)."""
    rng = np.random.default_rng(seed)
    omega = np.linspace(0.5, 2.0, n) * PI2
    amplitude = np.linspace(1.0, 150.0, n) if uniform else np.geomspace(1.0, 150.0, n)
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="ij")
    region = (np.floor(6 * x + 2 * np.sin(7 * y)).astype(int) % 7) * (y > 0.3 * (1 - x))
    period = np.array([1, 1, 1, 2, 3, 0, 0])[region]
    impacts = np.array([0, 1, 2, 4, 6, -1, -1])[region]
    lyapunov = np.where(region == 5, 0.3, -0.2)
    status = np.zeros((n, n), dtype=int)
    rare = rng.random((n, n)) < 0.05
    period[rare] = rng.integers(1, 8, rare.sum())
    impacts[rare] = period[rare] + rng.integers(1, 3, rare.sum())
    status[rare & (rng.random((n, n)) < 0.1)] = 2                   # max_impacts
    status[rare & (rng.random((n, n)) < 0.1)] = -3                  # not_run
    recorded = np.where(impacts[..., None] > 0, 1.0, 0.0) * np.ones(8)
    dims = ("omega", "amplitude")
    ds = xr.Dataset(
        {"orbit_period": (dims, period.astype(np.int16)),
         "orbit_impacts": (dims, impacts.astype(np.int32)),
         "status": cf_flags(dims, status, "simulation status", STATUS_NAMES),
         "lyapunov_max": (dims, lyapunov), "impacts": (dims + ("period",), recorded)},
        coords={"omega": omega, "omega_ratio": ("omega", omega / PI2), "amplitude": amplitude,
                "period": np.arange(300, 308)},
        attrs=dict(kind="bifurcation", parameter="forcing.omega", parameter2="forcing.amplitude",
                   continuation="up", transient_periods=300, record_periods=8, max_period=4,
                   tolerance=1e-6, obstacle_law="impulse", obstacle_restitution=0.8,
                   beam_damping=0.02, beam_modes=4, obstacle_x=0.5, forcing_x=0.5))
    return ds


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def figure_only(ds):
    import matplotlib.pyplot as plt

    fig, _ = figure_of(ds)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="points per axis (default 1000)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "atlas_plot.json"))
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for uniform in (True, False):
            ds = synthetic(args.n, uniform)
            row = {"grid": "uniform (image)" if uniform else "non-uniform (mesh)",
                   "points": args.n ** 2,
                   "orbit_types_s": median_time(lambda: orbit_types(ds), args.repeats),
                   "figure_s": median_time(lambda: figure_only(ds), args.repeats)}
            for ext in ("png", "pdf"):
                path = os.path.join(tmp, f"atlas.{ext}")
                row[f"{ext}_s"] = median_time(lambda: plot_dataset(ds, path, dpi=200),
                                              args.repeats)
                row[f"{ext}_kB"] = os.path.getsize(path) / 1e3
            rows.append(row)
    head = f"{'grid':<20} {'points':>8} {'classify':>9} {'figure':>8} {'PNG':>7} {'PNG kB':>8} " \
           f"{'PDF':>7} {'PDF kB':>8}"
    print(head)
    for r in rows:
        print(f"{r['grid']:<20} {r['points']:>8} {r['orbit_types_s']:>8.2f}s "
              f"{r['figure_s']:>7.2f}s {r['png_s']:>6.2f}s {r['png_kB']:>8.0f} "
              f"{r['pdf_s']:>6.2f}s {r['pdf_kB']:>8.0f}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"machine": platform.platform(), "cpus": os.cpu_count(),
                                          "repeats": args.repeats, "rows": rows}, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
