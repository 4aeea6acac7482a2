"""The ``vibroimpact sweep`` and ``vibroimpact plot`` commands.

User errors: one line on stderr, exit status 2, no output file and no checkpoint directory.
The kill test runs the command in a subprocess, SIGKILLs it once a checkpoint exists, resumes
and compares with an uninterrupted run exactly.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr

from vibroimpact.cli import main
from vibroimpact.sweep import load_sweep, plan_chunks, run_sweep

PI2 = math.pi**2

SCENE = """\
[beam]
modes = 4
damping = 0.02

[obstacle]
x = 0.5
restitution = 0.8

[forcing]
amplitude = 72.0
x = 0.5
omega = 9.869604401089358
"""

SWEEP = f"""\
[sweep]
parameter = "forcing.omega"
start = {0.6 * PI2!r}
stop = {2.8 * PI2!r}
num = 8
continuation = "both"
transient_periods = 15
record_periods = 8
chunks = 2
"""

PNG = b"\x89PNG\r\n\x1a\n"


def write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def run_cli(capsys, *args):
    try:
        code = main(list(args))
    except SystemExit as exc:          # argparse usage errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def assert_user_error(code, err, *parts):
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vibroimpact: error:"), err
    assert "Traceback" not in err
    for part in parts:
        assert part in lines[0], lines[0]


def test_sweep_then_plot(tmp_path, capsys):
    sweep = write(tmp_path, SWEEP + SCENE)
    out_nc = str(tmp_path / "out.nc")
    code, out, err = run_cli(capsys, "sweep", sweep, "-o", out_nc, "--jobs", "1")
    assert code == 0, err
    assert "wrote" in out and "continuation both" in out
    assert "pt/s" in err or "pt" in err                      # tqdm progress on stderr
    assert not os.path.exists(out_nc + ".parts")            # checkpoints removed at the end
    with xr.open_dataset(out_nc) as ds:                      # plain xarray opens it
        assert ds.strobe_w.dims == ("direction", "omega", "period")
        assert ds.attrs["kind"] == "bifurcation"
    fig = str(tmp_path / "fig.png")
    code, out, err = run_cli(capsys, "plot", out_nc, "-o", fig)
    assert code == 0, err
    with open(fig, "rb") as fh:
        assert fh.read(8) == PNG
    assert os.path.getsize(fig) > 10_000


def test_quiet_prints_nothing(tmp_path, capsys):
    sweep = write(tmp_path, SWEEP.replace('"both"', '"none"') + SCENE)
    code, out, err = run_cli(capsys, "sweep", sweep, "-o", str(tmp_path / "o.nc"), "--quiet")
    assert code == 0 and out == "" and err == ""


def test_timing_sweep_and_plot(tmp_path, capsys):
    text = ('kind = "timing"\n' + SCENE + "\n[solver]\nt_end = 0.5\n\n"
            '[sweep]\nlaws = ["impulse", "penalty"]\nmodes = [1, 2, 3]\nrepeats = 2\nerror_samples = 20\n')
    sweep = write(tmp_path, text)
    out_nc = str(tmp_path / "t.nc")
    code, out, err = run_cli(capsys, "sweep", sweep, "-o", out_nc, "--quiet")
    assert code == 0, err
    with xr.open_dataset(out_nc) as ds:
        assert ds.wall_time.dims == ("law", "solver", "modes", "setting", "repeat")
        assert ds.sizes["setting"] == 1 and "missed_impacts" in ds
    fig = str(tmp_path / "t.png")
    assert run_cli(capsys, "plot", out_nc, "-o", fig, "--quiet")[0] == 0
    with open(fig, "rb") as fh:
        assert fh.read(8) == PNG


def test_grid_plot(tmp_path, capsys):
    text = (f'[sweep]\nparameter = "forcing.omega"\nvalues = [{0.8 * PI2!r}, {1.9 * PI2!r}, {2.6 * PI2!r}]\n'
            'transient_periods = 5\nrecord_periods = 4\n'
            '[sweep.grid]\nparameter = "forcing.amplitude"\nvalues = [60.0, 72.0]\n' + SCENE)
    out_nc = str(tmp_path / "g.nc")
    assert run_cli(capsys, "sweep", write(tmp_path, text), "-o", out_nc, "--quiet")[0] == 0
    fig = str(tmp_path / "g.png")
    assert run_cli(capsys, "plot", out_nc, "-o", fig, "--quiet")[0] == 0
    with open(fig, "rb") as fh:
        assert fh.read(8) == PNG


@pytest.mark.parametrize("args, parts", [
    (["--jobs", "0"], ["--jobs", "must be >= 1"]),
    (["--scheduler", "tcp://127.0.0.1:1", "--dask-local", "1"], ["cannot be combined"]),
    (["--jobs", "2", "--dask-local", "1"], ["--jobs cannot be combined"]),
])
def test_bad_options(tmp_path, capsys, args, parts):
    sweep = write(tmp_path, SWEEP + SCENE)
    out_nc = str(tmp_path / "out.nc")
    code, out, err = run_cli(capsys, "sweep", sweep, "-o", out_nc, *args)
    assert_user_error(code, err, *parts)
    assert not os.path.exists(out_nc) and not os.path.exists(out_nc + ".parts")


def test_bad_sweep_file_is_one_line(tmp_path, capsys):
    sweep = write(tmp_path, SWEEP.replace("num = 8", "num = -3") + SCENE)
    out_nc = str(tmp_path / "out.nc")
    code, out, err = run_cli(capsys, "sweep", sweep, "-o", out_nc)
    assert_user_error(code, err, "sweep.num = -3")
    assert not os.path.exists(out_nc) and not os.path.exists(out_nc + ".parts")
    code, out, err = run_cli(capsys, "sweep", str(tmp_path / "nope.toml"), "-o", out_nc)
    assert_user_error(code, err, "sweep file not found")
    code, out, err = run_cli(capsys, "sweep", sweep.replace("s.toml", "x.toml"), "-o",
                             str(tmp_path / "no" / "dir" / "o.nc"))
    assert_user_error(code, err)


def test_dask_local(tmp_path, capsys):
    pytest.importorskip("distributed")
    text = SWEEP.replace("num = 8", "num = 3").replace('"both"', '"none"') + SCENE
    sweep = write(tmp_path, text)
    out_nc = str(tmp_path / "d.nc")
    code, out, err = run_cli(capsys, "sweep", sweep, "-o", out_nc, "--dask-local", "1", "--quiet")
    assert code == 0, err
    local = run_sweep(load_sweep(sweep))
    with xr.open_dataset(out_nc) as ds:
        xr.testing.assert_identical(ds.load().drop_vars("wall_time"), local.drop_vars("wall_time"))


def test_unreachable_scheduler(tmp_path, capsys):
    pytest.importorskip("distributed")
    import dask

    sweep = write(tmp_path, SWEEP + SCENE)
    out_nc = str(tmp_path / "out.nc")
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        code, out, err = run_cli(capsys, "sweep", sweep, "-o", out_nc, "--scheduler",
                                 "tcp://127.0.0.1:9", "--quiet")
    assert_user_error(code, err, "--scheduler tcp://127.0.0.1:9: cannot connect")
    assert not os.path.exists(out_nc) and not os.path.exists(out_nc + ".parts")


def test_plot_errors(tmp_path, capsys):
    code, out, err = run_cli(capsys, "plot", str(tmp_path / "missing.nc"), "-o", str(tmp_path / "f.png"))
    assert_user_error(code, err, "dataset file not found")
    not_sweep = tmp_path / "plain.nc"
    xr.Dataset({"a": ("x", np.arange(3.0))}).to_netcdf(not_sweep)
    code, out, err = run_cli(capsys, "plot", str(not_sweep), "-o", str(tmp_path / "f.png"))
    assert_user_error(code, err, "not a vibroimpact sweep dataset")
    code, out, err = run_cli(capsys, "plot", str(not_sweep), "-o", str(tmp_path / "f.xyz"))
    assert_user_error(code, err, "unknown figure format")
    assert not os.path.exists(tmp_path / "f.png")


def _interrupted_file(spec, path, fraction=0.5):
    """The output file of a run stopped after ``fraction`` of its chunks (in plan order)."""
    from vibroimpact.sweep.kinds import SWEEP_KINDS
    from vibroimpact.sweep.stream import SweepFile

    chunks = plan_chunks(spec)
    sink = SweepFile.open(path, spec, False)
    for c in chunks[: max(1, int(len(chunks) * fraction))]:
        sink.write(SWEEP_KINDS[spec.kind].compute(spec, spec.n_modes_max,
                                                  tuple((p[0], p[1], None) for p in c.pieces)))
    sink.close()


def test_an_unfinished_output_needs_resume(tmp_path, capsys):
    sweep = write(tmp_path, SWEEP.replace('"both"', '"none"') + SCENE)
    out_nc = str(tmp_path / "out.nc")
    _interrupted_file(load_sweep(sweep), out_nc)
    before = open(out_nc, "rb").read()
    code, out, err = run_cli(capsys, "sweep", sweep, "-o", out_nc)
    assert_user_error(code, err, "unfinished run of this sweep", "rerun with --resume")
    write(tmp_path, SWEEP.replace('"both"', '"none"').replace("num = 8", "num = 9") + SCENE)
    code, out, err = run_cli(capsys, "sweep", sweep, "-o", out_nc, "--resume")
    assert_user_error(code, err, "--resume", "different sweep", "delete it")
    assert open(out_nc, "rb").read() == before          # refused: the file is untouched
    with open(out_nc, "r+b") as fh:                      # damaged: refused, with the fix
        fh.truncate(os.path.getsize(out_nc) // 2)
    code, out, err = run_cli(capsys, "sweep", sweep, "-o", out_nc, "--resume")
    assert_user_error(code, err, "--resume", "cannot be opened as netCDF", "delete it")


KILL_SWEEP = f"""\
[sweep]
parameter = "forcing.omega"
start = {0.6 * PI2!r}
stop = {1.4 * PI2!r}
num = 48
transient_periods = 300
record_periods = 16
chunks = 48
"""


def _points_done(path):
    """Points with a status other than not_run in a file another process is writing."""
    import netCDF4

    try:
        with netCDF4.Dataset(path) as nc:
            return int(np.sum(nc.variables["status"][:] != -3))
    except (OSError, KeyError, RuntimeError):
        return 0


def sigkill_once(sweep, output, started, timeout=120):
    """Run ``vibroimpact sweep SWEEP -o OUTPUT`` in a process and SIGKILL it as soon as
    ``started()`` (some points are in the output)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "vibroimpact.cli", "sweep", sweep, "-o", output,
                             "--jobs", "1", "--quiet"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, env=env)
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and proc.poll() is None:
            if started():
                break
            time.sleep(0.01)
        assert proc.poll() is None, proc.stderr.read().decode()
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL


