"""``vibroimpact reproduce``: the paper's Figs. 4-13, and the claims they show, checked on the
datasets (not on the pictures).

- collocation (Table 2, R = 1) creates energy at impacts and the result depends on the set;
- the impulse law conserves energy at R = 1 (relative drift < 1e-9);
- impulse and penalty (K = 1e12) agree (impact times / contact starts, velocities);
- R = 0.5 ends above R = 0.8 at the paper's horizon (and below it early on: it depends on
  the horizon);
- the Fig. 8 velocity distributions rebuilt from the engine's modal velocities are
  consistent with the impact records;
- ``reproduce fig13 --quick`` writes the timing dataset and its figure.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
import xarray as xr

import vibroimpact as vi
from vibroimpact import modal
from vibroimpact.cli import main
from vibroimpact.reproduce import (FIGURES, QUICK_T_END, SCENES, check_names, compare_runs,
                                   default_sweeps_dir, reproduce)

PNG = b"\x89PNG\r\n\x1a\n"
PAPER_DIR = default_sweeps_dir()


def _open(path):
    with xr.open_dataset(path) as ds:
        return ds.load()


def _is_png(path):
    with open(path, "rb") as fh:
        return fh.read(8) == PNG


@pytest.fixture(scope="module")
def collocation_run(tmp_path_factory):
    """Figs. 4-8 and 12 with quick horizons (they share their datasets)."""
    out = tmp_path_factory.mktemp("reproduce")
    written = reproduce(["fig4", "fig5", "fig6", "fig7", "fig8", "fig12"], out, quick=True, dpi=50)
    return out, written


def _paper_scene(name):
    return vi.load_scene(PAPER_DIR / SCENES[name][0])


# --------------------------------------------------------------------------- command


def test_registry_and_names():
    assert list(FIGURES) == [f"fig{k}" for k in range(4, 14)]
    assert check_names([]) == list(FIGURES)
    assert check_names(["fig9", "fig4", "fig9"]) == ["fig9", "fig4"]
    with pytest.raises(ValueError, match="unknown figure 'fig3'.*known: fig4"):
        check_names(["fig3"])


def test_unknown_figure_is_a_one_line_error_before_any_work(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["reproduce", "fig4", "figure9", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown figure 'figure9'" in err and "fig9" in err
    assert not out.exists()


def test_output_must_be_a_folder(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("x")
    assert main(["reproduce", "fig7", "-o", str(target), "--quick"]) == 2
    assert "expected a folder" in capsys.readouterr().err


def test_every_scene_file_loads_with_the_papers_parameters():
    for name, (path, _, _) in SCENES.items():
        scene = vi.load_scene(PAPER_DIR / path)
        assert scene.beam.modes == 4 and scene.obstacle.x == 0.5            # Table 1
        assert scene.output.sample_dt is not None
        if name.startswith("free"):
            assert scene.initial.displacement == (-1.01,)                   # Eq. 29
            assert scene.forcing.amplitude == 0.0
        else:
            f = scene.forcing                                                # Table 3
            assert (f.amplitude, f.x, f.omega) == (72.0, 0.5, math.pi**2)
        if scene.obstacle.law == "penalty":
            assert scene.obstacle.stiffness == 1e12
    points = {n: _paper_scene(n).obstacle.points for n in ("free_cp1", "free_cp2", "free_cp3")}
    assert points == {"free_cp1": (0.2, 0.3, 0.7), "free_cp2": (0.15, 0.4, 0.8),
                      "free_cp3": (0.1, 0.35, 0.9)}                          # Table 2


def test_writes_datasets_and_pngs(collocation_run):
    out, written = collocation_run
    names = {os.path.basename(p) for p in written}
    for k in (4, 5, 6, 7, 8, 12):
        assert f"fig{k}.png" in names and _is_png(out / f"fig{k}.png")
        # the caption beside the figure, not in it: <name>.txt and the PNG's Description
        caption = (out / f"fig{k}.txt").read_text(encoding="utf-8").strip()
        assert caption.startswith(f"Fig. {k} of") and "QUICK RUN" in caption
        from PIL import Image

        with Image.open(out / f"fig{k}.png") as im:
            assert im.text["Description"].strip() == caption
    for name in ("free_cp1", "free_cp2", "free_cp3", "free_impulse", "free_impulse_r08",
                 "free_impulse_r05"):
        ds = _open(out / f"{name}.nc")
        assert ds.attrs["status"] == "ok" and ds.attrs["reproduce_quick"] == 1
        assert ds["t"].values[-1] == pytest.approx(QUICK_T_END)
        assert {"w", "w_dot", "energy"} <= set(ds.data_vars)
    assert "fig8_velocity_profiles.nc" in names
    assert len(written) == len(set(written))          # shared datasets written once


def test_cli_quick_run(tmp_path, capsys):
    out = tmp_path / "new"
    assert main(["reproduce", "fig7", "--quick", "--dpi", "40", "-o", str(out)]) == 0
    assert "reproduced fig7" in capsys.readouterr().out
    assert _is_png(out / "fig7.png")
    assert sorted(p.name for p in out.glob("*.nc")) == ["free_cp1.nc", "free_cp2.nc",
                                                         "free_cp3.nc", "free_impulse.nc"]


# --------------------------------------------------------------------------- Figs. 4-8


def test_collocation_creates_energy_and_depends_on_the_set(collocation_run):
    out, _ = collocation_run
    finals = []
    for name in ("free_cp1", "free_cp2", "free_cp3"):
        ds = _open(out / f"{name}.nc")
        e0 = ds.attrs["energy_initial"]
        gain = ds.energy_after.values - ds.energy_before.values
        assert np.any(gain > 1e-3 * e0), name               # some impacts create energy
        assert ds.attrs["energy_final"] > 1.05 * e0, name    # R = 1, yet energy grew by > 5 %
        assert np.max(ds.energy.values) > 1.05 * e0
        finals.append(ds.attrs["energy_final"])
    # the three sets give three different results (37.4, 31.1, 26.9 at t = 3)
    for a, b in ((0, 1), (0, 2), (1, 2)):
        assert abs(finals[a] - finals[b]) > 0.05 * finals[a]
    # and not only the energy: the first impacts agree in time, the next ones do not
    t = [_open(out / f"free_cp{k}.nc").impact_time.values for k in (1, 2, 3)]
    assert t[0][0] == t[1][0] == t[2][0]
    assert abs(t[0][1] - t[1][1]) > 1e-3 and abs(t[1][1] - t[2][1]) > 1e-3


def test_energy_conserved_at_R_equal_1(collocation_run):
    out, _ = collocation_run
    ds = _open(out / "free_impulse.nc")
    e0 = ds.attrs["energy_initial"]
    assert np.max(np.abs(ds.energy.values - e0)) / e0 < 1e-9
    assert np.max(np.abs(ds.energy_after.values - ds.energy_before.values)) / e0 < 1e-9
    assert abs(ds.attrs["energy_residual"]) < 1e-9
    assert ds.sizes["impact"] == 5


def test_velocity_profiles_consistent_with_the_impacts(collocation_run):
    out, _ = collocation_run
    prof = _open(out / "fig8_velocity_profiles.nc")
    assert list(prof.case.values) == ["CP1", "CP2", "CP3", "impulse"]
    x = prof.x.values
    i_stop = int(np.argmin(np.abs(x - 0.5)))
    for case, name in zip(prof.case.values, ("free_cp1", "free_cp2", "free_cp3", "free_impulse")):
        run = _open(out / f"{name}.nc")
        p = prof.sel(case=case)
        v_before, v_after = run.velocity_before.values[0], run.velocity_after.values[0]
        assert float(p.stop_velocity_before) == pytest.approx(v_before, rel=1e-6)
        assert float(p.stop_velocity_after) == pytest.approx(v_after, rel=1e-6)
        assert float(p.velocity_after[i_stop]) == pytest.approx(-v_before, rel=1e-6)   # R = 1
        assert float(p.energy_before) == pytest.approx(run.energy_before.values[0], rel=1e-9)
        assert float(p.energy_after) == pytest.approx(run.energy_after.values[0], rel=1e-9)
        points = _paper_scene(name).obstacle.points
        if points:       # Eq. 14: the velocity is unchanged at the collocation points
            phi = modal.mode_shapes(np.asarray(points), 4)
            np.testing.assert_allclose(phi @ p.eta_dot_after.values, phi @ p.eta_dot_before.values,
                                       rtol=0, atol=1e-6)
            assert float(p.energy_after) > float(p.energy_before) * 1.01   # created at impact 1
        else:
            assert float(p.energy_after) == pytest.approx(float(p.energy_before), rel=1e-12)
    # the pre-impact state is the same for every case (same flight up to the first impact)
    v = prof.velocity_before.values
    np.testing.assert_allclose(v, np.broadcast_to(v[0], v.shape), rtol=0, atol=1e-9)


# --------------------------------------------------------------------------- Fig. 12


def test_R05_ends_above_R08_at_the_papers_horizon():
    """The paper's observation holds at our horizon t = 10 -- but only from t ~ 3 on."""
    r08, r05 = _paper_scene("free_impulse_r08"), _paper_scene("free_impulse_r05")
    t_end = r08.solver.t_end
    assert t_end == r05.solver.t_end == 10.0
    d08, d05 = vi.simulate(r08), vi.simulate(r05)
    e08, e05 = d08.attrs["energy_final"], d05.attrs["energy_final"]
    assert e05 > e08                                            # 24.566 > 24.469
    assert e05 - e08 > 1e-3 * e05
    # why (the paper's explanation): R = 0.5 loses more at the first impact ...
    e0 = d08.attrs["energy_initial"]
    assert e0 - d05.energy_after.values[0] > 2 * (e0 - d08.energy_after.values[0])
    # ... and then loses much less: its later impacts are weak (v -> 0 at x_i)
    later08 = d08.energy_after.values[0] - e08
    later05 = d05.energy_after.values[0] - e05
    assert later05 < 0.5 * later08
    # Over [0, 10] both have 16 impacts (the paper says R = 0.8 has more: true only on longer
    # horizons, e.g. 24 vs 18 by t = 15); the weak impacts, not the count, make the difference.
    assert d08.sizes["impact"] == d05.sizes["impact"] == 16
    # At a short horizon the order is reversed: the observation depends on the horizon.
    e08_2 = vi.simulate(r08, t_end=2.0).attrs["energy_final"]
    e05_2 = vi.simulate(r05, t_end=2.0).attrs["energy_final"]
    assert e05_2 < e08_2


