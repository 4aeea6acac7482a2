"""The streamed output as a zarr store (``-o OUT.zarr``): the netCDF file's content, written
chunk by chunk, resumed from itself, and refused where the netCDF file is."""

from __future__ import annotations

import builtins
import os
import shutil

import numpy as np
import pytest
import xarray as xr

from test_stream import CHAIN, GRID, _write_some, spec_of
from vibroimpact.sweep import run_sweep
from vibroimpact.sweep.stream import _regions

pytest.importorskip("zarr")
pytest.importorskip("dask.array")


def _as_netcdf_reads(ds: xr.Dataset) -> xr.Dataset:
    """zarr v3 reads strings as numpy's StringDType, netCDF as object: the one dtype that
    differs, made object here (values compared as they are)."""
    out = ds.load().copy()
    for name in list(out.variables):
        if out[name].dtype.kind in "TU":
            out[name] = out[name].astype(object)
    return out


def _tree(path) -> dict:
    """Every file of a store and its bytes."""
    files = {}
    for root, _, names in os.walk(path):
        for name in names:
            full = os.path.join(root, name)
            with open(full, "rb") as fh:
                files[os.path.relpath(full, path)] = fh.read()
    return files


@pytest.mark.parametrize("text", [GRID, CHAIN], ids=["grid", "chains"])
def test_the_zarr_store_holds_the_netcdf_file(tmp_path, text):
    spec = spec_of(text)
    run_sweep(spec, output=str(tmp_path / "out.nc")).close()
    with run_sweep(spec, output=str(tmp_path / "out.zarr"), jobs=2) as returned:
        assert returned.sizes == xr.open_dataset(tmp_path / "out.nc").sizes
    store = xr.open_zarr(tmp_path / "out.zarr")
    netcdf = xr.open_dataset(tmp_path / "out.nc")
    for name in netcdf.variables:        # strings: StringDType in zarr, the rest as netCDF
        kind = netcdf[name].dtype.kind
        assert (store[name].dtype.kind == "T") if kind in "OU" else (
            store[name].dtype == netcdf[name].dtype), name
    assert store.strobe_w.encoding["_FillValue"] != store.strobe_w.encoding["_FillValue"]
    assert "_FillValue" not in store.status.encoding        # integers are not masked
    assert store.status.attrs["flag_values"] == netcdf.status.attrs["flag_values"].tolist()
    xr.testing.assert_identical(_as_netcdf_reads(store).drop_vars("wall_time"),
                                _as_netcdf_reads(netcdf).drop_vars("wall_time"))
    assert np.array_equal(store.wall_time.isnull(), netcdf.wall_time.isnull())


def test_the_metadata_is_consolidated(tmp_path):
    import zarr

    path = str(tmp_path / "out.zarr")
    _write_some(spec_of(GRID), path, 0.5)
    group = zarr.open_consolidated(path)
    assert set(group.array_keys()) >= {"status", "strobe_w", "omega", "amplitude"}
    with xr.open_zarr(path, consolidated=True) as ds:      # the counts after the last chunk
        names = dict(zip(ds.status.attrs["flag_values"],
                         ds.status.attrs["flag_meanings"].split()))
        codes, counts = np.unique(ds.status.values, return_counts=True)
        assert ds.attrs["statuses"] == ", ".join(f"{names[int(c)]} {n}" for c, n in
                                                 sorted(zip(codes, counts)))


@pytest.mark.parametrize("text", [GRID, CHAIN], ids=["grid", "chains"])
def test_a_stopped_store_is_valid_and_resumes_to_the_uninterrupted_result(tmp_path, text):
    spec = spec_of(text)
    path = str(tmp_path / "out.zarr")
    _write_some(spec, path, 0.5)
    with xr.open_zarr(path) as stopped:
        names = dict(zip(stopped.status.attrs["flag_values"],
                         stopped.status.attrs["flag_meanings"].split()))
        status = np.vectorize(lambda c: names[int(c)])(stopped.status.values)
        left = status == "not_run"
        assert 0 < np.sum(left) < spec.n_points
        assert np.all(np.isnan(stopped.strobe_w.values[left]))
        assert np.all(np.isfinite(stopped.periods_reached.values[~left]))
        assert np.all(stopped.orbit_period.values[left] == 0)
        assert np.all(stopped.message.values[left] == "")
    with pytest.raises(ValueError, match=f"^{path}: holds an unfinished run of this sweep"):
        run_sweep(spec, output=path)
    with run_sweep(spec, output=path, resume=True, jobs=2) as resumed:
        xr.testing.assert_identical(_as_netcdf_reads(resumed).drop_vars("wall_time"),
                                    run_sweep(spec).drop_vars("wall_time"))


def test_resume_refuses_another_sweeps_store_and_a_damaged_one(tmp_path):
    path = str(tmp_path / "out.zarr")
    _write_some(spec_of(GRID), path, 0.3)
    before = _tree(path)
    other = spec_of(GRID.replace("num = 7", "num = 8"))
    with pytest.raises(ValueError, match=f"^--resume: {path} was written by a different sweep"):
        run_sweep(other, output=path, resume=True)
    assert _tree(path) == before
    broken = str(tmp_path / "broken.zarr")
    shutil.copytree(path, broken)
    with open(os.path.join(broken, "zarr.json"), "w") as fh:
        fh.write("{not json")
    with pytest.raises(ValueError, match=f"^--resume: {broken} cannot be opened as zarr") as err:
        run_sweep(spec_of(GRID), output=broken, resume=True)
    assert "\n" not in str(err.value)
    empty = tmp_path / "empty.zarr"
    empty.mkdir()
    with pytest.raises(ValueError, match=f"^--resume: {empty} "):
        run_sweep(spec_of(GRID), output=str(empty), resume=True)


