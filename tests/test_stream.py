"""Sweeps that outgrow one machine: validation per axis, models built once per distinct model,
chunks planned for the workers, and the streamed output file that is its own checkpoint."""

from __future__ import annotations

import dataclasses
import math
import tomllib
import unittest.mock

import numpy as np
import pytest
import xarray as xr

from vibroimpact import scene as sc
from vibroimpact.engine import PointModels, prepare
from vibroimpact.engine.direct import fingerprint
from vibroimpact.kernels.strobe import PointModes, RunView
from vibroimpact.sweep import plan_chunks, run_sweep, sweep_from_dict
from vibroimpact.sweep.kinds import SWEEP_KINDS
from vibroimpact.sweep.planning import CHUNKS_PER_WORKER, MAX_CHUNK_POINTS
from vibroimpact.sweep.stream import SweepFile

PI2 = math.pi ** 2
SCENE = """
[beam]
modes = 2
damping = 0.02
[forcing]
amplitude = 72.0
omega = 9.869604401089358
"""


def spec_of(sweep: str, scene: str = SCENE):
    text = sweep + scene
    return sweep_from_dict(tomllib.loads(text), text=text, source="s.toml")


GRID = f"""
[sweep]
parameter = "forcing.omega"
start = {0.8 * PI2!r}
stop = {1.6 * PI2!r}
num = 7
transient_periods = 20
record_periods = 6
stability = false
[sweep.grid]
parameter = "forcing.amplitude"
values = [30.0, 72.0, 100.0]
"""
CHAIN = f"""
[sweep]
parameter = "forcing.omega"
start = {0.8 * PI2!r}
stop = {1.6 * PI2!r}
num = 9
continuation = "both"
transient_periods = 20
record_periods = 6
chunks = 3
"""


# --------------------------------------------------------------------------- validation


OTHER_BASES = [
    sc.Scene(),
    sc.scene_from_dict({"beam": {"modes": 7, "damping": 0.3}, "obstacle": {"x": 0.21,
                        "law": "collocation", "points": [0.1, 0.3, 0.4, 0.6, 0.7, 0.9]},
                        "solver": {"method": "rk4", "dt": 1e-6, "t_end": 1.0}}),
    sc.scene_from_dict({"obstacle": {"law": "penalty", "stiffness": 1e6}, "forcing":
                        {"amplitude": -3.0, "x": 0.9, "omega": 0.0},
                        "initial": {"modal_displacement": [0.1, 0.2, 0.0, 0.0]},
                        "solver": {"method": "dopri5"}, "output": {"sample_dt": 0.5}}),
]
PROBES = [-1.0, 0.0, 0.5, 1.0, 1.5, 1e-20, 1e300, math.inf, math.nan, 2, True, "x"]


@pytest.mark.parametrize("path", sorted(sc.FREE_FIELDS))
def test_a_free_fields_validity_never_depends_on_the_other_fields(path):
    """What lets a sweep check such an axis once per value: the same verdict on scenes
    that differ in every other table."""
    for value in PROBES:
        verdicts = set()
        for base in OTHER_BASES:
            try:
                sc.with_value(base, path, value)
                verdicts.add("valid")
            except ValueError as err:
                verdicts.add(str(err).split(":")[0])
        assert len(verdicts) == 1, (path, value, verdicts)


def test_trusted_point_scenes_equal_validated_ones():
    spec = spec_of(GRID)
    from vibroimpact.sweep.bifurcation import point_scene, unflat

    for pid in range(spec.n_points):
        _, i, j = unflat(spec, pid)
        checked = sc.with_value(sc.with_value(spec.base, "forcing.omega", spec.axes[0].values[i]),
                                "forcing.amplitude", spec.axes[1].values[j])
        assert point_scene(spec, pid) == checked