def test_fig12_dataset_energies(collocation_run):
    out, _ = collocation_run
    e = {n: _open(out / f"{n}.nc") for n in ("free_impulse", "free_impulse_r08", "free_impulse_r05")}
    e0 = e["free_impulse"].attrs["energy_initial"]
    for name in ("free_impulse_r08", "free_impulse_r05"):
        energy = e[name].energy.values
        assert np.all(np.diff(energy) <= 1e-12 * e0)            # R < 1: never gains energy
        assert energy[-1] < e0
    # at the quick horizon t = 3 the R = 0.5 beam is already above the R = 0.8 one
    assert e["free_impulse_r05"].attrs["energy_final"] > e["free_impulse_r08"].attrs["energy_final"]


# --------------------------------------------------------------------------- Figs. 9-11


def test_impulse_and_penalty_agree(tmp_path):
    written = reproduce(["fig9", "fig10", "fig11"], tmp_path, quick=True, dpi=50)
    for k in (9, 10, 11):
        assert _is_png(tmp_path / f"fig{k}.png")
    assert len([p for p in written if p.endswith(".nc")]) == 4
    for case in ("free", "forced"):
        imp = _open(tmp_path / f"{case}_impulse.nc")
        pen = _open(tmp_path / f"{case}_penalty.nc")
        assert pen.attrs["law"] == "penalty" and pen.attrs["status"] == "ok"
        assert {"contact_duration", "max_penetration"} <= set(pen.data_vars)
        c = compare_runs(imp, pen)
        assert c["impacts_ref"] == c["impacts_other"] >= 5, (case, c)
        # measured (quick horizon): |dt| 4e-6 / 1.6e-6, velocities 7e-5 / 4e-5 relative
        assert c["time_abs"] < 2e-5, (case, c)
        assert c["time_abs"] < 2 * c["contact_duration_sum"], (case, c)   # of that order
        assert c["velocity_before_rel"] < 5e-4 and c["velocity_after_rel"] < 5e-4, (case, c)
        assert c["first_velocity_after_rel"] < 1e-7, (case, c)       # measured 2e-9
        assert c["w_rel"] < 5e-4 and c["w_dot_rel"] < 5e-4, (case, c)
        # contact: pi / sqrt(K U) long, U = 4; penetration ~ v / sqrt(K U)
        k_u = 1e12 * imp.attrs["unit_velocity"]
        np.testing.assert_allclose(pen.contact_duration.values, math.pi / math.sqrt(k_u), rtol=1e-3)
        np.testing.assert_allclose(pen.max_penetration.values,
                                   np.abs(pen.velocity_before.values) / math.sqrt(k_u), rtol=1e-2)