def test_a_new_run_replaces_a_finished_store_but_no_other_directory(tmp_path):
    path = str(tmp_path / "out.zarr")
    run_sweep(spec_of(GRID), output=path).close()
    with run_sweep(spec_of(GRID.replace("num = 7", "num = 4")), output=path) as again:
        assert again.sizes["omega"] == 4
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".")]     # no leftovers
    mine = tmp_path / "data.zarr"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    with pytest.raises(ValueError, match=f"^-o {mine}: exists and is not a vibroimpact sweep"):
        run_sweep(spec_of(GRID), output=str(mine))
    assert (mine / "notes.txt").read_text() == "keep me"


def test_a_timing_sweep_refuses_zarr_output(tmp_path):
    spec = spec_of('kind = "timing"\n[sweep]\nlaws = ["impulse"]\nmethods = ["exact"]\n'
                   'modes = [2]\n')
    with pytest.raises(ValueError, match="zarr output is for bifurcation sweeps"):
        run_sweep(spec, output=str(tmp_path / "t.zarr"))
    assert not os.listdir(tmp_path)


def test_without_zarr_the_error_names_the_extra_before_any_work(tmp_path, monkeypatch):
    real = builtins.__import__

    def no_zarr(name, *args, **kwargs):
        if name == "zarr" or name.startswith("zarr."):
            raise ImportError("No module named 'zarr'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_zarr)
    path = str(tmp_path / "out.zarr")
    with pytest.raises(ValueError, match=r"^-o .*out\.zarr: zarr output needs the optional "
                                         r"zarr extra: pip install 'vibroimpact\[zarr\]'$"):
        run_sweep(spec_of(GRID), output=path)
    assert not os.listdir(tmp_path)


@pytest.mark.parametrize("text", [GRID, CHAIN], ids=["grid", "chains"])
def test_the_regions_of_a_chunk_cover_its_points_once_in_place(text):
    """Each region's block puts every row at its point's place (against unflat, the one
    definition of a point's place), and a grid chunk makes at most three regions."""
    from vibroimpact.sweep.bifurcation import unflat

    spec = spec_of(text.replace("num = 7", "num = 5"))
    both = spec.continuation == "both"
    rng = np.random.default_rng(3)
    for _ in range(20):
        a, b = np.sort(rng.choice(spec.n_points + 1, 2, replace=False))
        pid = np.arange(a, b)
        regions = _regions(spec, pid)
        if spec.continuation == "none":
            assert len(regions) <= 3
        seen = np.zeros((spec.shape[0], spec.shape[1], spec.shape[2]), dtype=np.int64) - 1
        for region in regions:
            block = region.block(pid)
            index = region.index if both else (slice(0, 1),) + region.index
            if len(spec.axes) == 1:
                index = index + (slice(0, 1),)
                block = block[..., None]
            if not both:
                block = block[None]
            assert np.all(seen[index] == -1)
            seen[index] = block
        for p in pid:
            d, i, j = unflat(spec, int(p))
            assert seen[d, i, j] == p
        assert np.sum(seen >= 0) == pid.size


def _points_done(path) -> int:
    """Points with a status other than not_run in a store another process is writing."""
    import zarr

    try:
        return int(np.sum(zarr.open_group(path, mode="r", use_consolidated=False)["status"][...]
                          != -3))
    except (OSError, ValueError, KeyError):
        return 0


def test_the_cli_resumes_a_killed_zarr_run(tmp_path, capsys):
    from test_cli_sweep import KILL_SWEEP, SCENE, run_cli, sigkill_once, write
    from vibroimpact.sweep import load_sweep

    sweep = write(tmp_path, KILL_SWEEP + SCENE)
    out = str(tmp_path / "out.zarr")
    sigkill_once(sweep, out, lambda: os.path.isdir(out) and _points_done(out) > 0)
    with xr.open_zarr(out, consolidated=True) as killed:     # valid, with the finished points
        flags = dict(zip(killed.status.attrs["flag_values"],
                         killed.status.attrs["flag_meanings"].split()))
        names = np.array([flags[int(c)] for c in killed.status.values])
        assert 1 <= np.sum(names == "ok") and 1 <= np.sum(names == "not_run") < names.size
        assert np.all(np.isnan(killed.strobe_w.values[names == "not_run"]))
        assert np.all(np.isfinite(killed.strobe_w.values[names == "ok"]))
    code, _, err = run_cli(capsys, "sweep", sweep, "-o", out, "--quiet")
    assert code == 2 and "unfinished run of this sweep" in err
    code, _, err = run_cli(capsys, "sweep", sweep, "-o", out, "--resume", "--quiet")
    assert code == 0, err
    with xr.open_zarr(out) as resumed:
        xr.testing.assert_identical(_as_netcdf_reads(resumed).drop_vars("wall_time"),
                                    run_sweep(load_sweep(sweep)).drop_vars("wall_time"))
