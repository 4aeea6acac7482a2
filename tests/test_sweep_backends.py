"""The loky backend batches chunks per dispatch (sweep/backends.py, LOKY_BATCH_SIZE): every
chunk still comes back exactly once, each checkpointed, and the result is bit-identical to
the in-process run, batched or not."""

import numpy as np
import pytest

from vibroimpact.sweep import backends, run_sweep, sweep_from_dict
from vibroimpact.sweep.backends import Backend


def _spec(points, chunks):
    return sweep_from_dict({
        "beam": {"modes": 4, "damping": 0.02}, "obstacle": {"restitution": 0.8},
        "forcing": {"amplitude": 72.0, "omega": 8.0},
        "sweep": {"parameter": "forcing.omega", "start": 5.0, "stop": 20.0, "num": points,
                  "continuation": "none", "transient_periods": 6, "record_periods": 4,
                  "chunks": chunks}})


@pytest.mark.parametrize("batch", [1, "auto", 5])
def test_every_task_comes_back_once_whatever_the_batch(monkeypatch, batch):
    monkeypatch.setattr(backends, "LOKY_BATCH_SIZE", batch)
    tasks = [(lambda spec, n, pieces: {"x": np.array([spec * spec])}, k, 0, k, ())
             for k in range(37)]
    with Backend(2, None, None) as backend:
        got = dict(backend.map(tasks))
    assert sorted(got) == list(range(37))
    assert all(got[k]["x"][0] == k * k for k in got)


@pytest.mark.parametrize("batch", [1, "auto"])
def test_batched_sweep_is_bit_identical_and_checkpoints_every_chunk(tmp_path, monkeypatch,
                                                                     batch):
    spec = _spec(48, 24)
    ref = run_sweep(spec, jobs=1)
    monkeypatch.setattr(backends, "LOKY_BATCH_SIZE", batch)
    parts = tmp_path / "parts"
    ds = run_sweep(spec, jobs=2, checkpoint_dir=parts)
    for name in ref.data_vars:
        if name != "wall_time":
            np.testing.assert_array_equal(ds[name].values, ref[name].values, err_msg=name)
    assert len(list(parts.glob("*.npz"))) == 24

