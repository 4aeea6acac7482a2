"""Figures: what they draw is the dataset's data, labelled with the physics, readable in print,
with the caption beside the image.

Every check reads the drawn artists back (Line2D data, texts, ticks, the PNG's metadata) and
compares them with the dataset's values or with closed forms (Ω/ω₁ = Ω/π², the forcing phase
Ω t mod 2π), never with the plotting code's own helpers.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
import xarray as xr

pytest.importorskip("matplotlib")
from matplotlib.text import Text  # noqa: E402
from PIL import Image  # noqa: E402

import vibroimpact as vi  # noqa: E402
from vibroimpact.cli import main  # noqa: E402
from vibroimpact.io import read_netcdf, write_netcdf  # noqa: E402
from vibroimpact.plot import figure_of, plot_dataset  # noqa: E402
from vibroimpact.scene import scene_from_dict  # noqa: E402
from vibroimpact.sweep import run_sweep, sweep_from_dict  # noqa: E402

try:
    import tomllib
except ImportError:  # pragma: no cover
    import tomli as tomllib

PI2 = math.pi ** 2
PNG = b"\x89PNG\r\n\x1a\n"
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


def sweep(body):
    text = SCENE + body
    return run_sweep(sweep_from_dict(tomllib.loads(text), text=text, source="t.toml"))


@pytest.fixture(scope="module")
def omega_sweep():
    return sweep(f'[sweep]\nparameter = "forcing.omega"\nstart = {0.6 * PI2!r}\nstop = {1.8 * PI2!r}\n'
                 'num = 6\ncontinuation = "both"\ntransient_periods = 20\nrecord_periods = 6\n')


@pytest.fixture(scope="module")
def restitution_sweep():
    """The README's restitution sweep, shortened: forced at Ω = 8, far below the stop."""
    text = SCENE.replace("omega = 9.869604401089358", "omega = 8.0")
    text += ('[sweep]\nparameter = "obstacle.restitution"\nstart = 0.3\nstop = 1.0\nnum = 5\n'
             'continuation = "up"\ntransient_periods = 30\nrecord_periods = 6\n')
    return run_sweep(sweep_from_dict(tomllib.loads(text), text=text, source="r.toml"))


def close(fig):
    import matplotlib.pyplot as plt

    plt.close(fig)


def texts(fig):
    return [t for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()]


def assert_print_ready(fig):
    """7 in wide, every visible text >= 8 pt."""
    assert fig.get_size_inches()[0] == pytest.approx(7.0)
    small = [(t.get_text(), t.get_fontsize()) for t in texts(fig) if t.get_fontsize() < 8.0]
    assert not small, small


def lines(ax, label=None):
    return [ln for ln in ax.get_lines() if label is None or ln.get_label() == label]


def one_line(ax, label):
    found = lines(ax, label)
    assert len(found) == 1, [ln.get_label() for ln in ax.get_lines()]
    return found[0]


# --------------------------------------------------------------------------- bifurcation


def test_bifurcation_title_labels_and_data(omega_sweep):
    ds = omega_sweep
    fig, caption = figure_of(ds)
    try:
        ax, axp, axv = fig.axes[:3]
        title = fig._suptitle.get_text()
        assert title == r"impulse law, $R$ = 0.8, $F$ = 72, $\zeta$ = 0.02, $N$ = 4, $x_i$ = 0.5"
        assert axv.get_xlabel() == r"forcing frequency $\Omega/\omega_1$"
        assert ax.get_ylabel() == r"$w(x_i, t_n)$" and "v^-" in axv.get_ylabel()
        up = one_line(ax, "followed up (filled)")
        down = one_line(ax, "followed down (hollow)")
        assert up.get_markerfacecolor() != "none" and down.get_markerfacecolor() == "none"
        assert up.get_color() != down.get_color()
        for line, direction in ((up, "up"), (down, "down")):
            sub = ds.sel(direction=direction)
            w = sub.strobe_w.transpose("omega", "period").values
            x = np.repeat(sub.omega.values[:, None] / PI2, w.shape[1], axis=1)
            np.testing.assert_allclose(line.get_xdata(), x.ravel(), rtol=1e-15)
            np.testing.assert_array_equal(line.get_ydata(), w.ravel())
        # the orbit-period panel: whole numbers, the dataset's periods
        periods = [ln for ln in axp.get_lines() if ln.get_linestyle() == "None"]
        got = np.concatenate([ln.get_ydata() for ln in periods])
        want = np.minimum(ds.orbit_period.values.astype(float), 8).ravel()
        np.testing.assert_array_equal(np.sort(got), np.sort(want))
        assert "forcing.omega" not in title and "Ω" not in title
        assert "followed up (filled blue) and down (hollow" in caption
        assert_print_ready(fig)
    finally:
        close(fig)


