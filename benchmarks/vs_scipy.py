"""Benchmark: the vibroimpact engine against what users would otherwise write.

One forced vibro-impact problem (dimensionless), solved three ways:

* **Peer A, "what users write today"**: ``scipy.integrate.solve_ivp`` (RK45, rtol = atol = 1e-9)
  with a terminal event on the gap, restarted after every impact with the mapped state.
* **Peer B, "the fastest peer a performance-minded user would pick"**: CyRK's ``nbsolve2_ivp``
  (DOP853, rtol = atol = 1e-9, numba ``cfunc`` right-hand side) called from an ``@njit`` driver
  that does its own event handling (sign test of g at the output steps, safeguarded Newton on
  CyRK's dense output).  ``nbsolve2_ivp`` has no event support (CyRK 0.20: the wrapper passes
  ``events_ptr = 0``), so this is the only way.
* **The engine**: ``vibroimpact.simulate(scene)`` with the solver's defaults (energy audit on),
  the path users get; also with ``solver.energy_audit = false`` for reference.

Problem: pinned-pinned beam, N = 4 modes, phi_j(x) = sqrt(2) sin(j pi x), omega_j = (j pi)^2,
undamped; flight eta_j'' + omega_j^2 eta_j = phi_j(x_f) F sin(Omega t), F = 72, x_f = 0.5,
Omega = 1.63 pi^2, from rest.  Stop at x_i = 0.5, gap g = sum_j phi_j(x_i) eta_j - 1, impact
when g reaches 0 from below; impulse law, R = 0.8: eta'+ = eta'- - (1 + R) (v-/U) phi(x_i),
U = sum phi_j(x_i)^2, v- = sum phi_j(x_i) eta_j'-.

Usage::

    PYTHONPATH=src python benchmarks/vs_scipy.py [--periods P] [--repeats K]
                                                 [--out benchmarks/results/vs_scipy.json]
                                                 [--peers-only] [--no-cold]

Timings are warm (compilation excluded; each method is run once before timing), repeated K
times with the methods interleaved in each repeat (rotating order) so that the noise of a shared
machine hits all of them alike; medians are reported, and ratios both as ratio of medians and
as the median of the per-repeat ratios measured side by side.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy
from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SCENE = ROOT / "src" / "vibroimpact" / "examples" / "bench_forced.toml"
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "vs_scipy.json"

# --------------------------------------------------------------------------- the problem

N = 4
J = np.arange(1, N + 1)
OMEGA = (J * np.pi) ** 2            # natural frequencies omega_j = (j pi)^2
OMEGA2 = OMEGA ** 2
F_AMP = 72.0
X_F = 0.5
X_I = 0.5
FORCING_OMEGA = 1.63 * np.pi ** 2
R = 0.8
PHI_F = np.sqrt(2.0) * np.sin(J * np.pi * X_F)
PHI_I = np.sqrt(2.0) * np.sin(J * np.pi * X_I)
U = float(PHI_I @ PHI_I)
PERIOD = 2.0 * np.pi / FORCING_OMEGA
Y0 = np.zeros(2 * N)                # from rest


def impact_map(y):
    """Impulse CoR law on the state y = (eta, eta'); positions unchanged."""
    y = np.array(y, dtype=np.float64)
    v_minus = PHI_I @ y[N:]
    y[N:] -= (1.0 + R) * (v_minus / U) * PHI_I
    return y


# --------------------------------------------------------------------------- peer A: scipy loop

# First-order form y' = A y + b sin(Omega t): one small mat-vec, no Python loop over modes.
_A = np.zeros((2 * N, 2 * N))
_A[:N, N:] = np.eye(N)
_A[N:, :N] = -np.diag(OMEGA2)
_B = np.concatenate([np.zeros(N), PHI_F * F_AMP])
_G = np.concatenate([PHI_I, np.zeros(N)])   # g(y) = _G @ y - 1


def _rhs(t, y):
    return _A @ y + _B * math.sin(FORCING_OMEGA * t)


def _gap(t, y):
    return _G @ y - 1.0


_gap.terminal = True
_gap.direction = 1.0


def scipy_loop(t_end, method="RK45", rtol=1e-9, atol=1e-9):
    """solve_ivp with a terminal gap event, restarted from the mapped state after each impact.

    Restart choice: we restart at (t*, map(y(t*))) with the very same event (direction +1) and
    no "dead time" or offset.  After the map g(t*) is ~0 (|g| ~ 1e-16, either sign) and
    dg/dt = -R v- < 0, so g leaves zero downwards.  solve_ivp only reports an up-crossing when
    g(step start) <= 0 and g(step end) >= 0, which a trajectory moving away from the stop never
    gives, so the impact just handled is not re-detected.  A dead time (ignore events for dt
    after a restart) or a shifted gap would cost accuracy (it can skip a genuine fast re-impact)
    for no speed gain, so we do not use one.  Nothing else is added to the loop: no dense
    output, no t_eval, default first-step selection, vectorised RHS.
    """
    t = 0.0
    y = Y0.copy()
    impacts = []
    nfev = 0
    while t < t_end:
        sol = solve_ivp(_rhs, (t, t_end), y, method=method, rtol=rtol, atol=atol, events=_gap)
        nfev += sol.nfev
        if sol.status == 1:                      # terminal event
            t = float(sol.t_events[0][0])
            y = impact_map(sol.y_events[0][0])
            impacts.append(t)
        elif sol.status == 0:                    # reached t_end
            break
        else:
            raise RuntimeError(f"solve_ivp failed at t = {t}: {sol.message}")
    return np.array(impacts), {"nfev": int(nfev)}


# --------------------------------------------------------------------------- peer B: CyRK

_cyrk = {}


def build_cyrk():
    """Compile peer B (cfunc RHS + njit driver); returns the callable and compile time [s]."""
    if _cyrk:
        return _cyrk["run"], _cyrk
    t0 = time.perf_counter()
    import numba as nb
    import CyRK
    from CyRK import cyjit, nbsolve2_ivp
    t_import = time.perf_counter() - t0

    n = N

    @cyjit
    def rhs(dy, t, y, a):
        # a = [Omega, phi_j(x_f) F (n values), omega_j^2 (n values)]
        s = math.sin(a[0] * t)
        for k in range(n):
            dy[k] = y[n + k]
            dy[n + k] = a[1 + k] * s - a[1 + n + k] * y[k]

    @nb.njit
    def gap_at(yy, i, phi_i):
        g = -1.0
        for k in range(n):
            g += phi_i[k] * yy[k, i]
        return g

    @nb.njit
    def driver(addr, y0, t_end, window, args, phi_i, restitution, unit_v, rtol, atol):
        # Events, since nbsolve2_ivp has none: integrate windows of length `window`
        # (dense_output=True); sign test of g at the solver's accepted steps; on the first
        # up-crossing g(t_{k-1}) < 0 <= g(t_k), solve g(t) = 0 on [t_{k-1}, t_k] with Newton
        # on the dense output (dg/dt = phi . eta' is read from the same interpolant),
        # safeguarded by the bracket (bisection fallback), to |dt| <= 4 eps t; take the state
        # from the dense output there, apply the map, restart.  A window without a crossing is
        # continued from its end state with the last full step size as first_step.
        y = y0.copy()
        t = 0.0
        h = 0.0
        cap = 1024
        imp = np.empty(cap)
        n_imp = 0
        n_steps = 0
        n_solves = 0
        n_root = 0
        status = 0
        while t_end - t > 1e-14 * max(1.0, t_end):
            t_stop = min(t + window, t_end)
            if h > 0.49 * (t_stop - t):          # CyRK rejects first_step > span / 2
                h = 0.0                           # 0 = its own initial-step selection
            sol = nbsolve2_ivp(addr, (t, t_stop), y, method="DOP853", dense_output=True,
                               args=args, rtol=rtol, atol=atol, first_step=h)
            n_solves += 1
            if not sol.success:
                status = sol.status
                sol.free()
                break
            tt = sol.t
            yy = sol.y
            m = tt.size
            n_steps += m - 1
            found = -1
            g_prev = gap_at(yy, 0, phi_i)
            for i in range(1, m):
                g = gap_at(yy, i, phi_i)
                if g_prev < 0.0 and g >= 0.0:
                    found = i
                    break
                g_prev = g
            if found < 0:
                for k in range(2 * n):
                    y[k] = yy[k, m - 1]
                t = tt[m - 1]
                h = tt[m - 2] - tt[m - 3] if m >= 3 else 0.0
                sol.free()
                continue
            a = tt[found - 1]
            b = tt[found]
            x = b
            for _ in range(100):
                n_root += 1
                ye = sol.call(x)
                g = -1.0
                dg = 0.0
                for k in range(n):
                    g += phi_i[k] * ye[k, 0]
                    dg += phi_i[k] * ye[n + k, 0]
                if g == 0.0:
                    break
                if g < 0.0:
                    a = x
                else:
                    b = x
                xn = x - g / dg if dg != 0.0 else 0.5 * (a + b)
                if not (a < xn < b):
                    xn = 0.5 * (a + b)
                done = abs(xn - x) <= 4.0 * 2.220446049250313e-16 * abs(x) or b - a <= 0.0
                x = xn
                if done:
                    break
            ye = sol.call(x)
            v = 0.0
            for k in range(n):
                v += phi_i[k] * ye[n + k, 0]
            for k in range(2 * n):
                y[k] = ye[k, 0]
            for k in range(n):
                y[n + k] -= (1.0 + restitution) * (v / unit_v) * phi_i[k]
            h = tt[found] - tt[found - 1]
            sol.free()
            if n_imp == cap:
                new = np.empty(2 * cap)
                new[:cap] = imp
                imp = new
                cap *= 2
            imp[n_imp] = x
            n_imp += 1
            t = x
        return imp[:n_imp].copy(), n_steps, n_solves, n_root, status

    args = np.concatenate([[FORCING_OMEGA], PHI_F * F_AMP, OMEGA2]).astype(np.float64)
    addr = rhs.address
    phi_i = PHI_I.astype(np.float64)

    def run(t_end, window_periods=0.15, rtol=1e-9, atol=1e-9):
        imp, n_steps, n_solves, n_root, status = driver(
            addr, Y0, float(t_end), float(window_periods * PERIOD), args, phi_i, R, U,
            rtol, atol)
        if status != 0:
            raise RuntimeError(f"CyRK nbsolve2_ivp failed (status {status})")
        return imp, {"steps": int(n_steps), "solves": int(n_solves),
                     "root_evaluations": int(n_root)}

    t1 = time.perf_counter()
    run(0.5 * PERIOD)                             # compile driver + nbsolve2_ivp + jitclass
    t_compile = time.perf_counter() - t1
    _cyrk.update(run=run, version=CyRK.__version__, import_s=t_import, first_call_s=t_compile)
    return run, _cyrk


# --------------------------------------------------------------------------- the engine


def engine_available():
    try:
        import vibroimpact  # noqa: F401
        from vibroimpact.scene import with_value  # noqa: F401
        return callable(getattr(vibroimpact, "simulate", None))
    except Exception:               # noqa: BLE001 -- anything: the engine is not ready
        return False


def build_engine(scene_path, energy_audit=None):
    """``run(t_end)`` of ``simulate`` on the scene as given (the default path: the scene file
    leaves the solver at its defaults), or with ``solver.energy_audit`` set."""
    import vibroimpact
    from vibroimpact.scene import with_value

    base = vibroimpact.load_scene(str(scene_path))
    if energy_audit is not None:
        base = with_value(base, "solver.energy_audit", bool(energy_audit))

    def run(t_end):
        ds = vibroimpact.simulate(with_value(base, "solver.t_end", float(t_end)))
        info = {k: ds.attrs[k] for k in ("status", "method", "steps", "root_iterations",
                                         "dropped_modes", "vibroimpact_version")
                if k in ds.attrs}
        if info.get("status", "ok") != "ok":
            raise RuntimeError(f"engine run ended with status {info['status']!r}: "
                               f"{ds.attrs.get('status_message', '')}")
        return np.asarray(ds["impact_time"].values, dtype=np.float64), info

    return run


_COLD_SNIPPET = r"""
import json, sys, time
t0 = time.perf_counter()
import vibroimpact
from vibroimpact.scene import with_value
t1 = time.perf_counter()
scene = with_value(vibroimpact.load_scene(sys.argv[1]), "solver.t_end", float(sys.argv[2]))
t2 = time.perf_counter()
ds = vibroimpact.simulate(scene)
t3 = time.perf_counter()
ds = vibroimpact.simulate(scene)
t4 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "load_scene_s": t2 - t1, "first_simulate_s": t3 - t2,
                  "second_simulate_s": t4 - t3, "impacts": int(ds.sizes["impact"])}))
"""


def engine_cold(scene_path, t_end, isolate_cache=True):
    """Two fresh processes: the first compiles (empty numba cache), the second loads the cache.

    With ``isolate_cache`` both use a new, empty NUMBA_CACHE_DIR, so process 1 really compiles
    whatever the state of the working tree's __pycache__.
    """
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(ROOT / "src")] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    tmp = tempfile.mkdtemp(prefix="vibroimpact-numba-cache-") if isolate_cache else None
    if tmp:
        env["NUMBA_CACHE_DIR"] = tmp
    out = []
    try:
        for label in ("process_1_compile", "process_2_cache"):
            t0 = time.perf_counter()
            p = subprocess.run([sys.executable, "-c", _COLD_SNIPPET, str(scene_path), repr(t_end)],
                               env=env, capture_output=True, text=True, cwd=str(ROOT))
            wall = time.perf_counter() - t0
            if p.returncode != 0:
                raise RuntimeError(f"engine cold run failed:\n{p.stderr[-2000:]}")
            rec = json.loads(p.stdout.strip().splitlines()[-1])
            rec["process_wall_s"] = wall
            rec["label"] = label
            out.append(rec)
    finally:
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)
    return {"isolated_numba_cache_dir": bool(tmp), "runs": out}


