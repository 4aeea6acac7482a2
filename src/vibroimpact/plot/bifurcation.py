"""Bifurcation figures: the 1-D diagram (stroboscopic samples, orbit period and the largest
impact velocity per period against the parameter, up and down overlaid) and the 2-D map of
orbit periods."""

from __future__ import annotations

import numpy as np

from ..kernels.status import OK
from ..quantities import DIMENSIONLESS_NOTE, parameter
from .figure import DIRECTIONS, GREY, PALETTE, WIDTH, integer_ticks, stop_line
from .labels import IMPACT_VELOCITY, STROBE_LABEL, axis_values, scene_title, scene_values

PERIOD_TOP = 8
"""Orbit periods from this one up share the top row of the period panel (and colour of the
map)."""


def _swept_dim(ds, key="parameter"):
    path = ds.attrs[key]
    name = path.rsplit(".", 1)[-1]
    return (name if name in ds.dims else path.replace(".", "_")), path


def _directions(ds):
    return list(ds["direction"].values) if "direction" in ds.dims else [None]


def _direction_label(direction, continuation):
    if direction is None:
        return {"up": "followed up", "down": "followed down"}.get(continuation, "independent points")
    return {"up": "followed up (filled)", "down": "followed down (hollow)"}[direction]


def _draw_direction(axes, ds, dim, x, direction):
    """One direction's samples, periods and impact velocities; returns the stopped mask."""
    ax, axp, axv = axes
    sub = ds if direction is None else ds.sel(direction=direction)
    w = sub["strobe_w"].transpose(dim, "period").values
    vmax = sub["max_impact_velocity"].transpose(dim, "period").values
    period = sub["orbit_period"].values.astype(float)
    stopped = sub["status"].values != OK
    xs = np.repeat(x[:, None], w.shape[1], axis=1)
    style = DIRECTIONS[direction]
    label = _direction_label(direction, str(ds.attrs.get("continuation", "none")))
    for mask, colour, label in ((~stopped, style["color"], label),
                                (stopped, GREY, None)):
        if not np.any(mask):
            continue
        kw = dict(style, color=colour, mfc=colour if style["mfc"] != "none" else "none",
                  ls="", rasterized=True)
        ax.plot(xs[mask].ravel(), w[mask].ravel(), label=label, **kw)
        v = vmax[mask].ravel()
        keep = np.isfinite(v)
        axv.plot(xs[mask].ravel()[keep], v[keep], **kw)
        axp.plot(x[mask], np.minimum(period[mask], PERIOD_TOP), **kw)
    return stopped


def bifurcation_1d(ds, plt):
    """The diagram and its caption.  Up filled, down hollow (two hues); stopped runs grey and
    marked by a triangle at the top edge."""
    dim, path = _swept_dim(ds)
    x, xlabel, integer = axis_values(ds, dim, path)
    values = scene_values(ds)
    directions = _directions(ds)
    fig, axes = plt.subplots(3, 1, figsize=(WIDTH, 6.4), sharex=True, layout="constrained",
                             gridspec_kw={"height_ratios": [3.0, 1.1, 1.4]})
    ax, axp, axv = axes
    n_stopped = 0
    for direction in directions:
        stopped = _draw_direction(axes, ds, dim, x, direction)
        n_stopped += int(stopped.sum())
        if np.any(stopped):
            ax.plot(x[stopped], np.full(int(stopped.sum()), 0.985), ls="", marker="v", ms=4,
                    color=GREY, mec="0.3", mew=0.4, transform=ax.get_xaxis_transform(),
                    label="run stopped early (grey)" if direction == directions[0] else None)
    stop_line(ax, ds["strobe_w"].values)
    ax.set_ylabel(STROBE_LABEL)
    axp.set_ylabel("orbit period")
    axp.set_ylim(-0.6, PERIOD_TOP + 0.6)
    axp.set_yticks([0, 1, 2, 4, 6, PERIOD_TOP])
    axp.set_yticklabels(["none", "1", "2", "4", "6", f"≥{PERIOD_TOP}"])
    axv.set_ylabel(f"largest {IMPACT_VELOCITY}\nper period")
    axv.set_xlabel(xlabel)
    if integer:
        integer_ticks(axv.xaxis)
    handles, labels = ax.get_legend_handles_labels()
    ax.legend(handles, labels, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncols=len(labels),
              markerscale=1.8, borderaxespad=0.2)
    fig.suptitle(scene_title(values, omit=(path,)))
    return fig, _caption_1d(ds, values, path, directions, n_stopped)


