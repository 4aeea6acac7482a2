"""One-off check for the architecture refactor (issue 10): every data variable is bit-identical.

Writes the datasets of the README's commands, the paper gallery and the benchmark scenes with
whatever ``vibroimpact`` is importable, then compares two such folders variable by variable
(exact equality, NaN where NaN; wall-clock times, process ids and the attributes that hash the
version are not compared).  Not a permanent test: later issues change numbers on purpose.

    PYTHONPATH=/path/to/old/src python benchmarks/compare_outputs.py write OLD_DIR
    PYTHONPATH=src python benchmarks/compare_outputs.py write NEW_DIR
    python benchmarks/compare_outputs.py compare OLD_DIR NEW_DIR
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SWEEPS = ROOT / "src" / "vibroimpact" / "examples"
NOT_COMPARED = {"wall_time", "wall_time_median", "pid"}
ATTRIBUTES_NOT_COMPARED = {"vibroimpact_version", "version", "fingerprint", "sweep_fingerprint"}

MY_SWEEP = """\
[beam]
modes = 4
damping = 0.02
[obstacle]
restitution = 0.8
[forcing]
amplitude = 72.0
omega = 8.0
[sweep]
parameter = "obstacle.restitution"
start = 0.3
stop = 1.0
num = 60
continuation = "up"
transient_periods = 150
record_periods = 30
"""


def _cli(*args):
    from vibroimpact.cli import main

    code = main([str(a) for a in args])
    if code not in (0, None):
        raise SystemExit(f"vibroimpact {' '.join(map(str, args))} exited {code}")


def _scene_jobs():
    """(name, scene, t_end, method overrides) for the Python-API runs: every law and method."""
    import vibroimpact as vi
    from vibroimpact.scene import with_value

    forced = vi.load_scene(SWEEPS / "forced_resonance.toml")
    free = vi.load_scene(SWEEPS / "free_vibration.toml")
    bench = vi.load_scene(SWEEPS / "bench_forced.toml")
    penalty = vi.load_scene(SWEEPS / "paper" / "forced_penalty.toml")
    jobs = [
        ("bench_forced", bench, 20.0, {}),
        ("bench_forced_noaudit", bench, 20.0, {"solver.energy_audit": False}),
        ("forced_sampled", forced, 1.0, {"output.sample_dt": 0.01}),
        ("forced_damped", forced, 3.0, {"beam.damping": 0.02}),
        ("forced_scan", forced, 2.0, {"solver.dt": 0.002, "solver.method": "scan"}),
        ("forced_rk4", forced, 0.5, {"solver.dt": 2e-5, "solver.method": "rk4"}),
        ("forced_dopri5_damped", forced, 1.0, {"solver.method": "dopri5", "solver.rtol": 1e-9,
                                                "solver.atol": 1e-9, "beam.damping": 0.01}),
        ("free_offcentre", free, 3.0, {"obstacle.x": 0.3, "obstacle.restitution": 0.8}),
        ("forced_offcentre_damped", forced, 3.0, {"obstacle.x": 0.3, "forcing.x": 0.7,
                                                  "beam.damping": 0.01}),
        ("free_offcentre_hits", free, 3.0, {"obstacle.x": 0.3, "initial.displacement": [-1.5],
                                            "obstacle.restitution": 0.8}),
        ("free_collocation", vi.load_scene(SWEEPS / "paper" / "free_cp2.toml"), 3.0, {}),
        ("penalty_forced", penalty, 2.0, {}),
        ("penalty_damped_offc", penalty, 2.0, {"beam.damping": 0.01, "obstacle.x": 0.4,
                                               "obstacle.stiffness": 1e6}),
        ("penalty_dopri5", penalty, 0.5, {"solver.method": "dopri5", "solver.rtol": 1e-9,
                                          "solver.atol": 1e-9, "obstacle.stiffness": 1e6}),
        ("hertz_dopri5", penalty, 0.5, {"solver.method": "dopri5", "solver.rtol": 1e-9,
                                        "solver.atol": 1e-9, "obstacle.stiffness": 1e6,
                                        "obstacle.exponent": 1.5}),
        ("hunt_crossley_rk4", penalty, 0.3, {"solver.dt": 1e-5, "obstacle.stiffness": 1e6,
                                             "solver.method": "rk4",
                                             "obstacle.contact_damping": 0.5}),
        ("slow_push_sticking", forced, 12.0, {"forcing.amplitude": 200.0, "forcing.omega": 1.0,
                                              "obstacle.restitution": 0.8, "beam.damping": 0.0}),
        ("slow_push_sticking_dopri5", forced, 4.0, {"forcing.amplitude": 200.0,
                                                    "forcing.omega": 1.0,
                                                    "solver.method": "dopri5",
                                                    "solver.rtol": 1e-10, "solver.atol": 1e-10}),
        ("many_modes", forced, 1.0, {"beam.modes": 40}),
    ]
    out = []
    for name, scene, t_end, changes in jobs:
        for key, value in changes.items():
            scene = with_value(scene, key, value)
        out.append((name, scene, t_end))
    return out


def write(folder: Path, quick: bool, only: str | None = None):
    import vibroimpact as vi

    folder.mkdir(parents=True, exist_ok=True)
    print("vibroimpact from", vi.__file__, file=sys.stderr)
    started = time.perf_counter()
    for name, scene, t_end in _scene_jobs():
        if only is None or only in name:
            vi.simulate(scene, t_end=t_end).to_netcdf(folder / f"api_{name}.nc")
    if only is not None:
        return
    (folder / "my_sweep.toml").write_text(MY_SWEEP)
    _cli("simulate", SWEEPS / "free_vibration.toml", "-o", folder / "free.nc", "--quiet")
    _cli("simulate", SWEEPS / "forced_resonance.toml", "-o", folder / "forced.nc", "--t-end", 2,
         "--quiet")
    _cli("simulate", SWEEPS / "forced_resonance.toml", "-o", folder / "forced_dopri5.nc",
         "--t-end", 2, "--method", "dopri5", "--rtol", 1e-10, "--quiet")
    _cli("sweep", SWEEPS / "bifurcation_omega.toml", "-o", folder / "bifurcation.nc", "--jobs", 2,
         "--quiet")
    _cli("sweep", folder / "my_sweep.toml", "-o", folder / "my_sweep.nc", "--jobs", 2, "--quiet")
    _cli("sweep", SWEEPS / "work_precision.toml", "-o", folder / "wp.nc", "--jobs", 1, "--quiet")
    _cli("convergence", SWEEPS / "free_vibration.toml", "--modes", "1..12", "--jobs", 2,
         "-o", folder / "conv.nc", "--quiet")
    reproduce = ["reproduce", "-o", folder / "figs", "--quiet"]
    _cli(*(reproduce + (["--quick"] if quick else [])))
    print(f"wrote {folder} in {time.perf_counter() - started:.0f} s", file=sys.stderr)


def _same(a, b) -> bool:
    if a.shape != b.shape or a.dtype.kind != b.dtype.kind:
        return False
    if a.dtype.kind in "fc":
        return bool(np.array_equal(a, b, equal_nan=True))
    return bool(np.array_equal(a, b))


def _attribute_diffs(a, b) -> list[str]:
    """Attributes of the dataset and its variables that differ (version and fingerprints
    aside: they hash the package version)."""
    out = []
    pairs = [("", a.attrs, b.attrs)] + [(f"{name}.", a[name].attrs, b[name].attrs)
                                        for name in a.variables if name in b.variables]
    for prefix, x, y in pairs:
        for key in sorted(set(x) | set(y)):
            if key in ATTRIBUTES_NOT_COMPARED:
                continue
            u, v = x.get(key), y.get(key)
            same = (np.array_equal(np.asarray(u), np.asarray(v))
                    if isinstance(u, np.ndarray) or isinstance(v, np.ndarray) else u == v)
            if not same and not (isinstance(u, float) and isinstance(v, float)
                                 and u != u and v != v):
                out.append(f"@{prefix}{key}")
    return out


def compare(old: Path, new: Path) -> int:
    import xarray as xr

    bad = 0
    files = sorted(p.relative_to(old) for p in old.rglob("*.nc"))
    for rel in files:
        if not (new / rel).exists():
            print(f"MISSING {rel}")
            bad += 1
            continue
        with xr.open_dataset(old / rel) as a, xr.open_dataset(new / rel) as b:
            names = sorted(set(a.variables) | set(b.variables))
            diffs = []
            for name in names:
                if name in NOT_COMPARED:
                    continue
                if name not in a.variables or name not in b.variables:
                    diffs.append(f"{name} only in {'old' if name in a.variables else 'new'}")
                elif not _same(a[name].values, b[name].values):
                    diffs.append(name)
            diffs += _attribute_diffs(a, b)
            print(("DIFFER " if diffs else "same   ") + f"{rel}  ({len(names)} variables)"
                  + (": " + ", ".join(diffs) if diffs else ""))
            bad += bool(diffs)
    print(f"{len(files) - bad} of {len(files)} files bit-identical")
    return 1 if bad else 0


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    w = sub.add_parser("write")
    w.add_argument("folder", type=Path)
    w.add_argument("--quick", action="store_true", help="reproduce --quick (short horizons)")
    w.add_argument("--only", default=None, help="write only the API runs whose name has this")
    c = sub.add_parser("compare")
    c.add_argument("old", type=Path)
    c.add_argument("new", type=Path)
    args = parser.parse_args(argv)
    if args.command == "write":
        write(args.folder, args.quick, args.only)
        return 0
    return compare(args.old, args.new)


if __name__ == "__main__":
    sys.exit(main())
