"""Damaged or foreign checkpoint files: each is named in one warning and its chunk is
recomputed, so a resumed sweep equals a clean run bit for bit; a checkpoint directory that
cannot be used at all is refused before any work with the command that fixes it."""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import shutil
import unittest.mock

import numpy as np
import pytest
import xarray as xr

from vibroimpact.sweep import kinds, plan_chunks, run_sweep, sweep_from_dict

PI2 = math.pi ** 2

TEXT = f"""\
[sweep]
parameter = "forcing.omega"
start = {0.7 * PI2!r}
stop = {1.1 * PI2!r}
num = 6
continuation = "up"
transient_periods = 6
record_periods = 4
chunks = 3

[beam]
modes = 2
damping = 0.02

[forcing]
amplitude = 72.0
omega = 9.869604401089358
"""


def spec_of(text):
    import tomllib

    return sweep_from_dict(tomllib.loads(text), text=text, source="ck.toml")


@pytest.fixture(scope="module")
def spec():
    return spec_of(TEXT)


@pytest.fixture(scope="module")
def clean(spec):
    return run_sweep(spec, jobs=1).drop_vars("wall_time")


def interrupted(spec, tmp_path):
    """A checkpoint directory with every chunk finished (a sweep killed before writing)."""
    parts = tmp_path / "out.nc.parts"
    run_sweep(spec, checkpoint_dir=parts)
    names = sorted(f for f in os.listdir(parts) if f.startswith("chunk-"))
    assert len(names) == len(plan_chunks(spec)) == 3
    return parts


def resume_counting(spec, parts):
    """Resume; returns (Dataset without wall_time, the chunk ids computed again)."""
    computed = []
    real = kinds.SWEEP_KINDS["bifurcation"]

    def counting(work, n_modes, pieces):
        computed.append(pieces)
        return real.compute(work, n_modes, pieces)

    with unittest.mock.patch.dict(kinds.SWEEP_KINDS,
                                  bifurcation=dataclasses.replace(real, compute=counting)):
        ds = run_sweep(spec, checkpoint_dir=parts, resume=True)
    point_ids = [tuple(tuple(piece[0]) for piece in pieces) for pieces in computed]
    ids = {c.id for c in plan_chunks(spec) if tuple(tuple(p[0]) for p in c.pieces) in point_ids}
    assert len(ids) == len(computed)
    return ds.drop_vars("wall_time"), ids


def assert_bit_identical(ds, clean):
    xr.testing.assert_identical(ds, clean)
    for name, var in clean.data_vars.items():
        if var.dtype.kind == "f":
            assert ds[name].values.tobytes() == var.values.tobytes(), name


def truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def empty(path):
    path.write_bytes(b"")


def flip_byte(path):
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x5A
    path.write_bytes(bytes(data))


def copy_other_chunk(path):
    shutil.copyfile(path.with_name("chunk-000000.npz"), path)


def drop_a_variable(path):
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k != "strobe"}
    np.savez(path, **arrays)


def wrong_point_ids(path):
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["pid"] = arrays["pid"] + 1
    np.savez(path, **arrays)


DAMAGE = [truncate, empty, flip_byte, copy_other_chunk, drop_a_variable, wrong_point_ids]


@pytest.mark.parametrize("damage", DAMAGE, ids=lambda f: f.__name__)
def test_damaged_chunk_is_named_and_recomputed(tmp_path, spec, clean, caplog, damage):
    parts = interrupted(spec, tmp_path)
    target = parts / "chunk-000001.npz"
    damage(target)
    with caplog.at_level(logging.WARNING, logger="vibroimpact"):
        ds, recomputed = resume_counting(spec, parts)
    assert recomputed == {1}
    assert_bit_identical(ds, clean)
    notices = [r.getMessage() for r in caplog.records if r.name == "vibroimpact"]
    assert len(notices) == 1 and "\n" not in notices[0]
    assert str(target) in notices[0] and "recomputing chunk 1" in notices[0]


def test_chunk_of_another_sweep_is_named_and_recomputed(tmp_path, spec, clean, caplog):
    other = spec_of(TEXT.replace("record_periods = 4", "record_periods = 5"))
    other_parts = tmp_path / "other.nc.parts"
    run_sweep(other, checkpoint_dir=other_parts)
    parts = interrupted(spec, tmp_path)
    target = parts / "chunk-000002.npz"
    shutil.copyfile(other_parts / "chunk-000002.npz", target)
    with caplog.at_level(logging.WARNING, logger="vibroimpact"):
        ds, recomputed = resume_counting(spec, parts)
    assert recomputed == {2}
    assert_bit_identical(ds, clean)
    notices = [r.getMessage() for r in caplog.records if r.name == "vibroimpact"]
    assert len(notices) == 1 and str(target) in notices[0]
    assert "different sweep" in notices[0]


@pytest.mark.parametrize("name", ["chunk-junk.npz", "chunk-000099.npz", "notes.txt"])
def test_stray_file_is_named_and_ignored(tmp_path, spec, clean, caplog, name):
    parts = interrupted(spec, tmp_path)
    os.remove(parts / "chunk-000001.npz")                 # as if killed before chunk 1
    shutil.copyfile(parts / "chunk-000000.npz", parts / name)
    with caplog.at_level(logging.WARNING, logger="vibroimpact"):
        ds, recomputed = resume_counting(spec, parts)
    assert recomputed == {1}                              # only the missing chunk
    assert_bit_identical(ds, clean)
    notices = [r.getMessage() for r in caplog.records if r.name == "vibroimpact"]
    assert len(notices) == 1 and str(parts / name) in notices[0] and "ignoring" in notices[0]


def test_intact_checkpoints_are_all_reused_silently(tmp_path, spec, clean, caplog):
    parts = interrupted(spec, tmp_path)
    with caplog.at_level(logging.WARNING, logger="vibroimpact"):
        ds, recomputed = resume_counting(spec, parts)
    assert recomputed == set()
    assert_bit_identical(ds, clean)
    assert not [r for r in caplog.records if r.name == "vibroimpact"]


def test_two_chunks_that_disagree_are_both_recomputed(tmp_path, spec, clean):
    """With no majority of one set of variables, nothing is trusted."""
    parts = interrupted(spec, tmp_path)
    os.remove(parts / "chunk-000002.npz")
    drop_a_variable(parts / "chunk-000001.npz")
    with np.load(parts / "chunk-000000.npz") as z:         # intact: still loads and checks
        assert "strobe" in z.files
    ds, recomputed = resume_counting(spec, parts)
    assert recomputed == {0, 1, 2}
    assert_bit_identical(ds, clean)


@pytest.mark.parametrize("make, why", [
    (lambda p: p.write_text("not a directory"), "exists and is not a checkpoint directory"),
    (lambda p: (p.mkdir(), (p / "fingerprint.json").write_text("[1, 2")), "is unreadable"),
    (lambda p: (p.mkdir(), (p / "fingerprint.json").write_text("[1, 2]")), "is unreadable"),
    (lambda p: (p.mkdir(), (p / "chunk-000000.npz").write_text("x")), "without fingerprint"),
])
def test_unusable_directory_is_refused_with_the_fix(tmp_path, spec, make, why):
    parts = tmp_path / "out.nc.parts"
    make(parts)
    before = sorted(os.listdir(tmp_path))
    with pytest.raises(ValueError) as info:
        run_sweep(spec, checkpoint_dir=parts, resume=True)
    message = str(info.value)
    assert "\n" not in message and why in message
    assert f"rm -r {parts}" in message
    assert sorted(os.listdir(tmp_path)) == before        # nothing written