def test_impulse_and_penalty_agree_at_the_full_horizon():
    """Measured over the figures' horizons (t = 10 free, 5 forced): the per-contact time
    shifts add up (|dt| 2.7e-5 / 2.0e-5) and the velocities differ by 2e-4 / 9e-4 relative."""
    for case, tol in (("free", 1e-3), ("forced", 3e-3)):
        imp = vi.simulate(_paper_scene(f"{case}_impulse"))
        pen = vi.simulate(_paper_scene(f"{case}_penalty"))
        c = compare_runs(imp, pen)
        assert c["impacts_ref"] == c["impacts_other"]
        assert c["time_abs"] < 2 * c["contact_duration_sum"]
        assert c["velocity_before_rel"] < tol and c["velocity_after_rel"] < tol, (case, c)
        assert c["w_rel"] < tol, (case, c)


# --------------------------------------------------------------------------- Fig. 13


def test_fig13_quick_writes_the_timing_dataset_and_figure(tmp_path):
    written = reproduce(["fig13"], tmp_path, quick=True, dpi=50)
    assert sorted(os.path.basename(p) for p in written) == ["fig13.png", "fig13.txt",
                                                             "fig13_timing.nc"]
    assert (tmp_path / "fig13.txt").read_text(encoding="utf-8").startswith("Fig. 13 of")
    assert _is_png(tmp_path / "fig13.png")
    ds = _open(tmp_path / "fig13_timing.nc")
    assert ds.attrs["kind"] == "timing" and ds.attrs["reproduce_quick"] == 1
    assert {"law", "solver", "modes"} <= set(ds.dims) and ds.sizes["modes"] == 2
    assert "impulse" in ds.law.values and "exact" in ds.solver.values
    assert np.all(np.isfinite(ds.wall_time_median.sel(law="impulse", solver="exact").values))


def test_quick_horizon_is_shorter_than_the_papers():
    for name in SCENES:
        assert _paper_scene(name).solver.t_end > QUICK_T_END