def test_resume_after_sigkill(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("HDF5_USE_FILE_LOCKING", "FALSE")    # read while the run writes
    sweep = write(tmp_path, KILL_SWEEP + SCENE)
    out_nc = str(tmp_path / "out.nc")
    n_points = load_sweep(sweep).n_points
    sigkill_once(sweep, out_nc, lambda: os.path.exists(out_nc) and _points_done(out_nc) > 0)
    with xr.open_dataset(out_nc) as killed:          # a valid file with the finished points
        flags = dict(zip(killed.status.attrs["flag_values"].tolist(),
                         killed.status.attrs["flag_meanings"].split()))
        names = [flags[int(c)] for c in killed.status.values]
        assert 1 <= names.count("ok") and 1 <= names.count("not_run") < n_points
        assert np.all(np.isnan(killed.strobe_w.values[np.array(names) == "not_run"]))
        assert np.all(np.isfinite(killed.strobe_w.values[np.array(names) == "ok"]))
    code, out, err = run_cli(capsys, "sweep", sweep, "-o", out_nc, "--resume", "--jobs", "2", "--quiet")
    assert code == 0, err
    uninterrupted = run_sweep(load_sweep(sweep), jobs=1)
    with xr.open_dataset(out_nc) as resumed:
        resumed.load()
        xr.testing.assert_identical(resumed.drop_vars("wall_time"),
                                    uninterrupted.drop_vars("wall_time"))