# --------------------------------------------------------------------------- helpers


def time_call(fn, min_time=0.2, max_inner=1000):
    """Mean wall time of fn() over an inner loop lasting at least ``min_time`` s."""
    n = 0
    t0 = time.perf_counter()
    while True:
        fn()
        n += 1
        el = time.perf_counter() - t0
        if el >= min_time or n >= max_inner:
            return el / n


def compare(times, ref, horizon):
    """max |dt| over the first K impacts (in order) that both found before ``horizon``."""
    a = np.asarray(times)[np.asarray(times) < horizon]
    b = np.asarray(ref)[np.asarray(ref) < horizon]
    k = min(a.size, b.size)
    d = np.abs(a[:k] - b[:k])
    return {"matched": int(k), "n_method": int(a.size), "n_reference": int(b.size),
            "max_abs_dt": float(d.max()) if k else None}


def agreement_horizon(times, ref, tol=1e-6):
    """Time of the last impact up to which both sequences agree within ``tol`` (in order)."""
    k = min(len(times), len(ref))
    last = 0.0
    for i in range(k):
        if abs(times[i] - ref[i]) > tol:
            return last, i
        last = float(ref[i])
    return last, k


def fmt(x, spec):
    return "-" if x is None else format(x, spec)


# --------------------------------------------------------------------------- main


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--periods", type=float, default=100.0,
                    help="forcing periods simulated (t_end = P 2 pi / Omega); default 100")
    ap.add_argument("--repeats", type=int, default=5, help="timed repeats per method (median)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON results file")
    ap.add_argument("--peers-only", action="store_true", help="skip the engine")
    ap.add_argument("--no-cold", action="store_true",
                    help="skip the engine's fresh-process (compile / cache-load) timing")
    ap.add_argument("--scene", type=Path, default=DEFAULT_SCENE, help="engine scene file")
    ap.add_argument("--engine-periods", type=float, default=1000.0,
                    help="also time the engine over this many periods, so that its fixed "
                         "per-call cost (scene checks, Dataset) is amortised; default 1000")
    ap.add_argument("--compare-periods", type=float, default=5.0,
                    help="horizon (forcing periods) for the impact-time comparison; default 5")
    ap.add_argument("--cyrk-window", type=float, default=0.15,
                    help="CyRK integration window, in forcing periods (default 0.15; "
                         "0.1-0.2 is the fastest on this problem)")
    ap.add_argument("--cyrk-window-sweep", action="store_true",
                    help="also time CyRK over several window lengths (how the default was chosen)")
    ap.add_argument("--skip-cyrk", action="store_true", help="skip peer B (CyRK)")
    opts = ap.parse_args(argv)

    t_end = opts.periods * PERIOD
    horizon = opts.compare_periods * PERIOD
    methods = {}          # name -> callable() -> (impacts, info)
    meta = {}

    print(f"problem: N={N}, F={F_AMP}, Omega=1.63 pi^2, R={R}; t_end = {opts.periods:g} periods "
          f"= {t_end:.6g}; repeats = {opts.repeats}", flush=True)

    methods["scipy RK45 loop"] = lambda: scipy_loop(t_end)
    meta["scipy RK45 loop"] = {"description": "solve_ivp RK45 rtol=atol=1e-9, terminal event, "
                                              "restart after each impact"}

    if not opts.skip_cyrk:
        try:
            cy_run, cy_info = build_cyrk()
            w = opts.cyrk_window
            methods["CyRK nbsolve2_ivp DOP853"] = lambda: cy_run(t_end, window_periods=w)
            meta["CyRK nbsolve2_ivp DOP853"] = {
                "description": "CyRK nbsolve2_ivp DOP853 rtol=atol=1e-9, cfunc RHS, njit driver, "
                               "sign test at steps + safeguarded Newton on dense output",
                "cyrk_version": cy_info["version"], "window_periods": w,
                "import_s": cy_info["import_s"],
                "first_call_compile_s": cy_info["first_call_s"]}
            print(f"CyRK {cy_info['version']}: import {cy_info['import_s']:.2f} s, "
                  f"first call (numba compile) {cy_info['first_call_s']:.2f} s", flush=True)
        except ImportError as exc:
            print(f"CyRK not installed ({exc}); peer B skipped "
                  "(pip install CyRK, or the project's [bench] extra)", flush=True)

    engine_ok = False
    periods_of = {}                               # horizon of each method, if not --periods
    if not opts.peers_only:
        if engine_available():
            try:
                eng_run = build_engine(opts.scene)
                t0 = time.perf_counter()
                eng_run(t_end)                    # first in-process call (compile or cache)
                first = time.perf_counter() - t0
            except Exception as exc:              # noqa: BLE001 -- engine still being written
                print(f"engine failed ({type(exc).__name__}: {exc}); engine skipped", flush=True)
            else:
                methods["vibroimpact engine"] = lambda: eng_run(t_end)
                meta["vibroimpact engine"] = {"description": "vibroimpact.simulate(scene), "
                                                             f"scene {opts.scene.name}",
                                              "first_in_process_call_s": first}
                long_name = f"vibroimpact engine, {opts.engine_periods:g} periods"
                long_t_end = opts.engine_periods * PERIOD
                methods[long_name] = lambda: eng_run(long_t_end)
                meta[long_name] = {"description": "the same call over a longer horizon"}
                periods_of[long_name] = opts.engine_periods
                quiet_run = build_engine(opts.scene, energy_audit=False)
                quiet_run(t_end)
                for periods in (opts.periods, opts.engine_periods):
                    name = f"engine, audit off, {periods:g} periods"
                    methods[name] = (lambda te: lambda: quiet_run(te))(periods * PERIOD)
                    meta[name] = {"description": "simulate with solver.energy_audit = false "
                                                 "(not the default)"}
                    periods_of[name] = periods
                engine_ok = True
        else:
            print("engine not importable (run with PYTHONPATH=src); engine skipped", flush=True)

    # Results (and warm-up) of each method.
    results = {}
    for name, fn in methods.items():
        imp, info = fn()
        results[name] = {"impact_times": imp, "info": info}

    # Timed repeats, interleaved, rotating the order.
    names = list(methods)
    samples = {n: [] for n in names}
    for r in range(opts.repeats):
        order = names[r % len(names):] + names[: r % len(names)]
        for name in order:
            fn = methods[name]
            min_time = 0.0 if name == "scipy RK45 loop" else 0.3
            samples[name].append(time_call(fn, min_time=min_time))
        print(f"  repeat {r + 1}/{opts.repeats}: "
              + ", ".join(f"{n} {samples[n][-1] * 1e3:.2f} ms" for n in names), flush=True)

    window_sweep = None
    if opts.cyrk_window_sweep and "CyRK nbsolve2_ivp DOP853" in methods:
        window_sweep = {}
        for w in (0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5, 1.0):
            ts = [time_call(lambda: cy_run(t_end, window_periods=w), min_time=0.3)
                  for _ in range(max(3, opts.repeats))]
            _, info = cy_run(t_end, window_periods=w)
            window_sweep[str(w)] = {"wall_s_median": float(np.median(ts)), **info}
            print(f"  CyRK window {w:5.2f} periods: {np.median(ts) * 1e3:8.3f} ms, "
                  f"{info['steps']} steps, {info['solves']} solves", flush=True)
        meta["CyRK nbsolve2_ivp DOP853"]["window_sweep"] = window_sweep

    # References for impact times.
    t0 = time.perf_counter()
    ref_tight, _ = scipy_loop(horizon, method="DOP853", rtol=1e-13, atol=1e-13)
    t_ref = time.perf_counter() - t0
    if engine_ok:
        reference_name = "vibroimpact engine"
        ref = results["vibroimpact engine"]["impact_times"]
    else:
        reference_name = "solve_ivp DOP853 rtol=atol=1e-13 (interim)"
        ref = ref_tight

    base = "scipy RK45 loop"
    med_base = float(np.median(samples[base])) / opts.periods
    table = {}
    for name in names:
        periods = periods_of.get(name, opts.periods)
        s = np.array(samples[name])
        med = float(np.median(s))
        per_rep = (np.array(samples[base]) / opts.periods) / (s / periods)
        imp = results[name]["impact_times"]
        hz, hz_i = agreement_horizon(imp, ref)
        table[name] = {
            **meta.get(name, {}),
            "wall_s_samples": s.tolist(),
            "wall_s_median": med,
            "periods": periods,
            "wall_s_per_period_median": med / periods,
            "speedup_vs_scipy_ratio_of_medians": med_base / (med / periods),
            "speedup_vs_scipy_median_of_per_repeat_ratios": float(np.median(per_rep)),
            "impacts": int(len(imp)),
            "impacts_in_horizon": int(np.sum(np.asarray(imp) < horizon)),
            "error_vs_reference": compare(imp, ref, horizon),
            "error_vs_tight_dop853": compare(imp, ref_tight, horizon),
            "error_vs_reference_full_run": compare(imp, ref, math.inf),
            "agrees_1e-6_with_reference_until_t": hz,
            "agrees_1e-6_with_reference_first_n_impacts": int(hz_i),
            "first_impacts": [float(x) for x in imp[:6]],
            "solver_info": {k: (v if isinstance(v, (int, float, str, bool)) else str(v))
                            for k, v in results[name]["info"].items()},
        }

    cold = None
    if engine_ok and not opts.no_cold:
        print("engine: timing two fresh processes (compile, then numba cache) ...", flush=True)
        cold = engine_cold(opts.scene, t_end)

    # ---- print
    print()
    print(f"t_end = {opts.periods:g} forcing periods; warm wall time, median of {opts.repeats}; "
          f"impact-time error vs {reference_name} over the first {opts.compare_periods:g} periods")
    hdr = (f"{'method':36s} {'ms/period':>11s} {'x scipy':>9s} {'(per-rep)':>9s} "
           f"{'impacts':>8s} {'matched':>8s} {'max|dt| ref':>12s} {'max|dt| 1e-13':>13s}")
    print(hdr)
    print("-" * len(hdr))
    for name, row in table.items():
        e = row["error_vs_reference"]
        e2 = row["error_vs_tight_dop853"]
        print(f"{name:36s} {row['wall_s_per_period_median'] * 1e3:11.4f} "
              f"{row['speedup_vs_scipy_ratio_of_medians']:9.1f} "
              f"{row['speedup_vs_scipy_median_of_per_repeat_ratios']:9.1f} "
              f"{row['impacts']:8d} {e['matched']:8d} {fmt(e['max_abs_dt'], '12.2e')} "
              f"{fmt(e2['max_abs_dt'], '13.2e')}")
    for name, row in table.items():
        e = row["error_vs_reference_full_run"]
        print(f"{name}: over the whole run, max |dt| = {fmt(e['max_abs_dt'], '.2e')} over "
              f"{e['matched']} matched impacts; agrees with {reference_name} to 1e-6 for the first "
              f"{row['agrees_1e-6_with_reference_first_n_impacts']} impacts "
              f"(t <= {row['agrees_1e-6_with_reference_until_t']:.4g}"
              f" = {row['agrees_1e-6_with_reference_until_t'] / PERIOD:.1f} periods)")
    print(f"(tight solve_ivp DOP853 1e-13 reference over {opts.compare_periods:g} periods: "
          f"{len(ref_tight)} impacts, {t_ref:.2f} s)")
    if "CyRK nbsolve2_ivp DOP853" in meta:
        m = meta["CyRK nbsolve2_ivp DOP853"]
        print(f"CyRK {m['cyrk_version']}: first call in process (numba compile) "
              f"{m['first_call_compile_s']:.2f} s")
    if engine_ok:
        print(f"engine: first in-process call {meta['vibroimpact engine']['first_in_process_call_s']:.3f} s")
    if cold:
        for rec in cold["runs"]:
            print(f"engine {rec['label']}: import {rec['import_s']:.2f} s, first simulate "
                  f"{rec['first_simulate_s']:.3f} s, second simulate {rec['second_simulate_s']:.4f} s, "
                  f"process wall {rec['process_wall_s']:.2f} s")

    # ---- save
    versions = {"python": platform.python_version(), "numpy": np.__version__,
                "scipy": scipy.__version__}
    try:
        import numba
        versions["numba"] = numba.__version__
    except ImportError:
        pass
    if "CyRK nbsolve2_ivp DOP853" in meta:
        versions["CyRK"] = meta["CyRK nbsolve2_ivp DOP853"]["cyrk_version"]
    payload = {
        "benchmark": "vs_scipy",
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "cpu_count": os.cpu_count()},
        "versions": versions,
        "problem": {"modes": N, "F": F_AMP, "x_f": X_F, "x_i": X_I,
                    "forcing_omega": FORCING_OMEGA, "restitution": R, "period": PERIOD,
                    "initial": "rest"},
        "periods": opts.periods, "t_end": t_end, "repeats": opts.repeats,
        "compare_periods": opts.compare_periods, "compare_horizon_t": horizon,
        "reference": reference_name,
        "tight_reference": {"method": "solve_ivp DOP853 rtol=atol=1e-13", "impacts": len(ref_tight),
                            "impact_times": [float(x) for x in ref_tight]},
        "methods": table,
        "engine_cold_start": cold,
        "notes": [
            "wall times are warm (each method run once first); medians over repeats; methods "
            "interleaved in each repeat with rotating order",
            "impact-time errors compare the first K impacts in order inside the comparison "
            "horizon only: the trajectory is sensitive at R = 0.8, so long-horizon sequences of "
            "different solvers drift apart",
        ],
    }
    opts.out.parent.mkdir(parents=True, exist_ok=True)
    opts.out.write_text(json.dumps(payload, indent=2))
    print(f"\nsaved {opts.out}")
    return payload


if __name__ == "__main__":
    main()
