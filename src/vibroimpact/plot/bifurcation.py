"""Bifurcation figures: the 1-D diagram (stroboscopic samples against the parameter,
coloured by orbit period, with the largest impact velocity per period) and the 2-D map of
orbit periods."""

from __future__ import annotations

import math

import numpy as np

from ..kernels.status import OK

PERIOD_COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b",
                  "#e377c2", "#17becf"]
"""Colours of orbit periods 1..8; longer periods share the last one."""
NO_PERIOD = "black"
STOPPED = "0.6"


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


def bifurcation_1d(ds, plt, title):
    """Samples and impact velocities against the one parameter (continuation both: up and
    down overlaid)."""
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


def bifurcation_2d(ds, plt, title):
    """Orbit period over the two parameters, one panel per continuation direction."""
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
