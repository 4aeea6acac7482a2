"""Timing sweeps with per-method settings ladders, errors against exact, and their figures.

Every sweep here is tiny (one or two cases, a fraction of a forcing period to a few periods,
one or two repeats) so the file runs in seconds once the kernels are compiled.
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest
import tomllib

from vibroimpact import sweep as sw
from vibroimpact.cli import main
from vibroimpact.kernels import status as st
from vibroimpact.plot import plot_dataset
from vibroimpact.sweep import impact_errors, load_sweep, run_sweep, sweep_from_dict
import vibroimpact as vi
from vibroimpact.scene import scene_from_dict, with_value

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from naive import naive_simulate  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n"

FORCED = """\
[beam]
modes = 2

[obstacle]
x = 0.5
law = "impulse"
restitution = 1.0

[forcing]
amplitude = 72.0
x = 0.5
omega = 9.869604401089358

[solver]
t_end = 0.6
"""

# A first-mode free swing from w(x_i, 0) = -(1 + 1e-6): half a period later, at t = 1/pi,
# it would be above the stop by at most 1e-6 for only ~2.9e-4 time units (a grazing impact),
# which a scan at dt = 0.01 steps over: its sign test sees the beam below the stop at both
# ends of the step.  At dt = 1e-4 a step end falls inside the window and scan finds it.
GRAZING = """\
[beam]
modes = 1

[obstacle]
x = 0.5
law = "impulse"
restitution = 1.0

[initial]
displacement = [-1.000001]

