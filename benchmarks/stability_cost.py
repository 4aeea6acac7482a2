"""What the stability analysis (issue 13, items 1-2) costs next to the simulation it analyses.

    PYTHONPATH=src python benchmarks/stability_cost.py [--repeats 15] [--points 120]

1. ``multipliers``: on a scene with 4 coupled modes (F = 72 at x_f = 0.3, stop at x_i = 0.45,
   R = 0.8, zeta = 0.02, Omega = 1.3 pi^2, settled for 100 periods), the time of the exact
   Jacobian of the p-period map (``engine.stability.tangent`` over the run's recorded
   impacts) plus its eigenvalues, against the time of simulating the same p periods
   (``engine.run``, no audit), for p = 1 and 8; median over ``--repeats`` interleaved calls
   of a batch each.  The same for a sticking orbit (``STICKING``: 3 modes, R = 0.5,
   Omega = 0.3 pi^2, settled for 200 periods: 21 chattering impacts, then held, each
   period), whose Jacobian goes through the complete-chattering limit map.
2. ``sweep``: the default bifurcation sweep (``bifurcation_omega``) on ``--points`` forcing
   frequencies, followed both ways, in-process (``jobs = 1``), with ``stability`` on and off,
   interleaved; median over ``--sweeps`` runs each (``--sweeps 0``: not measured, the
   previous result file's entry is kept).

Targets (issue 13): both ratios <= 1.5.  Results go to benchmarks/results/stability_cost.json.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import time
import tomllib
from pathlib import Path

import numpy as np

from vibroimpact import examples
from vibroimpact.engine import prepare, run
from vibroimpact.engine import stability as stab
from vibroimpact.scene import scene_from_dict
from vibroimpact.sweep import run_sweep, sweep_from_dict

ROOT = Path(__file__).resolve().parents[1]
SCENE = {"beam": {"modes": 4, "damping": 0.02},
         "obstacle": {"x": 0.45, "law": "impulse", "restitution": 0.8},
         "forcing": {"amplitude": 72.0, "x": 0.3, "omega": 1.3 * math.pi**2}}
STICKING = {"beam": {"modes": 3, "damping": 0.02},
            "obstacle": {"x": 0.45, "law": "impulse", "restitution": 0.5},
            "forcing": {"amplitude": 72.0, "x": 0.3, "omega": 0.3 * math.pi**2}}


def _batch(call, calls):
    t0 = time.perf_counter()
    for _ in range(calls):
        call()
    return (time.perf_counter() - t0) / calls


def multiplier_cost(periods: int, repeats: int, calls: int, table=None, settle=100) -> dict:
    scene = scene_from_dict(SCENE if table is None else table)
    model = prepare(scene)
    period = 2 * math.pi / scene.forcing.omega
    settled = run(model, scene, settle * period, energy_audit=False)
    eta, deta = settled.eta, settled.deta
    act = model.active
    res = run(model, scene, periods * period, eta=eta, deta=deta, energy_audit=False)

    def simulate():
        run(model, scene, periods * period, eta=eta, deta=deta, energy_audit=False)

    def multipliers():
        tan = stab.tangent(model, scene, eta[act], deta[act], 0.0, periods * period,
                           res.impacts, res.sticks)
        stab.multipliers(tan.jacobian)

    simulate(), multipliers()
    check = stab.tangent(model, scene, eta[act], deta[act], 0.0, periods * period,
                         res.impacts, res.sticks)
    if check.status != "ok":
        raise SystemExit(f"the Jacobian is not available: {check.reason}")
    sim, mul = [], []
    for _ in range(repeats):
        sim.append(_batch(simulate, calls))
        mul.append(_batch(multipliers, calls))
    return {"periods": periods, "coupled_modes": int(act.size),
            "impacts": int(res.impacts.shape[0]), "sticks": int(res.sticks.shape[0]),
            "simulate_s": statistics.median(sim),
            "multipliers_s": statistics.median(mul),
            "ratio": statistics.median(mul) / statistics.median(sim)}


def sweep_cost(points: int, sweeps: int) -> dict:
    data = tomllib.loads(Path(examples.path("bifurcation_omega")).read_text())
    data["sweep"]["num"] = points
    times = {True: [], False: []}
    for _ in range(sweeps + 1):                    # the first round warms up
        for on in (True, False):
            data["sweep"]["stability"] = on
            spec = sweep_from_dict(data, source="bifurcation_omega.toml")
            t0 = time.perf_counter()
            run_sweep(spec, jobs=1)
            times[on].append(time.perf_counter() - t0)
    on, off = statistics.median(times[True][1:]), statistics.median(times[False][1:])
    return {"points": 2 * points, "on_s": on, "off_s": off, "ratio": on / off,
            "runs_on": times[True][1:], "runs_off": times[False][1:]}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--calls", type=int, default=20)
    parser.add_argument("--points", type=int, default=120)
    parser.add_argument("--sweeps", type=int, default=3)
    parser.add_argument("--out", type=Path,
                        default=ROOT / "benchmarks/results/stability_cost.json")
    args = parser.parse_args(argv)
    rows = [multiplier_cost(p, args.repeats, args.calls) for p in (1, 8)]
    stuck = [multiplier_cost(p, args.repeats, args.calls, STICKING, 200) for p in (1, 8)]
    for title, table in (("multipliers (4 coupled modes)", rows),
                         ("sticking orbit (3 coupled modes)", stuck)):
        print(f"{title:<34}{'impacts':>8}{'sticks':>7}{'simulate ms':>13}"
              f"{'multipliers ms':>16}{'ratio':>8}")
        for r in table:
            print(f"{'  ' + str(r['periods']) + ' forcing period(s)':<34}{r['impacts']:>8}"
                  f"{r['sticks']:>7}{1e3 * r['simulate_s']:>13.3f}"
                  f"{1e3 * r['multipliers_s']:>16.3f}{r['ratio']:>8.2f}")
    if args.sweeps > 0:
        sw = sweep_cost(args.points, args.sweeps)
        print(f"{'sweep (bifurcation_omega)':<34}{'points':>8}{'off s':>20}{'on s':>16}"
              f"{'ratio':>8}")
        print(f"{'  jobs = 1':<34}{sw['points']:>8}{sw['off_s']:>20.3f}{sw['on_s']:>16.3f}"
              f"{sw['ratio']:>8.2f}")
    else:                                          # not measured: keep the previous entry
        previous = json.loads(args.out.read_text()) if args.out.exists() else {}
        sw = previous.get("sweep", {})
        sw["measured"] = sw.get("measured", previous.get("date", "unknown"))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({
        "date": time.strftime("%Y-%m-%d"), "machine": platform.node(), "cpus": os.cpu_count(),
        "scene": SCENE, "repeats": args.repeats, "calls": args.calls, "multipliers": rows,
        "sticking_scene": STICKING, "sticking": stuck, "sweep": sw, "numpy": np.__version__}, indent=2) + "\n")


if __name__ == "__main__":
    main()