def _caption_1d(ds, values, path, directions, n_stopped):
    a = ds.attrs
    follow = {"both": "followed up (filled blue) and down (hollow vermillion) in the parameter, "
                      "each point starting from its neighbour's final state, so coexisting "
                      "attractors and hysteresis show",
              "up": "followed up, each point starting from its neighbour's final state",
              "down": "followed down, each point starting from its neighbour's final state"}
    how = follow.get(str(a.get("continuation", "none")),
                     "every point started from the scene's initial state")
    stopped = (f" {n_stopped} runs stopped early (e.g. max_impacts); their samples up to there "
               "are grey and a triangle marks them at the top." if n_stopped else "")
    q = parameter(path)
    against = q.long_name if q.long_name == path else f"the {q.long_name} {q.symbol}"
    return (f"Bifurcation diagram against {against} of the forced beam with a stop ("
            f"{scene_title(values, omit=(path,), tex=False)}). Top: the displacement at the stop "
            f"w(x_i, t_n), sampled at forcing phase zero (t_n = 2πn/Ω) over the last "
            f"{a.get('record_periods', '?')} periods after {a.get('transient_periods', '?')} "
            f"transient ones. Middle: the smallest period (in forcing periods) after which the "
            f"sampled modal state repeats to a relative tolerance {a.get('tolerance', '?')} "
            f"('none': quasi-periodic, chaotic or not settled; ≥{PERIOD_TOP} shared). Bottom: "
            f"the largest impact velocity v⁻ at x_i in each recorded period (none: no impact). "
            f"Points {how}.{stopped} {DIMENSIONLESS_NOTE}.")


def bifurcation_2d(ds, plt):
    """Orbit period over the two parameters, one panel per continuation direction."""
    from matplotlib.colors import ListedColormap

    (d1, p1), (d2, p2) = _swept_dim(ds), _swept_dim(ds, "parameter2")
    directions = _directions(ds)
    fig, axes = plt.subplots(1, len(directions), figsize=(WIDTH, 3.4 if len(directions) > 1 else 4.6),
                             squeeze=False, layout="constrained", sharey=True)
    cmap = ListedColormap([GREY, "white", *PALETTE[:PERIOD_TOP]])
    x, xl, _ = axis_values(ds, d1, p1)
    y, yl, _ = axis_values(ds, d2, p2)
    for ax, direction in zip(axes[0], directions):
        sub = ds if direction is None else ds.sel(direction=direction)
        period = np.minimum(sub["orbit_period"].transpose(d1, d2).values, PERIOD_TOP)
        code = np.where(sub["status"].transpose(d1, d2).values != OK, -1, period).astype(float)
        mesh = ax.pcolormesh(x, y, code.T, cmap=cmap, vmin=-1.5, vmax=PERIOD_TOP + 0.5,
                             shading="nearest", edgecolors="0.8", linewidth=0.2)
        ax.set_xlabel(xl)
        ax.grid(False)
        if direction:
            ax.set_title(f"followed {direction}")
    axes[0][0].set_ylabel(yl)
    cbar = fig.colorbar(mesh, ax=axes[0].tolist(), ticks=np.arange(-1, PERIOD_TOP + 1))
    cbar.ax.set_yticklabels(["stopped", "none"] + [str(p) for p in range(1, PERIOD_TOP)]
                            + [f"≥{PERIOD_TOP}"])
    cbar.set_label("orbit period")
    values = scene_values(ds)
    fig.suptitle(scene_title(values, omit=(p1, p2)))
    caption = (f"Orbit period (in forcing periods; 'none': no period found, grey: run stopped "
               f"early) over {p1} and {p2}, {scene_title(values, omit=(p1, p2), tex=False)}. "
               f"{DIMENSIONLESS_NOTE}.")
    return fig, caption