[solver]
t_end = 0.5
"""


def spec_of(body: str, scene: str = FORCED):
    text = 'kind = "timing"\n' + scene + "\n" + body
    return sweep_from_dict(tomllib.loads(text), text=text, source="wp.toml")


LADDERS = """\
[sweep]
methods = ["exact", "scan", "dopri5"]
repeats = 1
error_samples = 50
[sweep.settings]
scan = { dt = [1e-2, 1e-3] }
dopri5 = { rtol = [1e-4, 1e-7, 1e-10], atol = 1e-14 }
"""


# --------------------------------------------------------------------------- the spec


def test_ladders_parse_into_the_setting_dimension():
    spec = spec_of(LADDERS)
    assert spec.n_settings == 3
    s = dict(spec.settings)
    assert s["scan"].key == "dt" and s["scan"].values == (1e-2, 1e-3)
    assert s["dopri5"].key == "rtol" and dict(s["dopri5"].fixed) == {"atol": 1e-14}
    assert "exact" not in s
    sc = sw.timing_scene(spec, "impulse", 2, "dopri5", 2)
    assert sc.solver.rtol == 1e-10 and sc.solver.atol == 1e-14 and sc.solver.method == "dopri5"
    assert sw.timing_scene(spec, "impulse", 2, "scan", 1).solver.dt == 1e-3
    # without ladders: one setting; scalar overrides still apply
    one = spec_of('[sweep]\nmethods = ["exact", "scan"]\n[sweep.settings]\nscan = { dt = 1e-3 }\n')
    assert one.n_settings == 1 and sw.timing_scene(one, "impulse", 2, "scan").solver.dt == 1e-3


BAD = [
    ('[sweep]\n[sweep.settings]\ndopri6 = { rtol = 1e-6 }\n',
     ["sweep.settings.dopri6", "unknown method", "did you mean 'dopri5'"]),
    ('[sweep]\nmethods = ["exact"]\n[sweep.settings]\nscan = { dt = 1e-3 }\n',
     ["sweep.settings.scan", "not in sweep.methods"]),
    ('[sweep]\nmethods = ["exact", "dopri5"]\n[sweep.settings]\ndopri5 = { rtoll = 1e-6 }\n',
     ["sweep.settings.dopri5.rtoll", "unknown solver key", "did you mean 'rtol'", "allowed:"]),
    ('[sweep]\nmethods = ["dopri5"]\n[sweep.settings]\ndopri5 = { rtol = [1e-6, 1e-8], atol = [1e-9, 1e-12] }\n',
     ["sweep.settings.dopri5.atol", "only one key", "sweep.settings.dopri5.rtol"]),
    ('[sweep]\nmethods = ["scan"]\n[sweep.settings]\nscan = { dt = [] }\n',
     ["sweep.settings.scan.dt = []", "non-empty"]),
    ('[sweep]\nmethods = ["scan"]\n[sweep.settings]\nscan = { dt = [1e-3, 1e-3] }\n',
     ["sweep.settings.scan.dt", "distinct"]),
    ('[sweep]\nmethods = ["scan"]\n[sweep.settings]\nscan = { dt = [1e-3, "x"] }\n',
     ["sweep.settings.scan.dt[1]", "a number"]),
    ('[sweep]\nmethods = ["exact"]\n[sweep.settings]\nexact = { t_end = 3.0 }\n',
     ["sweep.settings.exact.t_end", "cannot be set per method"]),
    ('[sweep]\nmethods = ["exact"]\n[sweep.settings]\nexact = { method = "rk4" }\n',
     ["sweep.settings.exact.method", "cannot be set per method"]),
    ('[sweep]\nmethods = ["scan"]\n[sweep.settings]\nscan = 1e-3\n',
     ["sweep.settings.scan = 0.001", "must be a table"]),
    ('[sweep]\nsettings = 3\n', ["sweep.settings = 3", "must be a table"]),
    ('[sweep]\nmethods = ["scan"]\n[sweep.settings]\nscan = { dt = [1e-3, -1e-3] }\n',
     ["method = 'scan'", "sweep.settings.scan.dt[1] = -0.001", "solver.dt = -0.001"]),
    ('[sweep]\nmethods = ["exact", "scan"]\n',
     ["sweep.methods[1] = 'scan'", "solver.dt", "sweep.settings.scan"]),
    ('[sweep]\nmethods = ["dopri5"]\n[sweep.settings]\ndopri5 = { rtol = [1e-6, 2.0] }\n',
     ["sweep.settings.dopri5.rtol[1] = 2.0", "solver.rtol = 2.0"]),
]


@pytest.mark.parametrize("body, parts", BAD)
def test_settings_errors_name_the_field(tmp_path, body, parts):
    path = tmp_path / "bad.toml"
    path.write_text('kind = "timing"\n' + FORCED + "\n" + body)
    with pytest.raises(ValueError) as info:
        load_sweep(path)
    message = str(info.value)
    assert message.startswith(str(path)) and "\n" not in message
    for part in parts:
        assert part in message, message


def test_unstable_rk4_step_names_the_rung_and_the_stable_step():
    body = ('[sweep]\nlaws = ["impulse", "penalty"]\nmethods = ["rk4"]\nmodes = [2]\n'
            '[sweep.settings]\nrk4 = { dt = [1e-6, 1e-3] }\n')
    with pytest.raises(ValueError) as info:
        spec_of(body)
    message = str(info.value)
    for part in ("law = 'penalty'", "sweep.settings.rk4.dt[1] = 0.001", "rk4 stability limit",
                 "largest stable dt"):
        assert part in message, message


def test_default_methods_stay_loadable_and_name_what_they_skip():
    spec = spec_of("[sweep]\n")
    assert "rk4" not in spec.axes[1].values and "scan" not in spec.axes[1].values
    assert "exact" in spec.axes[1].values
    assert any("method rk4" in s and "sweep.settings.rk4" in s for s in spec.skipped)
    # a dt in the settings makes them runnable by default
    spec = spec_of('[sweep]\nlaws = ["impulse"]\n[sweep.settings]\nscan = { dt = 1e-3 }\nrk4 = { dt = [1e-3, 5e-4] }\n')
    assert {"scan", "rk4"} <= set(spec.axes[1].values) and spec.n_settings == 2


# --------------------------------------------------------------------------- the errors


def test_impact_errors_match_mutual_nearest_impacts():
    ref = np.array([[1.0, 2.0, -2.0], [2.0, 4.0, -4.0], [3.0, 1.0, -1.0]])
    got = np.array([[1.0 + 1e-9, 2.0, -2.0 + 1e-6], [3.0 - 2e-9, 1.0, -1.0]])    # missed t = 2
    t_err, missed, extra, s_err = impact_errors(ref, got)
    assert (missed, extra) == (1.0, 0.0)
    assert t_err == pytest.approx(1.0 - 2e-9)          # t = 2 is ~1 from its nearest
    assert s_err == pytest.approx(1e-6 / 4.0)          # the pair at t = 2 is not mutual
    assert impact_errors(ref, got[:0]) == (math.inf, 3.0, 0.0,
                                           pytest.approx(math.nan, nan_ok=True))
    assert impact_errors(ref[:0], got)[:3] == (0.0, 0.0, 2.0)
    same = impact_errors(ref, ref)
    assert same == (0.0, 0.0, 0.0, 0.0)


def test_exact_against_itself_and_scan_over_a_grazing_impact(tmp_path):
    spec = spec_of('[sweep]\nmethods = ["exact", "scan"]\nmodes = [1]\nrepeats = 1\nerror_samples = 20\n'
                   '[sweep.settings]\nscan = { dt = [1e-2, 1e-4] }\n', scene=GRAZING)
    ds = run_sweep(spec)
    assert ds.wall_time.dims == ("law", "solver", "modes", "setting", "repeat")
    ex = ds.sel(solver="exact").isel(law=0, modes=0)
    assert int(ex.impacts[0]) >= 1 and int(ex.status[1]) == sw.NO_SETTING
    for name in ("error", "impact_time_error", "missed_impacts", "energy_error", "state_error"):
        assert np.isnan(ex[name][1])                    # exact has no rung 1
    # the reference every error is measured against: exact's impact against the closed form
    # of the one-mode swing w(x_i, t) = -1.000001 cos(pi^2 t), up through w = 1
    ref = vi.simulate(scene_from_dict(tomllib.loads(GRAZING)))
    t_star = math.acos(-1.0 / 1.000001) / math.pi**2
    assert ref.sizes["impact"] == 1 and abs(float(ref.impact_time[0]) - t_star) < 1e-13
    scan = ds.sel(solver="scan").isel(law=0, modes=0)
    assert np.all(scan.status.values == st.OK)
    assert float(scan.missed_impacts[0]) > 0            # dt = 0.01 steps over the graze
    assert float(scan.impact_time_error[0]) == math.inf
    assert float(scan.missed_impacts[1]) == 0           # dt = 1e-4 sees it
    assert float(scan.impact_time_error[1]) < 1e-10
    assert ds.setting_name.sel(solver="scan").item() == "dt"
    np.testing.assert_array_equal(ds.setting_value.sel(solver="scan").values, [1e-2, 1e-4])
    assert ds.solver_settings.sel(solver="scan").values.tolist() == ["dt=0.01", "dt=0.0001"]
    assert ds.setting_name.sel(solver="exact").item() == ""
    assert np.all(ds.steps.sel(solver="scan").values > 0)
    for name in sw.TIMING_VARIABLES:
        assert ds[name].attrs["long_name"] and ds[name].attrs["comment"], name
    # the work-precision figure (a ladder) through the command line
    out_nc, fig = tmp_path / "wp.nc", tmp_path / "wp.png"
    sw.write_sweep(ds, out_nc)
    assert main(["plot", str(out_nc), "-o", str(fig), "--quiet"]) == 0
    assert fig.read_bytes()[:8] == PNG


def test_dopri5_impact_time_error_falls_with_rtol(tmp_path):
    spec = spec_of(LADDERS)
    ds = run_sweep(spec)
    d = ds.sel(solver="dopri5").isel(law=0, modes=0)
    assert np.all(d.status.values == st.OK)
    err = d.impact_time_error.values
    assert np.all(np.isfinite(err)) and err[0] > err[1] > err[2]
    assert np.all(d.missed_impacts.values == 0)
    assert np.all(d.rejected_steps.values >= 0) and d.steps.values[2] > d.steps.values[0]
    assert float(d.energy_error[2]) < float(d.energy_error[0])
    # the recorded errors are what an independent reference (DOP853 at 1e-13) also finds
    reference = naive_simulate(2, 0.5, R=1.0, F=72.0, x_f=0.5, Omega=9.869604401089358,
                               t_end=0.6, rtol=1e-13, atol=1e-13)["impact_time"]
    base = scene_from_dict(tomllib.loads(FORCED))
    for rung, rtol in enumerate((1e-4, 1e-7, 1e-10)):
        scene = with_value(with_value(base, "solver.atol", 1e-14), "solver.rtol", rtol)
        got = vi.simulate(with_value(scene, "solver.method", "dopri5")).impact_time.values
        assert got.size == reference.size
        independent = float(np.max(np.abs(got - reference)))
        assert abs(err[rung] - independent) <= 1e-13 + 1e-6 * independent, rtol
    path = plot_dataset(ds, tmp_path / "wp.png", dpi=40)
    assert open(path, "rb").read(8) == PNG


def test_fig13_plot_with_laws_and_methods(tmp_path):
    spec = spec_of('[sweep]\nlaws = ["impulse", "penalty"]\nmethods = ["exact", "dopri5"]\n'
                   'modes = [1, 2]\nrepeats = 1\nerror_samples = 20\n'
                   '[sweep.settings]\ndopri5 = { rtol = 1e-9, atol = 1e-12 }\n',
                   scene=FORCED.replace("t_end = 0.6", "t_end = 0.3"))
    ds = run_sweep(spec)
    assert ds.sizes["setting"] == 1
    assert ds.solver_settings.sel(solver="dopri5").values.tolist() == ["rtol=1e-09, atol=1e-12"]
    assert np.all(np.isfinite(ds.wall_time_median.values))
    assert np.all(ds.missed_impacts.values == 0)
    path = plot_dataset(ds, tmp_path / "fig13.png", dpi=40)
    assert open(path, "rb").read(8) == PNG


def test_the_shipped_timing_sweeps_load():
    import os

    root = os.path.join(os.path.dirname(__file__), os.pardir, "src", "vibroimpact", "examples")
    fig13 = load_sweep(os.path.join(root, "fig13_timing.toml"))
    assert fig13.axes[0].values == ("impulse", "penalty") and fig13.n_settings == 1
    assert fig13.axes[2].values == tuple(range(1, 10))
    assert fig13.base.obstacle.stiffness == 1e12
    wp = load_sweep(os.path.join(root, "work_precision.toml"))
    assert set(wp.axes[1].values) == {"exact", "scan", "rk4", "dopri5"} and wp.n_settings > 1
