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
- ``timing`` without a settings ladder (``setting`` of length 1): the paper's Fig. 13 --
  computation time against the number of modes, one line per (law, method), divided by the
  time of the impulse law with the fewest modes for the fastest method there (the paper's
  text says only "normalized"; the axis label names the divisor), with the penalty/impulse
  cost ratio per method (the number the paper quotes: 9x at 9 modes) and the error against
  the exact method.
- ``timing`` with a ladder (``setting`` longer than 1): a work-precision diagram for the first
  law and mode count -- impact_time_error and energy_error against wall_time_median, log-log,
  one line per method with a marker per rung, exact as a star (zero errors drawn at 1e-17).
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


def pyplot():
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


def _case_label(ds, method, setting=0) -> str:
    """'dopri5 (rtol=1e-09, atol=1e-12)' from the dataset's solver_settings, if any.

    (Every selection here passes a dict: ``sel(method=...)`` would be sel's own lookup-method
    argument, not the method coordinate.)"""
    if "solver_settings" not in ds:
        return str(method)
    text = str(ds["solver_settings"].sel({"method": method}).values[setting])
    return f"{method} ({text})" if text else str(method)


def _timing_4d(ds, name):
    """A timing variable as (law, method, modes, setting) (older files have no setting)."""
    da = ds[name]
    if "setting" not in da.dims:
        da = da.expand_dims(setting=[0], axis=-1)
    return da.transpose("law", "method", "modes", "setting")


def _scene_title(ds) -> str:
    """One line of the base scene's parameters (from the scene_toml attribute)."""
    try:
        import tomllib

        s = tomllib.loads(ds.attrs.get("scene_toml", ""))
    except Exception:  # noqa: BLE001 - a title is not worth failing over
        return ""
    ob, fo, so = s.get("obstacle", {}), s.get("forcing", {}), s.get("solver", {})
    parts = []
    if fo.get("amplitude"):
        parts.append(f"F = {fo['amplitude']:g} at x_f = {fo.get('x', 0.5):g}, "
                     f"Ω = {fo.get('omega', 0.0) / math.pi**2:.4g} π²")
    else:
        parts.append("free vibration")
    parts.append(f"x_i = {ob.get('x', 0.5):g}")
    parts.append(f"R = {ob.get('restitution', 1.0):g}, K = {ob.get('stiffness', 1e12):.3g}")
    if s.get("beam", {}).get("damping"):
        parts.append(f"ζ = {s['beam']['damping']:g}")
    parts.append(f"t_end = {ds.attrs.get('t_end', so.get('t_end', 0.0)):g}")
    return ", ".join(parts)


def _fig13(ds, plt, title):
    """Fig. 13: computation time against modes, one line per (law, method), setting 0.

    The paper (Vyasarayani et al. 2009, Fig. 13) plots "normalized computation times" and
    reads the penalty/impulse ratio off it ("nine times slower ... when nine modes are
    considered"); its text does not say what the times are divided by.  Here: by the time
    of the impulse law with the fewest modes for the fastest method there (named in the
    axis label), on a log axis because the methods differ by orders of magnitude; a second
    panel gives the penalty/impulse ratio per method, the number the paper quotes; a third
    the error against the exact method.
    """
    wall = _timing_4d(ds, "wall_time_median")
    err = _timing_4d(ds, "error")
    laws = [str(v) for v in ds["law"].values]
    methods = [str(v) for v in ds["method"].values]
    modes = np.asarray(ds["modes"].values)
    order = np.argsort(modes)
    n0 = int(modes[order[0]])
    base_law = "impulse" if "impulse" in laws else laws[0]
    first = wall.sel(law=base_law).isel(modes=int(order[0]), setting=0).values
    if np.any(np.isfinite(first)):
        m_ref = methods[int(np.nanargmin(first))]
        ref = float(np.nanmin(first))
    else:
        m_ref, ref = methods[0], 1.0
    ratio_panel = "impulse" in laws and "penalty" in laws
    ncols = 3 if ratio_panel else 2
    fig, axes = plt.subplots(1, ncols, figsize=(5.2 * ncols, 4.6))
    ax, axe = axes[0], axes[-1]
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    styles = {"impulse": "-", "penalty": "--", "collocation": ":"}
    for mi, method in enumerate(methods):
        colour = colours[mi % len(colours)]
        label_m = _case_label(ds, method)
        for law in laws:
            t = wall.sel({"law": law, "method": method}).isel(setting=0).values[order] / ref
            kw = dict(color=colour, ls=styles.get(law, "-."), marker="o" if law == "impulse" else "s",
                      ms=4, label=f"{law}, {label_m}")
            if np.any(np.isfinite(t)):
                ax.semilogy(modes[order], t, **kw)
            e = err.sel({"law": law, "method": method}).isel(setting=0).values[order]
            if np.any(np.isfinite(e) & (e > 0)):
                axe.semilogy(modes[order], np.where(e > 0, e, np.nan), **kw)
        if ratio_panel:
            r = (wall.sel({"law": "penalty", "method": method}).isel(setting=0).values[order]
                 / wall.sel({"law": "impulse", "method": method}).isel(setting=0).values[order])
            if np.any(np.isfinite(r)):
                axes[1].plot(modes[order], r, color=colour, marker="o", ms=4, label=label_m)
    ax.set_xlabel("number of modes N")
    ax.set_ylabel(f"computation time / time of (impulse, {m_ref}, N = {n0})")
    ax.set_title(f"normalised computation time (1 = {ref * 1e3:.3g} ms)", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, which="both")
    if ratio_panel:
        a = axes[1]
        a.axhline(1.0, color="0.5", lw=0.8)
        a.plot([9], [9.0], marker="*", ms=13, color="k", ls="",
               label="paper, ode45 at rtol = atol = 1e-9 (9x at N = 9)")
        a.set_xlabel("number of modes N")
        a.set_ylabel("time(penalty) / time(impulse), same method")
        a.set_title("penalty / impulse cost ratio (the paper's measure)", fontsize=9)
        a.legend(fontsize=7)
        a.grid(alpha=0.3)
    axe.set_xlabel("number of modes N")
    axe.set_ylabel("max |w - w_exact| at x_i")
    axe.set_title("error against exact (same law and modes)", fontsize=9)
    if not axe.lines:
        axe.text(0.5, 0.5, "every method is the exact method\n(error 0 by definition)",
                 ha="center", va="center", transform=axe.transAxes)
    else:
        axe.legend(fontsize=7)
    axe.grid(alpha=0.3, which="both")
    skipped = ds.attrs.get("skipped", "")
    scene = _scene_title(ds)
    fig.suptitle(title + (f"\n{scene}" if scene else "") + (f"\nskipped: {skipped}" if skipped else ""),
                 fontsize=9)
    fig.tight_layout()
    return fig