def test_a_grid_of_free_axes_is_validated_once_per_value():
    text = GRID.replace("num = 7", "num = 300").replace(
        "values = [30.0, 72.0, 100.0]", "start = 1.0\nstop = 100.0\nnum = 200")
    with unittest.mock.patch.object(sc, "with_value", wraps=sc.with_value) as counted:
        import vibroimpact.sweep.bifurcation as bif

        with unittest.mock.patch.object(bif, "with_value", counted):
            spec = spec_of(text)
    assert spec.n_points == 60_000
    assert counted.call_count <= 300 + 200 + 2


def test_coupled_axes_are_still_checked_point_by_point():
    text = """
[sweep]
parameter = "solver.t_end"
values = [10.0, 1e6]
[sweep.grid]
parameter = "output.sample_dt"
values = [1.0, 1e-2]
"""
    with pytest.raises(ValueError, match=r"sweep point solver.t_end = 1000000.0, "
                                         r"output.sample_dt = 0.01: output.sample_dt"):
        spec_of(text, SCENE)


def test_bad_axis_values_still_name_the_value():
    bad = GRID.replace("values = [30.0, 72.0, 100.0]", "values = [30.0, inf, 100.0]")
    with pytest.raises(ValueError, match=r"sweep.grid.values\[1\]: forcing.amplitude"):
        spec_of(bad)


# --------------------------------------------------------------------------- models


def test_point_models_equal_prepare_exactly():
    models = PointModels()
    base = sc.scene_from_dict({"beam": {"modes": 5, "damping": 0.01},
                               "obstacle": {"x": 0.3, "restitution": 0.7}})
    for x in (0.5, 0.37):
        for amplitude in (0.0, 40.0, -5.0):
            for omega in (3.0, 9.5, 20.0):
                scene = sc.with_value(sc.with_value(sc.with_value(
                    base, "forcing.x", x), "forcing.amplitude", amplitude), "forcing.omega", omega)
                got, want = models.get(scene), prepare(scene)
                for f in dataclasses.fields(want):
                    a, b = getattr(got, f.name), getattr(want, f.name)
                    if isinstance(b, np.ndarray):
                        assert a.dtype == b.dtype and np.array_equal(a, b), f.name
                    elif f.name == "stick":
                        for g in dataclasses.fields(b):
                            assert np.array_equal(getattr(a, g.name), getattr(b, g.name))
                    else:
                        assert a == b, f.name


# --------------------------------------------------------------------------- planning


@pytest.mark.parametrize("workers", [1, 2, 64])
def test_chunks_follow_the_workers_and_stay_bounded(workers):
    spec = spec_of(GRID.replace("num = 7", "num = 5000"))
    chunks = plan_chunks(spec, workers)
    assert len(chunks) >= min(spec.n_points, CHUNKS_PER_WORKER * workers)
    assert max(c.n_points for c in chunks) <= MAX_CHUNK_POINTS
    ids = np.sort(np.concatenate([p[0] for c in chunks for p in c.pieces]))
    assert np.array_equal(ids, np.arange(spec.n_points))


def test_a_resumed_plan_covers_exactly_the_points_left():
    spec = spec_of(CHAIN)
    todo = np.ones(spec.n_points, dtype=bool)
    todo[[0, 1, 2, 17, 16]] = False           # the first points of the up and down chains
    chunks = plan_chunks(spec, 2, todo)
    ids = np.sort(np.concatenate([p[0] for c in chunks for p in c.pieces]))
    assert np.array_equal(ids, np.flatnonzero(todo))
    firsts = [c for c in chunks if c.pieces[0][2] < 0]
    assert len(firsts) == 2 and all(c.pieces[0][1] for c in firsts)


# --------------------------------------------------------------------------- the file


def _file(tmp_path, name="out.nc"):
    return str(tmp_path / name)


