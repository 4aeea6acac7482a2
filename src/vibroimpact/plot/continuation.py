"""The branch figure: continued orbits (stable solid, unstable dashed) with their special
points marked and labelled, over the brute-force bifurcation diagram and other branches when
given; below, the multipliers' moduli against the parameter with the unit line."""

from __future__ import annotations

import numpy as np

from ..quantities import DIMENSIONLESS_NOTE, parameter
from .bifurcation import _swept_dim
from .figure import BLACK, DIRECTIONS, GREEN, ORANGE, PURPLE, SKY, WIDTH, stop_line
from .labels import STROBE_LABEL, axis_values, scene_title, scene_values

BRANCH_COLOURS = (BLACK, GREEN, PURPLE)
SPECIAL_STYLE = {            # kind: (marker, colour, short label, name)
    "fold": ("s", ORANGE, "F", "fold"),
    "period_doubling": ("D", PURPLE, "PD", "period doubling"),
    "neimark_sacker": ("^", GREEN, "NS", "Neimark–Sacker"),
    "grazing": ("o", SKY, "G", "grazing"),
}
"""How each kind of special point is marked, its label beside the mark and its name."""
SWEEP_STYLE = {"up": dict(DIRECTIONS["up"], alpha=0.5), "down": dict(DIRECTIONS["down"], alpha=0.5),
               None: dict(DIRECTIONS[None], alpha=0.5)}


def branch_x(ds):
    """(parameter values along the branch, the special points' values, axis label)."""
    path = ds.attrs["parameter"]
    name = path.rsplit(".", 1)[-1]
    x, label, _ = axis_values(ds, name, path)
    special = np.asarray(ds[f"special_{name}"].values, dtype=float)
    if path == "forcing.omega":
        special = special / np.pi**2
    return x, special, label


def _draw_sweep(ax, sweep, path, window):
    """The brute-force diagram within the branches' ``window`` of the parameter: every
    stroboscopic sample, up and down overlaid."""
    if sweep.attrs.get("parameter") != path or sweep.attrs.get("parameter2"):
        raise ValueError(f"--over: a bifurcation sweep of {path} is needed (got "
                         f"parameter = {sweep.attrs.get('parameter')!r})")
    dim, _ = _swept_dim(sweep)
    x, _, _ = axis_values(sweep, dim, path)
    inside = (x >= window[0]) & (x <= window[1])
    x = x[inside]
    directions = list(sweep["direction"].values) if "direction" in sweep.dims else [None]
    for direction in directions:
        sub = sweep if direction is None else sweep.sel(direction=direction)
        w = sub["strobe_w"].transpose(dim, "period").values[inside]
        xs = np.repeat(x[:, None], w.shape[1], axis=1)
        style = dict(SWEEP_STYLE[direction], ls="", rasterized=True)
        label = {"up": "sweep followed up", "down": "sweep followed down"}.get(direction, "sweep")
        ax.plot(xs.ravel(), w.ravel(), label=label, **style)


def _draw_branch(ax, axm, ds, colour, first):
    """One branch: strobe_w (stable solid, unstable dashed), its multipliers, its special
    points."""
    x, special, _ = branch_x(ds)
    w = ds["strobe_w"].values
    stable = ds["stable"].values == 1
    impacts = int(ds.attrs["impacts_per_orbit"])
    what = (f"period-{ds.attrs['period']}, " if int(ds.attrs["period"]) > 1 else "") + \
        (f"{impacts}-impact" if impacts else "non-impacting")
    for mask, ls, text in ((stable, "-", "stable"), (~stable, "--", "unstable")):
        shown = np.where(mask | np.roll(mask, 1) | np.roll(mask, -1), w, np.nan)   # joined ends
        if mask.size > 1:
            shown[0] = w[0] if mask[0] or mask[1] else np.nan
        ax.plot(x, np.where(mask, w, np.nan) if ls == "-" else shown, ls=ls, color=colour,
                lw=1.4, label=f"{what} branch, {text}" if np.any(mask) else None, zorder=5)
    mu = ds["multiplier_abs"].values
    for k in range(mu.shape[1]):
        axm.plot(x, mu[:, k], color=colour, lw=1.0 if k == 0 else 0.6,
                 alpha=1.0 if k == 0 else 0.5, zorder=4)
    seen = set()
    for i, kind in enumerate(ds["special_kind"].values):
        marker, c, short, long = SPECIAL_STYLE[str(kind)]
        label = f"{short}: {long}" if (first and kind not in seen) else None
        seen.add(kind)
        y = float(ds["special_strobe_w"].values[i])
        ax.plot([special[i]], [y], marker=marker, color=c, mec=BLACK, mew=0.6, ms=6, ls="",
                zorder=6, label=label)
        ax.annotate(f"{short} {special[i]:.4g}", (special[i], y), xytext=(4, 4),
                    textcoords="offset points", fontsize=8, zorder=7)
        axm.axvline(special[i], color=c, lw=0.6, ls=":")


