"""The energy audit's cost on the default ``simulate`` path (issue 12, item 1).

Case: F = 72 at x_f = 0.5, Omega = 1.63 pi^2, R = 0.8, 4 modes, from rest, t_end = 200.
Prints the median of interleaved repeats of ``simulate`` with the audit on and off, and of
the closed-form and the Gauss-Legendre audits through ``engine.closed_form.run_closed_form``
(the kernel alone); then the same kernel comparison on other regimes (damped, chatter and
sticking, penalty contact, 9 modes), each with its energy_residual under both audits; and
the audit's cost split into a fixed part per call and a part per impact (the kernel, audit
on and off interleaved, at three run lengths of the first case, a least-squares line through
the three differences); writes benchmarks/results/audit_cost.json.

    PYTHONPATH=src python benchmarks/audit_cost.py [--repeats 15]
"""

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

import vibroimpact as vi
from vibroimpact.engine import prepare
from vibroimpact.engine.closed_form import run_closed_form
from vibroimpact.scene import scene_from_dict

T_END = 200.0
OMEGA = 1.63 * math.pi**2


def case(audit):
    return scene_from_dict({
        "beam": {"modes": 4}, "obstacle": {"x": 0.5, "law": "impulse", "restitution": 0.8},
        "forcing": {"amplitude": 72.0, "x": 0.5, "omega": OMEGA},
        "solver": {"method": "exact", "t_end": T_END, "energy_audit": audit}})


def regimes():
    """Scenes of other regimes (exact method, audit on)."""
    def scene(modes=4, damping=0.0, obstacle=None, forcing=None, t_end=20.0):
        return scene_from_dict({
            "beam": {"modes": modes, "damping": damping},
            "obstacle": {"x": 0.5, "restitution": 0.8, **(obstacle or {})},
            "forcing": {"amplitude": 72.0, "x": 0.5, "omega": OMEGA, **(forcing or {})},
            "solver": {"t_end": t_end}})
    return {
        "forced, damped 0.02": scene(damping=0.02),
        "resonant, damped 1e-9": scene(damping=1e-9, forcing={"amplitude": 5.0,
                                                             "omega": math.pi**2}),
        "chatter + sticking (push)": scene(damping=0.01, forcing={"amplitude": 200.0,
                                                                 "omega": 1.0},
                                          t_end=2 * math.pi),
        "penalty K=1e4, damped": scene(damping=0.02, obstacle={"law": "penalty",
                                                              "stiffness": 1e4}, t_end=5.0),
        "9 modes, push, x_i=0.37": scene(modes=9, damping=0.05,
                                         obstacle={"x": 0.37, "restitution": 0.0},
                                         forcing={"amplitude": 200.0, "omega": 1.0},
                                         t_end=5.0),
    }


def residual(ds, result):
    """energy_residual of the simulation ``ds`` with the work and dissipation of ``result``."""
    a = ds.attrs
    lost = a["energy_lost"] - a["energy_lost_damping"] + result.energy_damped
    work = result.work_force
    return (a["energy_final"] - a["energy_initial"] - work + lost) / max(
        a["energy_initial"], a["energy_final"], abs(work), lost)


def regime_table(repeats):
    """Kernel time with the closed-form audit, the quadrature audit and none, per regime."""
    rows = {}
    print(f"\n{'regime (kernel alone, ms)':28s} {'closed':>8s} {'quadr.':>8s} {'off':>8s} "
          f"{'closed/off':>10s} {'residual cf':>12s} {'residual GL':>12s}")
    for name, sc in regimes().items():
        model = prepare(sc)
        t_end = sc.solver.t_end
        runs = {"closed": lambda: run_closed_form(model, sc, t_end),
                "quadrature": lambda: run_closed_form(model, sc, t_end, audit_quadrature=True),
                "off": lambda: run_closed_form(model, sc, t_end, energy_audit=False)}
        med = interleaved_medians(runs, repeats)
        ds = vi.simulate(sc)
        res = {"closed": residual(ds, runs["closed"]()),
               "quadrature": residual(ds, runs["quadrature"]())}
        rows[name] = {"median_s": med, "energy_residual": res}
        print(f"{name:28s} {1e3 * med['closed']:8.3f} {1e3 * med['quadrature']:8.3f} "
              f"{1e3 * med['off']:8.3f} {med['closed'] / med['off']:10.3f} "
              f"{res['closed']:12.1e} {res['quadrature']:12.1e}")
    return rows