def test_bifurcation_uses_the_omega_ratio_coordinate_when_present(omega_sweep):
    ratio = np.linspace(10.0, 20.0, omega_sweep.sizes["omega"])       # not omega / pi^2
    ds = omega_sweep.assign_coords(omega_ratio=("omega", ratio))
    fig, _ = figure_of(ds)
    try:
        up = one_line(fig.axes[0], "followed up (filled)")
        np.testing.assert_array_equal(np.unique(up.get_xdata()), ratio)
    finally:
        close(fig)


def test_restitution_sweep_is_labelled_by_symbol_and_ranged_on_the_data(restitution_sweep):
    ds = restitution_sweep
    fig, caption = figure_of(ds)
    try:
        ax, _, axv = fig.axes[:3]
        assert axv.get_xlabel() == "coefficient of restitution $R$"
        title = fig._suptitle.get_text()
        assert "$R$" not in title and r"$\Omega/\omega_1$ = 0.8106" in title   # 8 / pi^2
        w = ds.strobe_w.values
        assert np.nanmax(w) < 0.5                      # the data stay far from the stop
        lo, hi = ax.get_ylim()
        assert hi < 1.0 and lo <= np.nanmin(w)         # the range is the data's, not the stop's
        assert not [ln for ln in ax.get_lines() if list(ln.get_ydata()) == [1.0, 1.0]]
        assert any(t.get_text() == "stop at $w = 1$ above" for t in texts(fig))
        up = one_line(ax, "followed up")
        np.testing.assert_array_equal(up.get_ydata(), w.ravel())
        np.testing.assert_array_equal(np.unique(up.get_xdata()), ds.restitution.values)
        assert_print_ready(fig)
    finally:
        close(fig)


def test_stop_line_is_drawn_when_the_data_reach_it(omega_sweep):
    ds = omega_sweep.copy(deep=True)
    ds["strobe_w"][:] = np.where(np.isfinite(ds.strobe_w.values), 0.6, np.nan)
    ds["strobe_w"][0, 0, 0] = 1.0
    fig, _ = figure_of(ds)
    try:
        stop = one_line(fig.axes[0], "stop $w = 1$")
        assert list(stop.get_ydata()) == [1.0, 1.0]
    finally:
        close(fig)


def test_old_sweep_files_without_scene_attributes_take_the_title_from_scene_toml(omega_sweep):
    ds = omega_sweep.copy()
    ds.attrs = {k: v for k, v in ds.attrs.items()
                if not k.startswith(("beam_", "obstacle_", "forcing_", "solver_"))}
    ds.attrs["scene_toml"] = ds.attrs["scene_toml"].replace("restitution = 0.8", "restitution = 0.7")
    fig, _ = figure_of(ds)
    try:
        assert r"$R$ = 0.7" in fig._suptitle.get_text()
    finally:
        close(fig)
    ds.attrs.pop("scene_toml")
    fig, caption = figure_of(ds)                 # nothing to title it with: still a figure
    try:
        assert fig._suptitle.get_text() == "" and "Bifurcation diagram" in caption
    finally:
        close(fig)


# --------------------------------------------------------------------------- captions and CLI


