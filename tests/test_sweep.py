"""Tests of the sweep engine: sweep files, stroboscopic sampling, classification, driver.

Every sweep here is tiny (a handful of points, tens of periods) so the whole file runs in
seconds; the expensive pieces (loky workers, a Dask LocalCluster) are started once.
"""

from __future__ import annotations

import contextlib
import math
import os
import time

import numpy as np
import pytest
import xarray as xr

from vibroimpact import __version__
from vibroimpact import scene as sc
from vibroimpact import sweep as sw
from vibroimpact.kernels import status as st
from vibroimpact.sweep import checkpoints, kinds, points
from vibroimpact.scene import scene_from_dict
from vibroimpact.sweep import (
    checkpoint_dir_for,
    classify_orbit,
    load_sweep,
    plan_chunks,
    run_sweep,
    simulate_point,
    strobe_times,
    sweep_from_dict,
    write_sweep,
)

PI2 = math.pi**2

SCENE = """\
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


def sweep_text(body: str, scene: str = SCENE) -> str:
    """Body first: its top-level keys (kind = ...) must come before any table."""
    return body + "\n" + scene


def make_spec(body: str, scene: str = SCENE, tmp_path=None, name="s.toml"):
    """A validated spec from inline TOML (written to tmp_path when given, for file tests)."""
    text = sweep_text(body, scene)
    if tmp_path is not None:
        path = tmp_path / name
        path.write_text(text)
        return load_sweep(path)
    import tomllib

    return sweep_from_dict(tomllib.loads(text), text=text, source="test.toml")


SMALL = f"""\
[sweep]
parameter = "forcing.omega"
values = [{0.6 * PI2!r}, {0.78 * PI2!r}, {1.0 * PI2!r}, {1.3 * PI2!r}, {1.9 * PI2!r}, {2.6 * PI2!r}]
transient_periods = 30
record_periods = 10
chunks = 4
"""

CONTINUATION = f"""\
[sweep]
parameter = "forcing.omega"
start = {0.7 * PI2!r}
stop = {1.1 * PI2!r}
num = 6
continuation = "both"
transient_periods = 20
record_periods = 8
chunks = 3
"""


def strip_wall(ds):
    return ds.drop_vars("wall_time")


@pytest.fixture(scope="module")
def small_spec():
    return make_spec(SMALL)


@pytest.fixture(scope="module")
def small_ds(small_spec):
    return run_sweep(small_spec, jobs=1)


# --------------------------------------------------------------------------- sweep files


def test_small_sweep_has_the_contract_layout(small_ds, small_spec):
    ds = small_ds
    assert ds.sizes == {"omega": 6, "period": 10, "mode": 4, "multiplier": 8}
    np.testing.assert_array_equal(ds.period.values, np.arange(30, 40))
    assert ds.omega.values.tolist() == list(small_spec.axes[0].values)
    for name in ("strobe_w", "strobe_v", "impacts", "max_impact_velocity"):
        assert ds[name].dims == ("omega", "period")
        assert ds[name].attrs["units"] == "1" and ds[name].attrs["long_name"]
    for name in ("orbit_period", "status", "wall_time", "orbit_label"):
        assert ds[name].dims == ("omega",)
    assert ds.eta_last.dims == ("omega", "mode")
    assert ds.multiplier_abs.dims == ("omega", "multiplier")
    assert ds.wall_time.attrs["units"] == "s"
    assert ds.status.attrs["flag_meanings"].split()[list(ds.status.attrs["flag_values"]).index(0)] == "ok"
    assert ds.attrs["sweep_toml"] == small_spec.text
    assert ds.attrs["vibroimpact_version"] == __version__
    assert "[forcing]" in ds.attrs["scene_toml"]


def test_strobe_w_is_the_stop_displacement_at_phase_zero(small_spec, small_ds):
    """Recompute one point by hand: run the scene, sample w(x_i) at k 2 pi / omega."""
    from vibroimpact.engine import prepare, run

    scene = sw.point_scene(small_spec, 2)
    model = prepare(scene)
    times = strobe_times(scene.forcing.omega, 30, 10)
    res = run(model, scene, 40 * 2 * math.pi / scene.forcing.omega, sample_times=times)
    na = model.active.size
    assert res.status == st.OK
    # the sweep sums phi_j eta_j in mode order, numpy's matmul in its own: a few ulps apart
    np.testing.assert_allclose(small_ds.strobe_w.values[2], res.samples[:, :na] @ model.phi_impact,
                               rtol=4e-16 * na, atol=1e-300)
    np.testing.assert_allclose(small_ds.strobe_v.values[2], res.samples[:, na:] @ model.phi_impact,
                               rtol=4e-16 * na, atol=1e-300)


def test_impacts_per_period_add_up(small_ds):
    ok = small_ds.status.values == 0
    total = small_ds.impacts.sum("period").values
    assert np.all(total[ok] <= small_ds.impacts_total.values[ok])
    has = small_ds.impacts.values > 0
    assert np.all(np.isfinite(small_ds.max_impact_velocity.values[has]))
    assert np.all(np.isnan(small_ds.max_impact_velocity.values[small_ds.impacts.values == 0]))
    assert np.all(small_ds.max_impact_velocity.values[has] > 0)


VALIDATION_CASES = [
    ('[sweep]\nparameter = "forcing.omga"\nvalues = [1.0]\n', ["sweep.parameter", "did you mean 'forcing.omega'"]),
    ('[sweep]\nparameter = "forcing.omega"\nstart = 1.0\nstop = 2.0\nnum = 0\n', ["sweep.num = 0"]),
    ('[sweep]\nparameter = "forcing.omega"\nstart = 1.0\nstop = 2.0\n', ["sweep.num: missing"]),
    ('[sweep]\nparameter = "forcing.omega"\nvalues = [1.0]\nstart = 1.0\n', ["sweep.values", "cannot be combined"]),
    ('[sweep]\nparameter = "forcing.omega"\nvalues = [5.0, -1.0]\n', ["sweep.values[1]", "forcing.omega = -1.0"]),
    ('[sweep]\nparameter = "forcing.omega"\nvalues = [5.0, 5.0]\n', ["sweep.values", "distinct"]),
    ('[sweep]\nparameter = "forcing.omega"\nvalues = [5.0]\ncontinuation = "upp"\n',
     ["sweep.continuation", "did you mean 'up'"]),
    ('[sweep]\nparameter = "forcing.omega"\nvalues = [5.0]\nnmu = 3\n', ["sweep.nmu", "unknown key"]),
    ('[sweep]\nparameter = "forcing.omega"\nvalues = [5.0]\nrecord_periods = 0\n', ["sweep.record_periods"]),
    ('[sweep]\nparameter = "forcing.omega"\nvalues = [5.0]\ntolerance = 0.0\n', ["sweep.tolerance"]),
    ('[sweep]\nparameter = "forcing.omega"\nvalues = [5.0]\ntransient_periods = 1.5\n', ["sweep.transient_periods"]),
    ('[sweep]\nparameter = "beam.modes"\nstart = 1\nstop = 4\nnum = 3\n', ["sweep.num", "integer field"]),
    ('[sweep]\nparameter = "forcing.amplitude"\nvalues = [1.0]\n[sweep.grid]\nparameter = "forcing.amplitude"\nvalues = [2.0]\n',
     ["sweep.grid.parameter", "must differ"]),
    ('[sweep]\nparameter = "forcing.amplitude"\nvalues = [1.0]\n[sweep.grid]\nparameter = "obstacle.restitution"\nvalues = [2.0]\n',
     ["sweep.grid.values[0]", "obstacle.restitution = 2.0"]),
    ('[sweep]\nparameter = "forcing.amplitude"\nvalues = [1.0]\n[sweep.grid]\nvalues = [2.0]\n',
     ["sweep.grid.parameter: missing"]),
    ('kind = "bifurcaton"\n[sweep]\nparameter = "forcing.omega"\nvalues = [5.0]\n', ["kind", "did you mean 'bifurcation'"]),
    ('[swep]\nparameter = "forcing.omega"\n', ["swep", "did you mean 'sweep'"]),
    ('[beam]\nmodes = 0\n', ["beam.modes = 0"]),
    ('kind = "timing"\n[sweep]\nlaws = ["impuls"]\n', ["sweep.laws[0]", "did you mean 'impulse'"]),
    ('kind = "timing"\n[sweep]\nmethods = ["rk4"]\n', ["sweep.methods[0] = 'rk4'", "solver.dt", "sweep.settings.rk4"]),
    ('kind = "timing"\n[sweep]\nmethods = ["exact"]\n[sweep.settings]\ndopri5 = { rtol = 1e-6 }\n',
     ["sweep.settings.dopri5", "not in sweep.methods"]),
    ('kind = "timing"\n[sweep]\nmodes = [1, 2.5]\n', ["sweep.modes[1]"]),
    ('kind = "timing"\n[sweep]\nlaws = ["collocation"]\nmodes = [3]\n', ["law = 'collocation'", "obstacle.points"]),
    ('kind = "timing"\n[sweep]\nrepeat = 3\n', ["sweep.repeat", "did you mean 'repeats'"]),
]


@pytest.mark.parametrize("body, expected", VALIDATION_CASES)
def test_sweep_file_errors_name_the_field(tmp_path, body, expected):
    path = tmp_path / "bad.toml"
    path.write_text(body if "[beam]" in body else sweep_text(body))
    with pytest.raises(ValueError) as info:
        load_sweep(path)
    message = str(info.value)
    assert message.startswith(str(path))
    assert "\n" not in message
    for part in expected:
        assert part in message, message


def test_zero_forcing_frequency_is_refused(tmp_path):
    body = '[sweep]\nparameter = "forcing.amplitude"\nvalues = [1.0, 2.0]\n'
    path = tmp_path / "s.toml"
    path.write_text(sweep_text(body, SCENE.replace("omega = 9.869604401089358", "omega = 0.0")))
    with pytest.raises(ValueError, match=r"forcing\.omega = 0\.0: must be > 0 in a bifurcation sweep"):
        load_sweep(path)


def test_scene_file_is_relative_to_the_sweep_file(tmp_path):
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "base.toml").write_text(SCENE)
    (tmp_path / "sweeps").mkdir()
    path = tmp_path / "sweeps" / "s.toml"
    path.write_text('scene = "../scenes/base.toml"\n[sweep]\nparameter = "forcing.omega"\nvalues = [5.0]\n')
    spec = load_sweep(path)
    assert spec.base.beam.damping == 0.02
    path.write_text('scene = "missing.toml"\n[sweep]\nparameter = "forcing.omega"\nvalues = [5.0]\n')
    with pytest.raises(ValueError, match="scene = 'missing.toml'.*scene file not found"):
        load_sweep(path)
    path.write_text('scene = "../scenes/base.toml"\n[beam]\nmodes = 2\n[sweep]\nparameter = "forcing.omega"\nvalues = [5.0]\n')
    with pytest.raises(ValueError, match="cannot be combined"):
        load_sweep(path)


def test_integer_parameter_from_a_range(tmp_path):
    spec = make_spec('[sweep]\nparameter = "beam.modes"\nstart = 1\nstop = 5\nnum = 3\n'
                     'transient_periods = 2\nrecord_periods = 2\n')
    assert spec.axes[0].values == (1, 3, 5)
    assert all(isinstance(v, int) for v in spec.axes[0].values)
    ds = run_sweep(spec)
    assert ds.sizes["mode"] == 5 and ds.modes.dtype.kind == "i"
    assert np.all(np.isnan(ds.eta_final.sel(modes=1).values[1:]))      # modes 2..5 do not exist


# --------------------------------------------------------------------------- classification


def test_classify_orbit_on_synthetic_sequences():
    omega = np.array([1.0, 4.0])
    rng = np.random.default_rng(1)
    orbit = rng.normal(size=(3, 4))
    states = np.concatenate([orbit] * 6)                         # period 3, 18 samples
    assert classify_orbit(states, omega, 32, 1e-9) == 3
    assert classify_orbit(states + 1e-7 * rng.normal(size=states.shape), omega, 32, 1e-9) == 0
    assert classify_orbit(states + 1e-12 * rng.normal(size=states.shape), omega, 32, 1e-9) == 3
    assert classify_orbit(states, omega, 2, 1e-9) == 0            # max_period
    assert classify_orbit(states[:5], omega, 32, 1e-9) == 0       # seen less than twice
    assert classify_orbit(np.concatenate([orbit[:1]] * 4), omega, 32, 1e-9) == 1
    bad = states.copy()
    bad[4, 0] = np.nan
    assert classify_orbit(bad, omega, 32, 1e-9) == 0
    assert classify_orbit(rng.normal(size=(40, 4)), omega, 32, 1e-6) == 0


def periodic_scene(factor=0.78):
    return scene_from_dict({"beam": {"modes": 4, "damping": 0.02},
                            "obstacle": {"x": 0.5, "restitution": 0.8},
                            "forcing": {"amplitude": 72.0, "x": 0.5, "omega": factor * PI2}})


def test_damped_period_one_orbit_repeats_and_is_classified():
    """F = 72, R = 0.8, zeta = 0.02, omega = 0.78 pi^2: a settled (1, 2) orbit (2 impacts per
    forcing period, no chatter); its stroboscopic samples repeat to 1e-9."""
    out = simulate_point(periodic_scene(), 200, 12, 6, 1e-6)
    assert out["status"] == st.OK
    strobe = out["strobe"]
    assert np.all(np.isfinite(strobe))
    assert np.max(np.abs(np.diff(strobe, axis=0))) < 1e-9
    assert out["orbit_period"] == 1
    assert out["orbit_impacts"] == 2
    np.testing.assert_array_equal(out["impacts"], 2.0)
    assert np.ptp(out["max_impact_velocity"]) < 1e-8
    # the same point through the sweep driver and its Dataset
    spec = make_spec(f'[sweep]\nparameter = "forcing.omega"\nvalues = [{0.78 * PI2!r}]\n'
                     'transient_periods = 200\nrecord_periods = 12\nmax_period = 6\n')
    ds = run_sweep(spec)
    assert int(ds.orbit_period[0]) == 1 and str(ds.orbit_label.values[0]) == "1/2"
    np.testing.assert_array_equal(ds.strobe_w.values[0], strobe[:, 0])


def test_unsettled_point_has_no_period():
    out = simulate_point(periodic_scene(), 3, 12, 6, 1e-6)        # 3 periods: far from settled
    assert out["status"] == st.OK
    assert out["orbit_period"] == 0 and out["orbit_impacts"] == -1


# --------------------------------------------------------------------------- failures


def test_failing_point_is_isolated(monkeypatch, small_spec, small_ds):
    bad_omega = small_spec.axes[0].values[3]
    real = points._reduce_point

    def flaky(rows, r, scene, *args, **kwargs):
        if scene.forcing.omega == bad_omega:
            rows["strobe"][r] = 1.0              # half written when it raised
            raise RuntimeError("boom at this point")
        return real(rows, r, scene, *args, **kwargs)

    monkeypatch.setattr(points, "_reduce_point", flaky)
    ds = run_sweep(small_spec, jobs=1)
    assert int(ds.status[3]) == sw.ERROR
    assert "boom at this point" in str(ds.message.values[3])
    assert np.all(np.isnan(ds.strobe_w.values[3])) and int(ds.orbit_period[3]) == 0
    keep = [i for i in range(6) if i != 3]
    xr.testing.assert_equal(strip_wall(ds.isel(omega=keep)), strip_wall(small_ds.isel(omega=keep)))
    assert ds.attrs["statuses"] == "error 1, ok 5"


def test_nan_point_is_recorded_as_nonfinite(monkeypatch, small_spec):
    real = points._run
    target = small_spec.axes[0].values[1]

    def poisoned(model, scene, *args):
        run, total, res, batched = real(model, scene, *args)
        if scene.forcing.omega == target:
            run.samples[2:] = np.nan
        return run, total, res, batched

    monkeypatch.setattr(points, "_run", poisoned)
    ds = run_sweep(small_spec, jobs=1)
    assert str(ds.status.attrs["flag_meanings"].split()[list(ds.status.attrs["flag_values"]).index(int(ds.status[1]))]) == "nonfinite"
    assert int(ds.orbit_period[1]) == 0
    assert np.all(ds.status.values[[0, 2, 3, 4, 5]] != st.NONFINITE)


def test_stopped_point_keeps_its_samples_and_status():
    """A point limited to a few impacts stops early: samples up to there, NaN after."""
    spec = make_spec('[sweep]\nparameter = "solver.max_impacts"\nvalues = [45, 1000000]\n'
                     'transient_periods = 20\nrecord_periods = 10\n'
                     , scene=SCENE.replace("omega = 9.869604401089358", f"omega = {0.78 * PI2!r}"))
    ds = run_sweep(spec)
    assert ds.status.values.tolist() == [st.MAX_IMPACTS, st.OK]
    w = ds.strobe_w.values[0]
    reached = np.isfinite(w)
    assert 0 < reached.sum() < 10 and np.all(reached[: reached.sum()])   # a prefix is kept
    np.testing.assert_array_equal(w[reached], ds.strobe_w.values[1][reached])
    assert np.all(np.isnan(ds.impacts.values[0][reached.sum():]))
    assert 22 < float(ds.periods_reached[0]) < 30
    assert "max_impacts" in str(ds.message.values[0])


# --------------------------------------------------------------------------- driver


def test_jobs_invariance_bit_identical(small_spec, small_ds):
    ds2 = run_sweep(small_spec, jobs=2)
    xr.testing.assert_identical(strip_wall(small_ds), strip_wall(ds2))


def test_continuation_both_directions_and_jobs_invariance():
    spec = make_spec(CONTINUATION)
    chunks = plan_chunks(spec)
    assert {c.wave for c in chunks} == {0, 1, 2} and len(chunks) == 6
    ds1 = run_sweep(spec, jobs=1)
    ds2 = run_sweep(spec, jobs=2)
    xr.testing.assert_identical(strip_wall(ds1), strip_wall(ds2))
    assert ds1.strobe_w.dims == ("direction", "omega", "period")
    assert ds1.direction.values.tolist() == ["up", "down"]
    # the chain really carries the state: point i of "up" starts from point i-1's final state
    values = spec.axes[0].values
    for i in (1, 4):
        scene = sc.with_value(spec.base, "forcing.omega", values[i])
        prev = ds1.sel(direction="up").isel(omega=i - 1)
        out = simulate_point(scene, 20, 8, 32, 1e-6, state=(prev.eta_final.values, prev.eta_dot_final.values))
        np.testing.assert_array_equal(out["strobe"][:, 0], ds1.strobe_w.sel(direction="up").values[i])
        prev = ds1.sel(direction="down").isel(omega=i + 1)
        out = simulate_point(scene, 20, 8, 32, 1e-6, state=(prev.eta_final.values, prev.eta_dot_final.values))
        np.testing.assert_array_equal(out["strobe"][:, 0], ds1.strobe_w.sel(direction="down").values[i])
    # the first point of each chain starts from the scene's initial state, like "none"
    none = run_sweep(make_spec(CONTINUATION.replace('"both"', '"none"')))
    np.testing.assert_array_equal(none.strobe_w.values[0], ds1.strobe_w.sel(direction="up").values[0])
    np.testing.assert_array_equal(none.strobe_w.values[-1], ds1.strobe_w.sel(direction="down").values[-1])


def test_two_parameter_grid():
    body = (f'[sweep]\nparameter = "forcing.omega"\nvalues = [{0.78 * PI2!r}, {1.9 * PI2!r}, {2.6 * PI2!r}]\n'
            'transient_periods = 10\nrecord_periods = 4\n'
            '[sweep.grid]\nparameter = "forcing.amplitude"\nvalues = [60.0, 72.0]\n')
    ds = run_sweep(make_spec(body))
    assert ds.strobe_w.dims == ("omega", "amplitude", "period")
    assert ds.attrs["parameter2"] == "forcing.amplitude"
    one = run_sweep(make_spec(body.split("[sweep.grid]")[0],
                              scene=SCENE.replace("amplitude = 72.0", "amplitude = 60.0")))
    np.testing.assert_array_equal(ds.strobe_w.sel(amplitude=60.0).values, one.strobe_w.values)


def test_chunks_do_not_depend_on_jobs_and_balance_cost():
    spec = make_spec(f'[sweep]\nparameter = "forcing.omega"\nstart = {0.5 * PI2!r}\nstop = {3 * PI2!r}\n'
                     'num = 100\ntransient_periods = 1\nrecord_periods = 1\nchunks = 8\n')
    chunks = plan_chunks(spec)
    assert len(chunks) == 8
    ids = sorted(i for c in chunks for i in c.pieces[0][0])
    assert ids == list(range(100))
    costs = np.array([c.cost for c in chunks])
    assert costs.max() < 2.5 * costs.mean()
    sizes = [c.n_points for c in chunks]
    assert sizes[0] < sizes[-1]            # low omega costs more per point: fewer per chunk


def test_netcdf_round_trip(tmp_path, small_ds):
    path = tmp_path / "out.nc"
    write_sweep(small_ds, path)
    with xr.open_dataset(path) as back:
        back.load()
        xr.testing.assert_identical(back, small_ds)
        assert back.strobe_w.encoding.get("zlib") is True
    both = run_sweep(make_spec(CONTINUATION))
    write_sweep(both, tmp_path / "both.nc")
    with xr.open_dataset(tmp_path / "both.nc") as back:
        xr.testing.assert_identical(back.load(), both)


def test_resume_reuses_checkpoints(tmp_path, small_spec, small_ds):
    parts = tmp_path / "out.nc.parts"
    assert checkpoint_dir_for(tmp_path / "out.nc") == str(parts)
    run_sweep(small_spec, checkpoint_dir=parts)
    files = sorted(f for f in os.listdir(parts) if f.startswith("chunk-"))
    assert len(files) == len(plan_chunks(small_spec))
    os.remove(parts / files[1])                          # as if killed before chunk 1 finished
    (parts / ".tmp-partial").write_bytes(b"half a chunk")  # a write the kill interrupted
    calls = []
    bifurcation = kinds.SWEEP_KINDS["bifurcation"]
    real = bifurcation.compute

    def counting(spec, n_modes, pieces):
        calls.append(pieces)
        return real(spec, n_modes, pieces)

    import dataclasses
    import unittest.mock

    with unittest.mock.patch.dict(kinds.SWEEP_KINDS,
                                  bifurcation=dataclasses.replace(bifurcation, compute=counting)):
        ds = run_sweep(small_spec, checkpoint_dir=parts, resume=True)
    assert len(calls) == 1                               # only the missing chunk ran
    assert not (parts / ".tmp-partial").exists()
    xr.testing.assert_identical(strip_wall(ds), strip_wall(small_ds))
    # without --resume an existing checkpoint directory is refused, never overwritten
    with pytest.raises(ValueError, match="rerun with --resume"):
        run_sweep(small_spec, checkpoint_dir=parts)


def test_resume_refuses_a_different_sweep(tmp_path, small_spec, monkeypatch):
    parts = tmp_path / "out.nc.parts"
    run_sweep(small_spec, checkpoint_dir=parts)
    edited = make_spec(SMALL.replace("record_periods = 10", "record_periods = 10  # edited"))
    with pytest.raises(ValueError, match="different sweep.*sweep file or its base scene changed"):
        run_sweep(edited, checkpoint_dir=parts, resume=True)
    monkeypatch.setattr(checkpoints, "__version__", "99.0")
    with pytest.raises(ValueError, match=r"vibroimpact version differs \(0\.1\.0 != 99\.0\)|version differs"):
        run_sweep(small_spec, checkpoint_dir=parts, resume=True)


def test_dask_local_cluster_equals_local_run(small_spec, small_ds):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        ds = run_sweep(small_spec, scheduler=cluster.scheduler_address)
    xr.testing.assert_identical(strip_wall(ds), strip_wall(small_ds))


def test_a_local_cluster_starts_while_the_client_prepares():
    """``--dask-local`` starts its cluster in the background while the client warms the
    kernels; the client's work runs once, in the caller's thread, and when it fails the
    cluster is closed (no worker process left) and its error raised."""
    import multiprocessing
    import threading

    pytest.importorskip("distributed")
    from vibroimpact.sweep.backends import Backend

    others = set(multiprocessing.active_children())      # loky's, kept from other tests
    ran = []
    with Backend(1, None, 1, meanwhile=lambda: ran.append(threading.current_thread())) as b:
        assert b.workers == 1
        # its workers run without Dask's profiler (10 % of a point's Python) and have
        # imported the package as they started
        probe = b.client.run(lambda: (
            __import__("dask").config.get("distributed.worker.profile.enabled"),
            "vibroimpact.sweep.points" in __import__("sys").modules))
        assert list(probe.values()) == [(False, True)]
    assert ran == [threading.main_thread()]

    def fail():
        raise RuntimeError("warming failed")

    with pytest.raises(RuntimeError, match="warming failed"):
        Backend(1, None, 1, meanwhile=fail).__enter__()
    deadline = time.monotonic() + 10
    while set(multiprocessing.active_children()) - others and time.monotonic() < deadline:
        time.sleep(0.1)
    assert set(multiprocessing.active_children()) - others == set()


def test_a_local_cluster_that_fails_to_start_leaves_no_output(monkeypatch, small_spec,
                                                              tmp_path):
    """The output is created while the cluster starts; if the cluster then fails, the file
    this run created is removed (nothing of the run is in it), and the error is raised.
    distributed is in the test extra: a missing one fails here instead of skipping."""
    import distributed  # noqa: F401
    from vibroimpact.sweep.backends import Backend

    @contextlib.contextmanager
    def broken(self):                   # as _local_cluster: the client prepares, then
        self._meanwhile()               # the cluster's start fails
        raise OSError("no ports left")
        yield

    monkeypatch.setattr(Backend, "_local_cluster", broken)
    path = tmp_path / "atlas.nc"
    with pytest.raises(OSError, match="no ports left"):
        run_sweep(small_spec, output=str(path), dask_local=1)
    assert not path.exists()


def test_missing_dask_is_a_clear_error(monkeypatch, small_spec):
    import builtins

    real_import = builtins.__import__

    def no_dask(name, *args, **kwargs):
        if name.startswith(("dask", "distributed")):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_dask)
    with pytest.raises(ValueError, match=r"pip install 'vibroimpact\[dask\]'"):
        run_sweep(small_spec, dask_local=1)


# --------------------------------------------------------------------------- timing


def test_timing_sweep():
    spec = make_spec('kind = "timing"\n[sweep]\nlaws = ["impulse", "penalty"]\nmodes = [1, 3]\n'
                     'repeats = 2\nerror_samples = 50\n',
                     scene=SCENE.replace("[forcing]", "[solver]\nt_end = 1.0\n\n[forcing]"))
    assert spec.axes[0].values == ("impulse", "penalty")
    # default methods: those runnable from the base scene; rk4 and scan need solver.dt
    assert spec.axes[1].values == ("exact", "dopri5")
    assert any(s.startswith("method rk4") for s in spec.skipped)
    assert any(s.startswith("method scan") for s in spec.skipped)
    ds = run_sweep(spec)
    assert ds.wall_time.dims == ("law", "solver", "modes", "setting", "repeat")
    assert ds.wall_time_median.dims == ("law", "solver", "modes", "setting")
    assert ds.sizes["setting"] == 1
    assert np.all(ds.wall_time.values > 0)
    assert np.all(ds.impacts.values > 0)
    for name in ("error", "impact_time_error", "missed_impacts", "state_error", "energy_error"):
        np.testing.assert_array_equal(ds[name].sel(solver="exact").values, 0.0)
        assert ds[name].attrs["long_name"] and ds[name].attrs["comment"]
    assert np.all(ds.status.values == st.OK)
    assert "method rk4" in ds.attrs["skipped"]
    # with a base-scene dt the fixed-step methods are runnable, and join the default
    spec2 = make_spec('kind = "timing"\n[sweep]\nlaws = ["impulse"]\nmodes = [1]\nrepeats = 1\n',
                      scene=SCENE + "\n[solver]\ndt = 1e-3\n")
    assert spec2.axes[1].values == ("exact", "rk4", "dopri5", "scan")
    # ... unless a law makes them unstable: rk4 at dt = 1e-3 with the penalty law, K = 1e12
    spec3 = make_spec('kind = "timing"\n[sweep]\nlaws = ["impulse", "penalty"]\nmodes = [1]\n',
                      scene=SCENE + "\n[solver]\ndt = 1e-3\n")
    assert spec3.axes[1].values == ("exact", "dopri5", "scan")     # scan: closed form, no limit
    assert any(s.startswith("method rk4 (cannot run") and "stability" in s for s in spec3.skipped)