def continuation_figure(ds, plt, over=()):
    """The figure and its caption: the branch ``ds`` over the datasets in ``over``
    (bifurcation sweeps of the same parameter, other branches)."""
    path = ds.attrs["parameter"]
    sweeps = [o for o in over if o.attrs.get("kind") == "bifurcation"]
    branches = [ds] + [o for o in over if o.attrs.get("kind") == "continuation"]
    for o in over:
        if o.attrs.get("kind") not in ("bifurcation", "continuation"):
            raise ValueError(f"--over: kind = {o.attrs.get('kind')!r}: expected a bifurcation "
                             "sweep or a continuation dataset")
        if o.attrs.get("kind") == "continuation" and o.attrs.get("parameter") != path:
            raise ValueError(f"--over: a branch of {o.attrs.get('parameter')!r}, not of {path!r}")
    fig, (ax, axm) = plt.subplots(2, 1, figsize=(WIDTH, 6.0), sharex=True, layout="constrained",
                                  gridspec_kw={"height_ratios": [3.0, 1.6]})
    xs = np.concatenate([branch_x(b)[0] for b in branches])
    pad = 0.06 * max(float(np.ptp(xs)), 1e-12)
    window = (float(xs.min()) - pad, float(xs.max()) + pad)
    for sweep in sweeps:
        _draw_sweep(ax, sweep, path, window)
    for i, branch in enumerate(branches):
        _draw_branch(ax, axm, branch, BRANCH_COLOURS[i % len(BRANCH_COLOURS)], i == 0)
    stop_line(ax, np.concatenate([b["strobe_w"].values for b in branches]))
    axm.axhline(1.0, color="0.3", lw=0.9, ls="--")
    axm.set_xlim(*window)
    axm.set_yscale("log")
    axm.set_ylabel(r"Floquet multipliers $|\mu|$")
    ax.set_ylabel(STROBE_LABEL)
    axm.set_xlabel(branch_x(ds)[2])
    handles, labels = ax.get_legend_handles_labels()
    ax.legend(handles, labels, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncols=3,
              markerscale=1.2, borderaxespad=0.2)
    values = scene_values(ds)
    fig.suptitle(scene_title(values, omit=(path,)))
    return fig, _caption(ds, branches, sweeps, values, path, window)


def _jumps(sweep, path, window) -> str:
    """Where each direction of a sweep gets onto or off the stop (orbit_impacts between 0
    and more), within the window: '; followed up, it leaves the stop between 1.692 and 1.696'."""
    dim, _ = _swept_dim(sweep)
    x, _, _ = axis_values(sweep, dim, path)
    directions = list(sweep["direction"].values) if "direction" in sweep.dims else [None]
    parts = []
    for direction in directions:
        sub = sweep if direction is None else sweep.sel(direction=direction)
        free = sub["orbit_impacts"].values == 0
        for i in np.flatnonzero(free[1:] != free[:-1]):
            if window[0] <= x[i] and x[i + 1] <= window[1]:
                going = free[i + 1] if direction != "down" else free[i]
                parts.append(f"followed {direction or 'independently'}, it "
                             f"{'leaves' if going else 'gets onto'} the stop between "
                             f"{x[i]:.4g} and {x[i + 1]:.4g}")
    return ("; " + "; ".join(parts)) if parts else ""


def _caption(ds, branches, sweeps, values, path, window):
    q = parameter(path)
    against = q.long_name if q.long_name == path else f"the {q.long_name} {q.symbol}"
    at = "at Ω/ω₁ = " if path == "forcing.omega" else "at "
    found = []
    for b in branches:
        x, special, _ = branch_x(b)
        for kind, s in zip(b["special_kind"].values, special):
            found.append(f"{SPECIAL_STYLE[str(kind)][3]} {at}{s:.5g}")
    over = (" Behind them, the brute-force bifurcation diagram (every stroboscopic sample "
            "w(x_i, t_n) after the transient, followed up and down in the parameter)"
            + "".join(_jumps(sweep, path, window) for sweep in sweeps) + "." if sweeps else "")
    periods = sorted({int(b.attrs["period"]) for b in branches})
    period = " and ".join(str(v) for v in periods)
    return (f"Periodic orbits of period {period} continued in {against} "
            f"({scene_title(values, omit=(path,), tex=False)}) by pseudo-arclength "
            f"continuation of their multi-segment shooting system (fixed impact sequence). "
            f"Top: the orbit's displacement at the stop at forcing phase zero, solid where it "
            f"is stable (every Floquet multiplier inside the unit circle), dashed where it is "
            f"not; marked: the located special points ({'; '.join(found) or 'none'}; F fold, "
            f"PD period doubling, NS Neimark–Sacker, G grazing, where a branch ends).{over} "
            f"Bottom: the moduli of the multipliers over the simulated modes (the largest "
            f"drawn heavier) and the unit circle |μ| = 1. {DIMENSIONLESS_NOTE}.")