def per_impact(repeats, lengths=(2.0, 50.0, 200.0)):
    """The audit's extra kernel time, audit on minus off, against the impacts of the run:
    (fixed seconds per call, seconds per impact) of a line through the run lengths."""
    sc = case(True)
    model = prepare(sc)
    impacts, extra = [], []
    for t_end in lengths:
        runs = {audit: (lambda audit=audit: run_closed_form(model, sc, t_end,
                                                             energy_audit=audit))
                for audit in (True, False)}
        med = interleaved_medians(runs, repeats)
        impacts.append(int(runs[True]().impacts_total))
        extra.append(med[True] - med[False])
    per, fixed = np.polyfit(impacts, extra, 1)
    print("\naudit's extra kernel time: " + ", ".join(
        f"{1e6 * e:.1f} us over {n} impacts" for n, e in zip(impacts, extra))
        + f"; line: {1e6 * fixed:.1f} us a call + {1e9 * per:.0f} ns an impact")
    return {"impacts": impacts, "extra_s": extra, "fixed_s": float(fixed),
            "per_impact_s": float(per)}


def interleaved_medians(runs, repeats):
    """{name: median seconds} of ``repeats`` rounds, each running every one of ``runs`` in
    turn (after one untimed run each: compilation and caches)."""
    for fn in runs.values():
        fn()
    times = {name: [] for name in runs}
    for _ in range(repeats):
        for name, fn in runs.items():
            times[name].append(timed(fn)[0])
    return {name: float(np.median(t)) for name, t in times.items()}


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    on, off = case(True), case(False)
    model = prepare(on)
    runs = {
        "simulate, audit on": lambda: vi.simulate(on),
        "simulate, audit off": lambda: vi.simulate(off),
        "kernel, closed-form audit": lambda: run_closed_form(model, on, T_END),
        "kernel, Gauss-Legendre audit": lambda: run_closed_form(model, on, T_END,
                                                                audit_quadrature=True),
        "kernel, audit off": lambda: run_closed_form(model, on, T_END, energy_audit=False),
    }
    median = interleaved_medians(runs, args.repeats)
    ds = vi.simulate(on)
    periods = T_END * OMEGA / (2 * math.pi)
    print(f"case: {periods:.0f} forcing periods, {int(ds.attrs['impacts_total'])} impacts, "
          f"energy_residual {ds.attrs['energy_residual']:.2e}; median of {args.repeats} "
          "interleaved repeats")
    print(f"{'run':32s} {'ms':>8s} {'us/period':>10s}")
    for name, t in median.items():
        print(f"{name:32s} {1e3 * t:8.3f} {1e6 * t / periods:10.2f}")
    ratios = {
        "simulate audit on / off": median["simulate, audit on"] / median["simulate, audit off"],
        "kernel closed-form / off": (median["kernel, closed-form audit"]
                                     / median["kernel, audit off"]),
        "kernel Gauss-Legendre / off": (median["kernel, Gauss-Legendre audit"]
                                        / median["kernel, audit off"]),
    }
    for name, r in ratios.items():
        print(f"{name:32s} {r:8.3f}x")
    other = regime_table(max(3, args.repeats // 2))
    split = per_impact(max(11, args.repeats))
    out = Path(__file__).resolve().parent / "results" / "audit_cost.json"
    out.write_text(json.dumps({"case": {"t_end": T_END, "omega": OMEGA, "periods": periods,
                                        "impacts": int(ds.attrs["impacts_total"]),
                                        "energy_residual": float(ds.attrs["energy_residual"])},
                               "repeats": args.repeats, "median_s": median,
                               "ratios": ratios, "regimes": other,
                               "per_impact": split}, indent=2) + "\n")
    print(f"written {out}")


if __name__ == "__main__":
    main()