@pytest.mark.parametrize("text", [GRID, CHAIN], ids=["grid", "chains"])
def test_the_streamed_file_is_the_in_memory_dataset(tmp_path, text):
    spec = spec_of(text)
    memory = run_sweep(spec)
    path = _file(tmp_path)
    with run_sweep(spec, output=path, jobs=2) as streamed:
        xr.testing.assert_identical(streamed.load().drop_vars("wall_time"),
                                    memory.drop_vars("wall_time"))


def _write_some(spec, path, share):
    """A run stopped after ``share`` of its chunks (those of each chain's start first)."""
    chunks = plan_chunks(spec, 1)
    sink = SweepFile.open(path, spec, False)
    carries = {}
    for c in chunks[: max(1, int(len(chunks) * share))]:
        (ids, chained, prev), = c.pieces
        start = carries.get(prev) if chained else None
        arrays = SWEEP_KINDS[spec.kind].compute(spec, spec.n_modes_max, ((ids, chained, start),))
        carries[c.id] = ((arrays["carry_eta"][-1], arrays["carry_deta"][-1])
                         if "carry_valid" in arrays and arrays["carry_valid"][-1] else None)
        sink.write(arrays)
    sink.close()


@pytest.mark.parametrize("text", [GRID, CHAIN], ids=["grid", "chains"])
def test_a_stopped_file_is_valid_and_resumes_to_the_uninterrupted_result(tmp_path, text):
    spec = spec_of(text)
    path = _file(tmp_path)
    _write_some(spec, path, 0.5)
    with xr.open_dataset(path) as stopped:
        names = dict(zip(stopped.status.attrs["flag_values"].tolist(),
                         stopped.status.attrs["flag_meanings"].split()))
        status = np.vectorize(lambda c: names[int(c)])(stopped.status.values)
        assert 0 < np.sum(status == "not_run") < spec.n_points
        assert np.all(np.isnan(stopped.strobe_w.values[status == "not_run"]))
        assert np.all(stopped.orbit_period.values[status == "not_run"] == 0)
        assert f"not_run {np.sum(status == 'not_run')}" in stopped.attrs["statuses"]
    with pytest.raises(ValueError, match="unfinished run of this sweep"):
        run_sweep(spec, output=path)
    with run_sweep(spec, output=path, resume=True, jobs=2) as resumed:
        xr.testing.assert_identical(resumed.load().drop_vars("wall_time"),
                                    run_sweep(spec).drop_vars("wall_time"))


def test_resume_refuses_another_sweeps_file(tmp_path):
    path = _file(tmp_path)
    _write_some(spec_of(GRID), path, 0.3)
    before = open(path, "rb").read()
    other = spec_of(GRID.replace("num = 7", "num = 8"))
    with pytest.raises(ValueError, match="different sweep"):
        run_sweep(other, output=path, resume=True)
    assert open(path, "rb").read() == before


def test_a_finished_file_is_replaced_by_a_new_run(tmp_path):
    spec = spec_of(GRID)
    path = _file(tmp_path)
    run_sweep(spec, output=path).close()
    with run_sweep(spec_of(GRID.replace("num = 7", "num = 4")), output=path) as again:
        assert again.sizes["omega"] == 4


# --------------------------------------------------------------------------- batched runs


BATCH_SCENES = [
    {"beam": {"modes": 4, "damping": 0.02}, "obstacle": {"restitution": 0.8},
     "forcing": {"amplitude": 72.0, "omega": 12.0}},
    {"beam": {"modes": 3}, "obstacle": {"x": 0.3, "law": "collocation", "points": [0.6, 0.8],
                                        "restitution": 0.7},
     "forcing": {"amplitude": 40.0, "x": 0.4, "omega": 8.0}},
    {"beam": {"modes": 2, "damping": 0.01}, "obstacle": {"law": "penalty", "stiffness": 1e6},
     "forcing": {"amplitude": 72.0, "omega": 9.0}},
    {"beam": {"modes": 2}, "obstacle": {"restitution": 0.5},        # sticks every period
     "forcing": {"amplitude": 200.0, "omega": 1.0}},
]