WP_FLOOR = 1e-17
"""Where a zero error (the exact method against itself) is drawn on the log axes."""


def _work_precision(ds, plt, title):
    """Work-precision: impact_time_error and energy_error against wall_time_median, log-log,
    one line per method with a marker per ladder rung (exact: a star), for the first law and
    the first mode count of the dataset."""
    law = str(ds["law"].values[0])
    n = int(ds["modes"].values[0])
    methods = [str(v) for v in ds["method"].values]
    wall = _timing_4d(ds, "wall_time_median").sel(law=law, modes=n)
    panels = [("impact_time_error", "impact-time error (max over exact impacts)"),
              ("energy_error", "final energy error, relative")]
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    markers = "osD^v<>ph"
    for ax, (name, ylabel) in zip(axes, panels):
        err = _timing_4d(ds, name).sel(law=law, modes=n)
        floor_used = False
        for mi, method in enumerate(methods):
            t = wall.sel({"method": method}).values
            e = err.sel({"method": method}).values
            keep = np.isfinite(t) & np.isfinite(e)
            if not np.any(keep):
                continue
            zero = keep & (e <= 0)
            floor_used |= bool(np.any(zero))
            y = np.where(e > 0, e, WP_FLOOR)
            key = str(ds["setting_name"].sel({"method": method}).values) if "setting_name" in ds else ""
            colour = colours[mi % len(colours)]
            if method == "exact" and not key:
                ax.loglog(t[keep], y[keep], ls="", marker="*", ms=15, color=colour,
                          mec="k", label="exact (the reference)")
                continue
            label = method + (f", {key} ladder" if key else f" ({_case_label(ds, method)})")
            ax.loglog(t[keep], y[keep], marker=markers[mi % len(markers)], ms=5, color=colour,
                      label=label)
            if key:
                values = ds["setting_value"].sel({"method": method}).values
                for tt, yy, v in zip(t[keep], y[keep], values[keep]):
                    ax.annotate(f"{v:.0e}", (tt, yy), textcoords="offset points", xytext=(4, 3),
                                fontsize=6, color=colour)
        if floor_used:
            ax.axhline(WP_FLOOR, color="0.6", lw=0.6, ls=":")
            ax.text(0.99, WP_FLOOR, f"error 0 (drawn at {WP_FLOOR:g})  ", ha="right",
                    transform=ax.get_yaxis_transform(), fontsize=7, color="0.4", va="bottom")
        ax.set_xlabel("wall time per run, median (s)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    missed = _timing_4d(ds, "missed_impacts").sel(law=law, modes=n) if "missed_impacts" in ds else None
    notes = []
    if missed is not None:
        for method in methods:
            mv = missed.sel({"method": method}).values
            if np.any(np.isfinite(mv) & (mv != 0)):
                notes.append(f"{method} missed impacts per rung: "
                             + ", ".join("-" if not np.isfinite(x) else f"{int(x)}" for x in mv))
    scene = _scene_title(ds)
    fig.suptitle(f"{title}\nwork-precision: law {law}, {n} modes; {scene}"
                 + ("\n" + "; ".join(notes) if notes else ""), fontsize=9)
    fig.tight_layout()
    return fig


def plot_dataset(ds, path: str | os.PathLike[str], dpi: int = 130) -> str:
    """Draw the figure for a sweep dataset into ``path`` (format from its extension)."""
    kind = ds.attrs.get("kind")
    if kind == "convergence":
        from .convergence import plot_convergence

        return plot_convergence(ds, path, dpi=dpi)
    plt = pyplot()
    title = f"{ds.attrs.get('title', 'vibroimpact sweep')}: {ds.attrs.get('sweep_file', '')}"
    if kind == "timing":
        ladder = ds.sizes.get("setting", 1) > 1
        fig = (_work_precision if ladder else _fig13)(ds, plt, title)
    elif kind == "bifurcation":
        fig = (_bifurcation_2d if ds.attrs.get("parameter2") else _bifurcation_1d)(ds, plt, title)
    else:
        raise ValueError(f"kind = {kind!r}: not a vibroimpact sweep dataset "
                         "(expected the attribute kind = 'bifurcation', 'timing' or 'convergence')")
    from .io import atomic_write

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
