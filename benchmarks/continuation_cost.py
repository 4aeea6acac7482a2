"""What continuation costs (issue 13, item 4): the default scene's period-1 branch across
[1.5, 1.8] omega_1 with its special points located.

    PYTHONPATH=src python benchmarks/continuation_cost.py [--repeats 7]

The shipped ``continuation_omega`` file (bifurcation_omega's scene: 4 modes, 1 and 3 moving,
impulse law R = 0.8, F = 72, zeta = 0.02): the brute-force run at 1.5 omega_1 that gives the
starting orbit, then the branch up through two period doublings, a Neimark-Sacker point and
the fold at 1.697 omega_1, and back down along the unstable orbit to its grazing; every
special point located.  One untimed run compiles and warms up; then the median of
``--repeats`` runs of ``run_continuation`` (and the same without the Dataset: ``follow``).

Target (issue 13): <= 2 s on 2 cores once compiled.  Results go to
benchmarks/results/continuation_cost.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from vibroimpact import examples
from vibroimpact.continuation import follow, load_continuation, run_continuation

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 2.0


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--out", type=Path,
                        default=ROOT / "benchmarks/results/continuation_cost.json")
    args = parser.parse_args(argv)
    spec = load_continuation(examples.path("continuation_omega"))
    ds = run_continuation(spec)                      # compiles, warms up
    whole, branch_only = [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        run_continuation(spec)
        whole.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        follow(spec)
        branch_only.append(time.perf_counter() - t0)
    specials = [{"kind": str(k), "omega_ratio": float(v)}
                for k, v in zip(ds.special_kind.values, ds.special_omega_ratio.values)]
    median = statistics.median(whole)
    print(f"{'continuation_omega: period-1 branch, 1.5-1.8 omega_1':<56}{'median s':>10}"
          f"{'min s':>8}")
    print(f"{'  run_continuation (start, branch, specials, Dataset)':<56}{median:>10.3f}"
          f"{min(whole):>8.3f}")
    print(f"{'  follow (no Dataset)':<56}{statistics.median(branch_only):>10.3f}"
          f"{min(branch_only):>8.3f}")
    print(f"  {ds.sizes['point']} points, {len(specials)} special points: "
          + ", ".join(f"{s['kind']} {s['omega_ratio']:.5f}" for s in specials))
    print(f"  target <= {TARGET_S:g} s: {'met' if median <= TARGET_S else 'NOT met'}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({
        "date": time.strftime("%Y-%m-%d"), "machine": platform.node(), "cpus": os.cpu_count(),
        "load_average": os.getloadavg(), "repeats": args.repeats, "median_s": median,
        "runs_s": whole, "follow_median_s": statistics.median(branch_only),
        "points": int(ds.sizes["point"]), "specials": specials, "target_s": TARGET_S,
        "end_reason": ds.attrs["end_reason"], "numpy": np.__version__}, indent=2) + "\n")


if __name__ == "__main__":
    main()
