"""Figures of sweep datasets (matplotlib, Agg; imported only when a figure is drawn).

:func:`plot_dataset` picks the figure from the dataset's ``kind`` attribute:

- ``bifurcation``, one parameter: a bifurcation diagram -- every stroboscopic sample
  ``strobe_w`` against the parameter, coloured by ``orbit_period`` (black: no period found),
  with the points whose run stopped early (``chatter`` and other non-ok statuses) in grey and
  marked on the stop line w = 1; with continuation ``both`` the ``up`` (dots) and ``down``
  (crosses) chains are overlaid.  A second panel shows the largest impact velocity per period.
  ``forcing.omega`` is shown as omega / omega_1 (omega_1 = pi^2).
- ``bifurcation`` on a 2-D grid: a map of ``orbit_period`` (grey: run stopped early), one
  panel per direction.
- ``timing``: the Fig. 13-style normalised computation time against the number of modes,
  one line per (law, method), normalised by the fastest case with the fewest modes, and the
  error against the exact method.
"""

from __future__ import annotations

import math
import os

import numpy as np

__all__ = ["plot_dataset", "plot_file"]

PERIOD_COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b",
                  "#e377c2", "#17becf"]
"""Colours of orbit periods 1..8; longer periods share the last one."""
NO_PERIOD = "black"
STOPPED = "0.6"
OK = 0


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise ValueError("plotting needs matplotlib: pip install 'vibroimpact[plot]'") from None
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _period_colour(p: int) -> str:
    return NO_PERIOD if p <= 0 else PERIOD_COLOURS[min(p, len(PERIOD_COLOURS)) - 1]


def _period_label(p: int) -> str:
    if p <= 0:
        return "no period found"
    return f"period {p}" if p < len(PERIOD_COLOURS) else f"period >= {len(PERIOD_COLOURS)}"


def _label_order(label: str):
    if label.startswith("period"):
        return (0, int("".join(ch for ch in label if ch.isdigit())))
    return (1, label)


def _x_axis(ds, name: str):
    path = ds[name].attrs.get("long_name", name)
    x = np.asarray(ds[name].values)
    if x.dtype.kind not in "iuf":          # string values (e.g. obstacle.law): positions
        return np.arange(x.size, dtype=float), f"{path} ({', '.join(map(str, x))})"
    if path == "forcing.omega":
        return x / math.pi**2, "forcing frequency  Ω / ω₁   (ω₁ = π²)"
    return x, path


def _bifurcation_1d(ds, plt, title):
    name = ds.attrs["parameter"].rsplit(".", 1)[-1]
    if name not in ds.dims:
        name = ds.attrs["parameter"].replace(".", "_")
    x, xlabel = _x_axis(ds, name)
    directions = list(ds["direction"].values) if "direction" in ds.dims else [None]
    markers = {None: ("o", 3.0), "up": ("o", 3.0), "down": ("x", 9.0)}
    fig, (ax, axv) = plt.subplots(2, 1, figsize=(10, 7.5), sharex=True,
                                  gridspec_kw={"height_ratios": [3, 1.2]})
    handles = {}
    n_rec = ds.sizes["period"]
    for direction in directions:
        sub = ds if direction is None else ds.sel(direction=direction)
        w = sub["strobe_w"].transpose(name, "period").values
        vmax = sub["max_impact_velocity"].transpose(name, "period").values
        period = sub["orbit_period"].values
        status = sub["status"].values
        marker, size = markers[direction]
        xs = np.repeat(x[:, None], n_rec, axis=1)
        stopped = status != OK
        category = np.minimum(period, len(PERIOD_COLOURS))
        groups = [(_period_colour(c), (category == c) & ~stopped, _period_label(c))
                  for c in sorted(set(category[~stopped].tolist()))]
        groups.append((STOPPED, stopped, "run stopped early (chatter, ...)"))
        for colour, mask, label in groups:
            if not np.any(mask):
                continue
            sel = np.broadcast_to(mask[:, None], w.shape)
            kw = dict(s=size, c=colour, marker=marker, linewidths=0.6 if marker == "x" else 0,
                      alpha=0.7 if marker == "x" else 1.0, rasterized=True)
            ax.scatter(xs[sel], w[sel], **kw)
            finite = sel & np.isfinite(vmax)
            axv.scatter(xs[finite], vmax[finite], **kw)
            handles.setdefault(label, colour)
        if np.any(stopped):
            ax.scatter(x[stopped], np.ones(int(stopped.sum())), marker="v", s=18, c=STOPPED,
                       edgecolors="0.3", linewidths=0.4, zorder=3)
    ax.axhline(1.0, color="0.3", lw=0.8, ls="--")
    ax.text(x.min(), 1.0, " stop w = 1", va="bottom", ha="left", fontsize=8, color="0.3")
    ax.set_ylabel("w(x_i) at forcing phase zero")
    axv.set_ylabel("max impact velocity\nper period")
    axv.set_xlabel(xlabel)
    from matplotlib.lines import Line2D

    legend = [Line2D([], [], ls="", marker="s", ms=6, color=c, label=lab)
              for lab, c in sorted(handles.items(), key=lambda kv: _label_order(kv[0]))]
    if len(directions) > 1:
        legend += [Line2D([], [], ls="", marker=markers[d][0], ms=5, color="0.2", label=f"continuation {d}")
                   for d in directions]
    elif directions[0] is not None:
        legend.append(Line2D([], [], ls="", marker="", label=f"continuation {directions[0]}"))
    if any(lab.startswith("run stopped") for lab in handles):
        legend.append(Line2D([], [], ls="", marker="v", ms=5, color=STOPPED, mec="0.3",
                             label="stopped early: marked at the stop"))
    ax.legend(handles=legend, fontsize=7.5, loc="lower right", ncol=2, framealpha=0.85)
    ax.set_title(title, fontsize=10)
    for a in (ax, axv):
        a.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _bifurcation_2d(ds, plt, title):
    p1 = ds.attrs["parameter"]
    p2 = ds.attrs["parameter2"]
    dims = [d for d in ds["orbit_period"].dims if d != "direction"]
    directions = list(ds["direction"].values) if "direction" in ds.dims else [None]
    fig, axes = plt.subplots(1, len(directions), figsize=(6 * len(directions), 5), squeeze=False,
                             layout="constrained")
    from matplotlib.colors import ListedColormap

    cmap = ListedColormap([STOPPED, NO_PERIOD, *PERIOD_COLOURS])
    for ax, direction in zip(axes[0], directions):
        sub = ds if direction is None else ds.sel(direction=direction)
        period = np.minimum(sub["orbit_period"].transpose(*dims).values, len(PERIOD_COLOURS))
        code = np.where(sub["status"].transpose(*dims).values != OK, -1, period).astype(float)
        x, xl = _x_axis(ds, dims[0])
        y, yl = _x_axis(ds, dims[1])
        mesh = ax.pcolormesh(np.arange(x.size), np.arange(y.size), code.T, cmap=cmap,
                             vmin=-1.5, vmax=len(PERIOD_COLOURS) + 0.5, shading="nearest")
        ax.set_xticks(np.linspace(0, x.size - 1, min(6, x.size)).round().astype(int))
        ax.set_xticklabels([f"{x[i]:.3g}" for i in ax.get_xticks()])
        ax.set_yticks(np.linspace(0, y.size - 1, min(6, y.size)).round().astype(int))
        ax.set_yticklabels([f"{y[i]:.3g}" for i in ax.get_yticks()])
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        if direction:
            ax.set_title(f"continuation {direction}", fontsize=10)
    cbar = fig.colorbar(mesh, ax=axes[0].tolist(), ticks=np.arange(-1, len(PERIOD_COLOURS) + 1))
    cbar.ax.set_yticklabels(["stopped", "none"] + [str(p) for p in range(1, len(PERIOD_COLOURS))]
                            + [f">={len(PERIOD_COLOURS)}"])
    fig.suptitle(f"{title}\norbit period over {p1} x {p2}", fontsize=10)
    return fig