def point_reduction_arguments(view, model):
    return (view, PointModes(model.active, model.phi_impact, model.omega, model.n_modes))


REDUCTION_TYPES = fingerprint((
    RunView(np.zeros((2, 4)), np.zeros((0, 3)), np.zeros(2), np.zeros(2), 0.0, 0),
    PointModes(np.arange(2), np.ones(2), np.ones(2), 4)))
"""The types of a dummy run like the one the parent compiles ``reduce_run`` on."""


@pytest.mark.parametrize("index", range(len(BATCH_SCENES)))
def test_a_batched_run_is_the_engines_run(index):
    """The sweep's fast path (constants built once, buffers reused; past 256 recorded impacts it
    hands the run to the general path) gives the engine's result bit for bit."""
    from vibroimpact.engine import run
    from vibroimpact.engine.closed_form import BATCH_IMPACT_CAPACITY, BatchRunner

    scene = sc.scene_from_dict(BATCH_SCENES[index])
    period = 2 * math.pi / scene.forcing.omega
    runner = BatchRunner(scene)
    models = PointModels()
    for periods, record in ((12, 4), (400, 0)):        # the second records > 256 impacts
        for omega in (scene.forcing.omega, 1.05 * scene.forcing.omega):
            point = sc.with_value(scene, "forcing.omega", omega)
            model = models.get(point)
            period = 2 * math.pi / omega
            times = np.arange(record, periods) * period
            want = run(model, point, periods * period, t_record=record * period,
                       sample_times=times, energy_audit=False)
            frozen = times.copy()
            frozen.flags.writeable = False
            strided = np.repeat(times, 2)[::2]
            # the runner calls the driver's machine code by the sample times' type: each
            # type of array a caller may pass must reach code compiled for it
            act = model.active
            for given in (times, frozen, strided, times):
                got = runner.run(model, periods * period, record * period, given)
                for f in dataclasses.fields(want):
                    a, b = getattr(got, f.name), getattr(want, f.name)
                    assert np.array_equal(a, b, equal_nan=True), (f.name, a, b)
                # the sweep's points take the run as a view of the runner's buffers
                view, total = runner.run_view(model, periods * period, record * period, given)
                assert total == want.impacts_total
                assert (view.t_reached, view.status) == (want.t_reached, want.status)
                for a, b in ((view.samples, want.samples), (view.impacts, want.impacts),
                             (view.eta, want.eta[act]), (view.deta, want.deta[act])):
                    assert np.array_equal(a, b, equal_nan=True)
                # the sweep calls the point reduction's machine code for one set of types
                # (points._REDUCE): every batched run, refused to drive or not, has them
                assert fingerprint(point_reduction_arguments(view, model)) == REDUCTION_TYPES
            if record == 0 and index == 0:
                assert got.impacts.shape[0] > BATCH_IMPACT_CAPACITY


def test_the_parent_compiles_the_point_reduction_a_worker_uses():
    """``warm_kernels`` compiles ``reduce_run`` on a dummy run: its argument types must be
    those of a real point, or every worker compiles a second specialisation (a fresh
    process, so that nothing else has loaded it)."""
    import subprocess
    import sys
    from pathlib import Path

    code = f"""
import tomllib
import numpy as np
from vibroimpact.kernels.strobe import reduce_run
from vibroimpact.sweep import sweep_from_dict
from vibroimpact.sweep.kinds import SWEEP_KINDS
from vibroimpact.sweep.points import warm_kernels
spec = sweep_from_dict(tomllib.loads({(GRID + SCENE)!r}))
warm_kernels(spec)
before = len(reduce_run.signatures)
SWEEP_KINDS["bifurcation"].compute(spec, spec.n_modes_max, ((np.arange(4), False, None),))
print(before, len(reduce_run.signatures))
"""
    src = str(Path(__file__).resolve().parents[1] / "src")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**__import__("os").environ, "PYTHONPATH": src}, timeout=600)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["1", "1"]
