"""The 2-D bifurcation figure, an atlas of orbit types.

``orbit_types`` is checked point by point against classes written out by hand for a small
hand-built dataset (every special class, statuses read by their CF names, chaos with and
without ``lyapunov_max``); the figure is read back (the image's or mesh's array and cell
edges, the legend's shares counted here, the axis labels) for hand-built datasets on uniform,
non-uniform and unsorted axes and for a real, tiny 2-D sweep.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr

pytest.importorskip("matplotlib")
from matplotlib.collections import QuadMesh  # noqa: E402
from matplotlib.image import AxesImage  # noqa: E402
from matplotlib.text import Text  # noqa: E402

from vibroimpact.io import cf_flags, read_netcdf, write_netcdf  # noqa: E402
from vibroimpact.plot import figure_of, plot_dataset  # noqa: E402
from vibroimpact.plot.bifurcation import orbit_types  # noqa: E402
from vibroimpact.sweep import STATUS_NAMES, run_sweep, sweep_from_dict  # noqa: E402

try:
    import tomllib
except ImportError:  # pragma: no cover
    import tomli as tomllib

PI2 = math.pi ** 2
NAN = float("nan")
CHAOTIC = r"chaotic ($\lambda_{\max} > 0$)"
NO_PERIOD = "no period found"
NO_PERIOD_NEGATIVE = r"no period, $\lambda_{\max} \leq 0$"
FREE = "non-impacting (p/0)"
FREE_UNSETTLED = "no impact, no period"
FAILED = "run stopped early"
NOT_RUN = "not run"
OTHER = "other periodic"

# One point per row: (orbit_period, orbit_impacts, status name, lyapunov_max, impacts in each of
# the 4 recorded periods, the class by hand).
POINTS = [
    (1, 1, "ok", -0.2, [1, 1, 1, 1], "1/1"),
    (1, 1, "ok", -0.3, [1, 1, 1, 1], "1/1"),
    (1, 1, "ok", -0.1, [1, 1, 1, 1], "1/1"),
    (1, 2, "ok", -0.1, [2, 2, 2, 2], "1/2"),
    (1, 2, "ok", -0.1, [2, 2, 2, 2], "1/2"),
    (2, 4, "ok", -0.1, [2, 2, 2, 2], "2/4"),
    (1, 0, "ok", -0.2, [0, 0, 0, 0], FREE),
    (2, 0, "ok", -0.2, [0, 0, 0, 0], FREE),
    (0, -1, "ok", 0.4, [3, 1, 4, 1], CHAOTIC),
    (0, -1, "ok", -0.05, [2, 1, 2, 2], NO_PERIOD_NEGATIVE),
    (0, -1, "ok", NAN, [1, 0, 2, 1], NO_PERIOD_NEGATIVE),       # lyapunov not available
    (0, -1, "ok", -0.2, [0, 0, 0, 0], FREE_UNSETTLED),
    (0, -1, "max_impacts", 0.7, [9, 9, NAN, NAN], FAILED),      # a status wins over chaos
    (1, 1, "chatter", -0.1, [1, 1, 1, 1], FAILED),
    (0, -1, "error", NAN, [NAN] * 4, FAILED),
    (0, -1, "not_run", NAN, [NAN] * 4, NOT_RUN),
]
OMEGA = np.array([0.6, 0.9, 1.2, 1.5]) * PI2
AMPLITUDE = np.array([10.0, 20.0, 50.0, 60.0])          # non-uniform


def hand_built(points=POINTS, omega=OMEGA, amplitude=AMPLITUDE, names=STATUS_NAMES):
    """A 2-D bifurcation dataset of ``points`` on (omega, amplitude), laid out omega fastest
    along amplitude: point k at omega[k // n2], amplitude[k % n2]."""
    shape = (omega.size, amplitude.size)
    col = list(zip(*points))
    code = {name: c for c, name in names.items()}
    dims = ("omega", "amplitude")
    data = {
        "orbit_period": (dims, np.reshape(col[0], shape).astype(np.int16)),
        "orbit_impacts": (dims, np.reshape(col[1], shape).astype(np.int32)),
        "status": cf_flags(dims, np.reshape([code[s] for s in col[2]], shape), "simulation status",
                           names),
        "lyapunov_max": (dims, np.reshape(col[3], shape).astype(float)),
        "impacts": (dims + ("period",), np.reshape(np.array(col[4], dtype=float), shape + (4,))),
    }
    coords = {"omega": omega, "omega_ratio": ("omega", omega / PI2), "amplitude": amplitude,
              "period": np.arange(20, 24)}
    attrs = dict(kind="bifurcation", parameter="forcing.omega", parameter2="forcing.amplitude",
                 continuation="none", transient_periods=20, record_periods=4, max_period=2,
                 tolerance=1e-6, obstacle_law="impulse", obstacle_restitution=0.8,
                 beam_damping=0.02, beam_modes=4, obstacle_x=0.5, forcing_x=0.5)
    return xr.Dataset(data, coords=coords, attrs=attrs)


def expected(points=POINTS):
    return np.reshape([p[-1] for p in points], (OMEGA.size, AMPLITUDE.size))


def classes(ds, **kw):
    types = orbit_types(ds, **kw)
    labels = np.array(types.labels, dtype=object)
    return types, labels[types.codes.values]


def close(fig):
    import matplotlib.pyplot as plt

    plt.close(fig)


def legend_texts(fig):
    return [t.get_text() for t in fig.legends[0].get_texts()]


def share(count, total):
    s = 100.0 * count / total
    return "< 0.1 %" if s < 0.1 else f"{s:.1f} %" if s < 10 else f"{s:.0f} %"


# --------------------------------------------------------------------------- classification


def test_every_class_by_hand():
    types, got = classes(hand_built())
    np.testing.assert_array_equal(got, expected())
    # legend order: non-impacting, p/n by (period, impacts), then the special classes
    assert types.labels == (FREE, "1/1", "1/2", "2/4", CHAOTIC, FREE_UNSETTLED,
                            NO_PERIOD_NEGATIVE, FAILED, NOT_RUN)
    want = {lb: int(np.sum(expected() == lb)) for lb in types.labels}
    assert dict(zip(types.labels, types.counts.tolist())) == want
    assert types.codes.dims == ("omega", "amplitude")


def test_without_lyapunov_max_chaos_is_no_period_found():
    ds = hand_built().drop_vars("lyapunov_max")
    want = expected()
    want[np.isin(want, [CHAOTIC, NO_PERIOD_NEGATIVE])] = NO_PERIOD
    types, got = classes(ds)
    np.testing.assert_array_equal(got, want)
    assert CHAOTIC not in types.labels and NO_PERIOD_NEGATIVE not in types.labels


def test_statuses_are_read_by_their_flag_names_not_their_codes():
    shuffled = {7: "ok", -3: "error", 0: "not_run", 2: "chatter", 5: "max_impacts"}
    _, got = classes(hand_built(names=shuffled))
    np.testing.assert_array_equal(got, expected())


def test_rare_orbits_are_pooled_as_other_periodic():
    """top = 2: 1/1 (3 points) and 1/2 (2) keep their colour, 2/4 (1) is pooled; a tie for the
    last place goes to the shorter orbit."""
    types, got = classes(hand_built(), top=2)
    want = expected()
    want[want == "2/4"] = OTHER
    np.testing.assert_array_equal(got, want)
    points = [p if p[-1] != "1/1" or i else (2, 4, "ok", -0.1, [2] * 4, "2/4")
              for i, p in enumerate(POINTS)]        # now 1/1 x2, 1/2 x2, 2/4 x2
    types, got = classes(hand_built(points), top=2)
    assert types.labels[:3] == (FREE, "1/1", "1/2") and OTHER in types.labels
    assert "2/4" not in types.labels


def test_colours_fixed_for_special_classes_distinct_for_orbits():
    types = orbit_types(hand_built())
    colour = dict(zip(types.labels, types.colours))
    assert colour[FREE] == "#FFFFFF" and colour[CHAOTIC] == "#000000"
    assert colour[NOT_RUN] != colour[FAILED] != colour[NO_PERIOD_NEGATIVE]
    assert len(set(types.colours)) == len(types.colours)


# --------------------------------------------------------------------------- the figure


def test_non_uniform_axes_are_cells_between_midpoints(tmp_path):
    ds = hand_built()
    fig, caption = figure_of(ds)
    try:
        ax = fig.axes[0]
        meshes = [c for c in ax.collections if isinstance(c, QuadMesh)]
        assert len(meshes) == 1 and not ax.images
        mesh = meshes[0]
        corners = mesh.get_coordinates()                    # (ny + 1, nx + 1, 2)
        np.testing.assert_allclose(corners[0, :, 0], [0.45, 0.75, 1.05, 1.35, 1.65])
        np.testing.assert_allclose(corners[:, 0, 1], [5.0, 15.0, 35.0, 55.0, 65.0])
        labels = np.array(orbit_types(ds).labels, dtype=object)
        drawn = labels[np.asarray(mesh.get_array()).reshape(4, 4)]
        np.testing.assert_array_equal(drawn, expected().T)   # rows: amplitude, columns: omega
        assert mesh.get_rasterized()
        assert ax.get_xlabel() == r"forcing frequency $\Omega/\omega_1$"
        assert ax.get_ylabel() == r"forcing amplitude $F$ [$EI\,d/L^3$]"
        assert fig._suptitle.get_text().startswith("Orbit types of the forced beam, impulse law, "
                                                   "$R$ = 0.8")
        n = {lb: int(np.sum(expected() == lb)) for lb in np.unique(expected())}
        want = [f"{lb}: {share(n[lb], 16)}" for lb in orbit_types(ds).labels]
        assert legend_texts(fig) == want
        assert "1/1: 19 %" in want and "not run: 6.2 %" in want
        for part in ("tolerance 1e-06", "max_period 2", "last 4 periods", "after 20 transient",
                     "16 points", "'not run'", "'chaotic'", "'no impact, no period'",
                     "'non-impacting (p/0)'", "'no period, λ_max ≤ 0'", "'run stopped early'"):
            assert part in caption, part
        assert "None" not in caption
    finally:
        close(fig)


def test_unsorted_values_are_placed_at_their_values():
    ds = hand_built()
    order = [2, 0, 3, 1]
    shuffled = ds.isel(omega=order, amplitude=order[::-1])
    fig, _ = figure_of(shuffled)
    try:
        mesh = [c for c in fig.axes[0].collections if isinstance(c, QuadMesh)][0]
        labels = np.array(orbit_types(shuffled).labels, dtype=object)
        drawn = labels[np.asarray(mesh.get_array()).reshape(4, 4)]
        np.testing.assert_array_equal(drawn, expected().T)
    finally:
        close(fig)


def test_uniform_axes_are_an_image_with_the_cell_extent():
    amplitude = np.array([10.0, 20.0, 30.0, 40.0])
    ds = hand_built(amplitude=amplitude)
    fig, _ = figure_of(ds)
    try:
        ax = fig.axes[0]
        assert len(ax.images) == 1 and isinstance(ax.images[0], AxesImage)
        image = ax.images[0]
        np.testing.assert_allclose(image.get_extent(), [0.45, 1.65, 5.0, 45.0])
        labels = np.array(orbit_types(ds).labels, dtype=object)
        np.testing.assert_array_equal(labels[np.asarray(image.get_array())], expected().T)
        assert image.get_interpolation() == "nearest"
    finally:
        close(fig)


def test_both_directions_are_two_panels_with_shares_over_both():
    up, down = hand_built(), hand_built(points=POINTS[::-1])
    ds = xr.concat([up, down], dim=xr.DataArray(["up", "down"], dims="direction"),
                   data_vars="all", coords="minimal", compat="override")
    ds.attrs.update(up.attrs, continuation="both")
    fig, caption = figure_of(ds)
    try:
        panels = [ax for ax in fig.axes if ax.collections]
        assert [ax.get_title() for ax in panels] == ["followed up", "followed down"]
        labels = np.array(orbit_types(ds).labels, dtype=object)
        for ax, want in zip(panels, (expected(), expected(POINTS[::-1]))):
            mesh = [c for c in ax.collections if isinstance(c, QuadMesh)][0]
            np.testing.assert_array_equal(labels[np.asarray(mesh.get_array()).reshape(4, 4)],
                                          want.T)
        assert "1/1: 19 %" in legend_texts(fig)              # 6 of 32
        assert "followed up (left) and down (right) in Ω, each F a chain" in caption
    finally:
        close(fig)


@pytest.mark.parametrize("directions", [1, 2])
def test_sixteen_classes_fit_in_print(directions):
    """Every class at once (9 own colours, other periodic, 6 special ones): the legend lies
    inside the figure, 7 in wide, no text under 8 pt."""
    orbits = [(1, 3), (1, 4), (2, 2), (2, 6), (3, 3), (3, 6), (4, 4), (4, 8), (5, 5), (6, 6),
              (7, 7), (1, 3)]
    points = POINTS + [(p, n, "ok", -0.1, [1] * 4, f"{p}/{n}") for p, n in orbits]
    ds = hand_built(points, amplitude=np.arange(1.0, 8.0))
    if directions == 2:
        ds = xr.concat([ds, ds], dim=xr.DataArray(["up", "down"], dims="direction"),
                       data_vars="all", coords="minimal", compat="override")
        ds.attrs["continuation"] = "both"
    fig, _ = figure_of(ds)
    try:
        fig.canvas.draw()
        legend = fig.legends[0]
        assert len(legend.get_texts()) == 16
        box = legend.get_window_extent()
        assert box.x0 >= 0 and box.y0 >= 0
        assert box.x1 <= fig.bbox.width and box.y1 <= fig.bbox.height
        assert fig.get_size_inches()[0] == pytest.approx(7.0)
        assert min(t.get_fontsize() for t in fig.findobj(Text) if t.get_text().strip()) >= 8.0
    finally:
        close(fig)


def test_png_and_pdf_are_written_with_the_caption(tmp_path):
    ds = hand_built()
    for ext in ("png", "pdf"):
        path = plot_dataset(ds, tmp_path / f"atlas.{ext}", dpi=60)
        head = open(path, "rb").read(8)
        assert head.startswith(b"\x89PNG" if ext == "png" else b"%PDF")
    assert (tmp_path / "atlas.txt").read_text(encoding="utf-8").startswith("Orbit types")


def test_a_large_vector_pdf_stays_small(tmp_path):
    """300 x 300 points: the image is rasterized, so the PDF does not hold 90000 cells."""
    rng = np.random.default_rng(1)
    n = 300
    points = [POINTS[i] for i in rng.integers(0, len(POINTS), n * n)]
    ds = hand_built(points, omega=np.linspace(0.5, 2.0, n) * PI2,
                    amplitude=np.geomspace(1.0, 150.0, n))           # non-uniform: a mesh
    path = plot_dataset(ds, tmp_path / "big.pdf", dpi=100)
    assert (tmp_path / "big.pdf").stat().st_size < 600_000, path


# --------------------------------------------------------------------------- a real sweep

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


@pytest.fixture(scope="module")
def real_sweep():
    omega = ", ".join(repr(r * PI2) for r in (0.7, 1.0, 1.2, 2.0))
    text = SCENE + (f'[sweep]\nparameter = "forcing.omega"\nvalues = [{omega}]\n'
                    'continuation = "up"\ntransient_periods = 300\nrecord_periods = 8\n'
                    'max_period = 4\n'
                    '[sweep.grid]\nparameter = "forcing.amplitude"\nvalues = [1.0, 20.0, 72.0]\n')
    return run_sweep(sweep_from_dict(tomllib.loads(text), text=text, source="a.toml"))


def test_real_sweep_classes_agree_with_its_labels_and_draw(tmp_path, real_sweep):
    path = write_netcdf(real_sweep, tmp_path / "a.nc")
    ds = read_netcdf(path)
    types, got = classes(ds)
    ok = ds.status.values == 0
    period, impacts = ds.orbit_period.values, ds.orbit_impacts.values
    label = ds.orbit_label.values
    impacting = ok & (period > 0) & (impacts > 0)
    np.testing.assert_array_equal(got[impacting], label[impacting])
    assert np.all(got[ok & (period > 0) & (impacts == 0)] == FREE)
    # The grazing amplitude of the linear beam (closed form): no steady impacts below it.  At and
    # below resonance, and at 2 omega_1, the atlas's non-impacting points are exactly those
    # below it (between, the chain followed up keeps impacting below it: hysteresis).  After 300
    # periods the free vibration has decayed by exp(-zeta omega_1 t) < 1e-8: period 1 is found.
    omega, amplitude = np.meshgrid(ds.omega.values, ds.amplitude.values, indexing="ij")
    w = [(j * math.pi) ** 2 for j in range(1, 5)]              # omega_j; phi_j(0.5)^2 below
    grazing = 1.0 / np.abs(sum(2.0 * math.sin(j * math.pi / 2) ** 2
                               / (wj ** 2 - omega ** 2 + 2j * 0.02 * wj * omega)
                               for j, wj in zip(range(1, 5), w)))
    outside = (omega <= PI2 * (1 + 1e-12)) | (omega >= 2.0 * PI2 * (1 - 1e-12))
    np.testing.assert_array_equal((got == FREE)[outside], (amplitude < grazing)[outside])
    assert (got == FREE).sum() >= 5 and (got != FREE).sum() >= 4
    lyap = ds.lyapunov_max.values
    assert np.all(got[ok & (period == 0) & (lyap > 0)] == CHAOTIC)
    for ext in ("png", "pdf"):
        plot_dataset(ds, tmp_path / f"a.{ext}", dpi=60)
        assert (tmp_path / f"a.{ext}").stat().st_size > 1000


def test_the_shipped_atlas_is_at_the_path_the_issue_names():
    """``sweeps/atlas_omega_amplitude.toml`` in the repository is the packaged example (one
    file, linked), a 301 x 150 grid of forcing.omega x forcing.amplitude."""
    from pathlib import Path

    from vibroimpact.sweep import load_sweep

    root = Path(__file__).resolve().parents[1]
    linked = root / "sweeps" / "atlas_omega_amplitude.toml"
    packaged = root / "src" / "vibroimpact" / "examples" / "atlas_omega_amplitude.toml"
    assert linked.resolve() == packaged.resolve()
    spec = load_sweep(linked)
    assert [a.path for a in spec.axes] == ["forcing.omega", "forcing.amplitude"]
    assert spec.shape == (1, 301, 150)