def test_caption_beside_the_png_not_inside(tmp_path, omega_sweep):
    path = plot_dataset(omega_sweep, tmp_path / "b.png", dpi=40)
    caption = (tmp_path / "b.txt").read_text(encoding="utf-8").strip()
    assert caption.startswith("Bifurcation diagram against the forcing frequency Ω")
    with Image.open(path) as im:
        assert im.text["Description"].strip() == caption
        assert im.size[0] == 7 * 40
    fig, _ = figure_of(omega_sweep)
    try:
        assert not any("Bifurcation diagram" in t.get_text() for t in texts(fig))
    finally:
        close(fig)


def test_cli_plot_dpi_and_its_errors(tmp_path, capsys, omega_sweep):
    nc = str(tmp_path / "b.nc")
    write_netcdf(omega_sweep, nc)
    assert main(["plot", nc, "-o", str(tmp_path / "b.png"), "--dpi", "50"]) == 0
    assert "caption" in capsys.readouterr().out
    with Image.open(tmp_path / "b.png") as im:
        assert im.size[0] == 350
    assert (tmp_path / "b.txt").is_file()
    assert main(["plot", nc, "-o", str(tmp_path / "c.png"), "--dpi", "5"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--dpi = 5: must be an integer in [10, 1000]" in err
    assert not (tmp_path / "c.png").exists() and not (tmp_path / "c.txt").exists()


def test_not_a_vibroimpact_dataset_says_so_without_none(tmp_path):
    with pytest.raises(ValueError, match="no 'kind' attribute and no impact dimension") as info:
        figure_of(xr.Dataset({"a": ("x", np.arange(3.0))}))
    assert "None" not in str(info.value)


# --------------------------------------------------------------------------- simulations


def simulate(text, t_end=None):
    scene = scene_from_dict(tomllib.loads(text))
    return vi.simulate(scene, t_end=t_end)


FREE = "[beam]\nmodes = 4\n[obstacle]\nrestitution = 0.8\n[initial]\ndisplacement = [-1.01]\n"


def test_free_simulation_figure(tmp_path):
    ds = simulate(FREE, t_end=2.0)
    assert ds.sizes["impact"] > 0 and "t" not in ds.dims
    fig, caption = figure_of(ds)
    try:
        axv, axe = fig.axes
        vb = one_line(axv, "$v^-$ before impact")
        va = one_line(axv, "$v^+$ after impact")
        np.testing.assert_array_equal(vb.get_xdata(), ds.impact_time.values)
        np.testing.assert_array_equal(vb.get_ydata(), ds.velocity_before.values)
        np.testing.assert_array_equal(va.get_ydata(), ds.velocity_after.values)
        # R = 0.8 at the stop: v+ = -R v- (the restitution law at x_i)
        np.testing.assert_allclose(va.get_ydata(), -0.8 * vb.get_ydata(), rtol=1e-9)
        np.testing.assert_array_equal(one_line(axe, "$E$ after impact").get_ydata(),
                                      ds.energy_after.values)
        ends = one_line(axe, "$E$ at the start and the end")       # no samples: the two ends
        np.testing.assert_array_equal(ends.get_xdata(), [0.0, 2.0])
        np.testing.assert_array_equal(ends.get_ydata(), [ds.attrs["energy_initial"],
                                                         ds.attrs["energy_final"]])
        assert axe.get_xlabel() == "time $t$" and axv.get_ylabel() and axe.get_ylabel()
        assert "free vibration" in fig._suptitle.get_text()
        assert "impact map" not in caption
        assert_print_ready(fig)
    finally:
        close(fig)
    path = plot_dataset(ds, tmp_path / "free.png", dpi=40)
    assert open(path, "rb").read(8) == PNG and (tmp_path / "free.txt").is_file()


def test_forced_sampled_simulation_figure(tmp_path):
    text = SCENE + "[output]\nsample_dt = 0.01\n"
    ds = simulate(text, t_end=2.0)
    assert ds.sizes["impact"] > 0 and "t" in ds.dims
    nc = tmp_path / "forced.nc"
    write_netcdf(ds, nc)                      # through the file, as 'vibroimpact plot' reads it
    ds = read_netcdf(nc)
    fig, caption = figure_of(ds)
    try:
        axw, axv, axe, axm = fig.axes
        w = one_line(axw, "$w(x_i, t)$")
        np.testing.assert_array_equal(w.get_xdata(), ds.t.values)
        np.testing.assert_array_equal(w.get_ydata(), ds.w.values)
        assert list(one_line(axw, "stop $w = 1$").get_ydata()) == [1.0, 1.0]
        np.testing.assert_array_equal(one_line(axe, "$E(t)$ sampled").get_ydata(), ds.energy.values)
        imp = one_line(axm, r"impacts ($\Omega t$ mod $2\pi$, $v^-$)")
        phase = np.mod(9.869604401089358 * ds.impact_time.values, 2 * math.pi)
        np.testing.assert_allclose(imp.get_xdata(), phase, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(imp.get_ydata(), ds.velocity_before.values)
        assert "forcing phase" in axm.get_xlabel() and "v^-" in axm.get_ylabel()
        assert r"$\Omega/\omega_1$ = 1" in fig._suptitle.get_text()
        assert "impact map" in caption
        assert_print_ready(fig)
    finally:
        close(fig)
    assert main(["plot", str(nc), "-o", str(tmp_path / "forced.png"), "--dpi", "40", "--quiet"]) == 0
    assert (tmp_path / "forced.png").read_bytes()[:8] == PNG


def test_penalty_simulation_figure():
    text = FREE.replace("restitution = 0.8", 'law = "penalty"\nstiffness = 1e6')
    ds = simulate(text, t_end=2.0)
    assert ds.sizes["impact"] > 0
    fig, caption = figure_of(ds)
    try:
        axv, axe, axc = fig.axes
        np.testing.assert_array_equal(one_line(axv, "$v^-$ at contact entry").get_ydata(),
                                      ds.velocity_before.values)
        dur = one_line(axc, "contact duration")
        np.testing.assert_array_equal(dur.get_ydata(), ds.contact_duration.values)
        # a linear spring on a free beam: every contact lasts about half a period of the
        # contact mode, pi / sqrt(K U) at most (U = 4 here), and more than a quarter of that
        assert np.all(dur.get_ydata() < 1.2 * math.pi / math.sqrt(1e6 * 4.0))
        assert np.all(dur.get_ydata() > 0.25 * math.pi / math.sqrt(1e6 * 4.0))
        assert "$K$ = 1e+06" in fig._suptitle.get_text() and "contact" in caption
        assert_print_ready(fig)
    finally:
        close(fig)


def test_simulation_without_impacts_still_draws_with_a_note(tmp_path):
    text = "[beam]\nmodes = 4\n[initial]\ndisplacement = [-0.5]\n[output]\nsample_dt = 0.01\n"
    ds = simulate(text, t_end=1.0)
    assert ds.sizes["impact"] == 0
    fig, caption = figure_of(ds)
    try:
        axw, axv, axe = fig.axes
        np.testing.assert_array_equal(one_line(axw, "$w(x_i, t)$").get_ydata(), ds.w.values)
        assert any(t.get_text() == "no impacts up to t = 1" for t in texts(fig))
        np.testing.assert_array_equal(one_line(axe, "$E(t)$ sampled").get_ydata(), ds.energy.values)
        assert "stop at $w = 1$ above" in [t.get_text() for t in texts(fig)]
        assert "no impacts" in caption
    finally:
        close(fig)
    assert os.path.exists(plot_dataset(ds, tmp_path / "n.png", dpi=30))


# --------------------------------------------------------------------------- timing


@pytest.fixture(scope="module")
def timing():
    scene = SCENE.replace("damping = 0.02", "damping = 0.0").replace("modes = 4", "modes = 2")
    text = ('kind = "timing"\n' + scene + "[solver]\nt_end = 0.3\n"
            '[sweep]\nlaws = ["impulse", "penalty"]\nmethods = ["exact", "dopri5"]\n'
            'modes = [1, 2, 3]\nrepeats = 1\nerror_samples = 20\n')
    return run_sweep(sweep_from_dict(tomllib.loads(text), text=text, source="t.toml"))


def test_fig13_integer_mode_ticks_title_and_floor(timing):
    ds = timing.copy()
    floor = xr.DataArray(np.array([[1e-14, 2e-14, 3e-14], [4e-14, 5e-14, 6e-14]]),
                         dims=("law", "modes"), coords={"law": ds.law, "modes": ds.modes})
    ds["error_floor"] = floor
    missed = xr.zeros_like(ds.missed_impacts)
    extra = xr.zeros_like(ds.missed_impacts)
    missed.loc[dict(law="impulse", solver="dopri5", modes=2)] = 2
    extra.loc[dict(law="penalty", solver="dopri5", modes=3)] = 1
    ds["missed_impacts"], ds["extra_impacts"] = missed, extra
    fig, caption = figure_of(ds)
    try:
        ax, axr, axe = fig.axes[0], fig.axes[1], fig.axes[2]
        for a in (ax, axr, axe):
            ticks = [t for t in a.get_xticks() if a.get_xlim()[0] <= t <= a.get_xlim()[1]]
            assert ticks and all(float(t).is_integer() for t in ticks), ticks
        title = fig._suptitle.get_text()
        assert r"$\Omega/\omega_1$ = 1" in title and "pi" not in title and "π" not in title
        grey = [ln for ln in axe.get_lines() if ln.get_color() == "0.45"]
        got = sorted(tuple(ln.get_ydata()) for ln in grey)
        assert got == [(1e-14, 2e-14, 3e-14), (4e-14, 5e-14, 6e-14)]
        rings = [ln for ln in axe.get_lines() if ln.get_markerfacecolor() == "none"
                 and ln.get_markersize() == 9]
        assert sorted(float(x) for ln in rings for x in ln.get_xdata()) == [2.0, 3.0]
        assert "dopri5, impulse, N = 2: 2 missed" in caption
        assert "dopri5, penalty, N = 3: 1 extra" in caption
        assert "error floor of the scene" in caption
        assert_print_ready(fig)
    finally:
        close(fig)


def test_fig13_old_signed_missed_impacts(timing):
    ds = timing.drop_vars(["extra_impacts"], errors="ignore")     # as files written before
    signed = xr.zeros_like(ds.missed_impacts)
    signed.loc[dict(law="impulse", solver="dopri5", modes=1)] = -3
    ds["missed_impacts"] = signed
    assert "extra_impacts" not in ds
    _, caption = figure_of(ds)
    assert "dopri5, impulse, N = 1: 3 extra" in caption and "3 missed" not in caption


def test_work_precision_floor_band():
    scene = SCENE.replace("damping = 0.02", "damping = 0.0").replace("modes = 4", "modes = 2")
    text = ('kind = "timing"\n' + scene + "[solver]\nt_end = 0.3\n"
            '[sweep]\nmethods = ["exact", "dopri5"]\nrepeats = 1\nerror_samples = 20\n'
            '[sweep.settings]\ndopri5 = { rtol = [1e-4, 1e-8], atol = 1e-12 }\n')
    ds = run_sweep(sweep_from_dict(tomllib.loads(text), text=text, source="w.toml"))
    shape = (ds.sizes["law"], ds.sizes["modes"])
    ds["impact_time_error_floor"] = xr.DataArray(np.full(shape, 3e-15), dims=("law", "modes"),
                                                 coords={"law": ds.law, "modes": ds.modes})
    fig, caption = figure_of(ds)
    try:
        ax = fig.axes[0]
        dashed = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
        assert [tuple(ln.get_ydata()) for ln in dashed] == [(3e-15, 3e-15)]
        assert ax.patches or ax.collections        # the shaded band below it
        dop = one_line(ax, "dopri5, rtol ladder")
        np.testing.assert_array_equal(
            dop.get_ydata(), ds.impact_time_error.sel(solver="dopri5").isel(law=0, modes=0).values)
        assert "shaded: below the error floor" in caption
        floor_w = float(ds.energy_error_floor.isel(law=0, modes=0))      # the sweep's own floor
        dashed_w = [ln for ln in fig.axes[1].get_lines() if ln.get_linestyle() == "--"]
        assert [tuple(ln.get_ydata()) for ln in dashed_w] == [(floor_w, floor_w)]
        assert_print_ready(fig)
    finally:
        close(fig)