def _timing(ds, plt, title):
    wall = ds["wall_time_median"]
    modes = ds["modes"].values
    order = np.argsort(modes)
    ref = float(np.nanmin(wall.isel(modes=int(order[0])).values))
    fig, (ax, axe) = plt.subplots(1, 2, figsize=(11, 4.5))
    for law in ds["law"].values:
        for method in ds["method"].values:
            t = wall.sel({"law": law, "method": method}).values[order] / ref
            ax.plot(modes[order], t, marker="o", label=f"{law}, {method}")
            err = ds["error"].sel({"law": law, "method": method}).values[order]
            if np.any(np.isfinite(err) & (err > 0)):
                axe.semilogy(modes[order], err, marker="o", label=f"{law}, {method}")
    ax.set_xlabel("number of modes N")
    ax.set_ylabel("normalised computation time")
    ax.set_title("computation time / fastest run with the fewest modes", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    axe.set_xlabel("number of modes N")
    axe.set_ylabel("max |w - w_exact| at x_i")
    if not axe.lines:
        axe.text(0.5, 0.5, "every method is the exact method\n(error 0 by definition)",
                 ha="center", va="center", transform=axe.transAxes)
    else:
        axe.legend(fontsize=8)
    axe.grid(alpha=0.3)
    skipped = ds.attrs.get("skipped", "")
    fig.suptitle(title + (f"\nskipped: {skipped}" if skipped else ""), fontsize=10)
    fig.tight_layout()
    return fig


def plot_dataset(ds, path: str | os.PathLike[str], dpi: int = 130) -> str:
    """Draw the figure for a sweep dataset into ``path`` (format from its extension)."""
    plt = _pyplot()
    kind = ds.attrs.get("kind")
    title = f"{ds.attrs.get('title', 'vibroimpact sweep')}: {ds.attrs.get('sweep_file', '')}"
    if kind == "timing":
        fig = _timing(ds, plt, title)
    elif kind == "bifurcation":
        fig = (_bifurcation_2d if ds.attrs.get("parameter2") else _bifurcation_1d)(ds, plt, title)
    else:
        raise ValueError(f"kind = {kind!r}: not a vibroimpact sweep dataset "
                         "(expected the attribute kind = 'bifurcation' or 'timing')")
    from .files import atomic_write

    try:                                   # atomic: a failed draw leaves no partial figure
        path = atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi),
                            suffix=os.path.splitext(os.fspath(path))[1])
    finally:
        plt.close(fig)
    return path


def plot_file(dataset_path: str | os.PathLike[str], figure_path: str | os.PathLike[str]) -> str:
    """Open a sweep netCDF file with xarray and draw its figure."""
    import xarray as xr

    name = os.fspath(dataset_path)
    if not os.path.exists(name):
        raise ValueError(f"{name}: dataset file not found")
    try:
        ds = xr.open_dataset(name)
    except (OSError, ValueError) as err:
        raise ValueError(f"{name}: cannot open as netCDF ({err})") from None
    with ds:
        ds.load()
        return plot_dataset(ds, figure_path)
