"""Bifurcation figures: the 1-D diagram (stroboscopic samples, orbit period and the largest
impact velocity per period against the parameter, up and down overlaid) and the 2-D atlas of
orbit types (:func:`orbit_types`: p/n orbits, non-impacting, chaotic, no period found, failed,
not run)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import xarray as xr

from ..kernels.status import OK
from ..quantities import DIMENSIONLESS_NOTE, parameter
from ..sweep.spec import STATUS_NAMES
from .figure import BLACK, DIRECTIONS, GREY, ORANGE, WIDTH, integer_ticks, stop_line
from .labels import (IMPACT_VELOCITY, STROBE_LABEL, axis_values, scene_title, scene_values,
                     with_unit)

PERIOD_TOP = 8
"""Orbit periods from this one up share the top row of the period panel."""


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


# --------------------------------------------------------------------------- 2-D atlas

TOP_ORBITS = 9
"""The most frequent p/n orbits get their own colour; rarer ones are pooled as 'other periodic'."""
ORBIT_COLOURS = ("#CC6677", "#332288", "#117733", "#88CCEE", "#882255", "#44AA99", "#999933",
                 "#AA4499", ORANGE)
"""Colours of the p/n classes in (period, impacts) order: Paul Tol's muted qualitative scheme
(colour-blind safe; its sand kept for 'other periodic') and Okabe & Ito's orange."""
NON_IMPACTING = "non-impacting (p/0)"
NON_IMPACTING_UNSETTLED = "no impact, no period"
OTHER_PERIODIC = "other periodic"
CHAOTIC = r"chaotic ($\lambda_{\max} > 0$)"
NO_PERIOD = "no period found"
NO_PERIOD_LYAPUNOV = r"no period, $\lambda_{\max} \leq 0$"
FAILED = "run stopped early"
NOT_RUN = "not run"
SPECIAL_COLOURS = {
    NON_IMPACTING: "#FFFFFF", NON_IMPACTING_UNSETTLED: "#CCDDAA", OTHER_PERIODIC: "#DDCC77",
    CHAOTIC: BLACK, NO_PERIOD: "0.35", NO_PERIOD_LYAPUNOV: "0.35", FAILED: GREY,
    NOT_RUN: "0.85",
}
"""Fixed colours of the classes that are not a p/n orbit (white: the beam never touches the
stop; greys and black: no orbit)."""


class OrbitTypes(NamedTuple):
    """The orbit type of every point: ``codes`` (integers on the dataset's point dimensions)
    index ``labels``, whose ``colours`` and point ``counts`` go with them."""

    codes: xr.DataArray
    labels: tuple
    colours: tuple
    counts: np.ndarray


def _status_code(status, name: str, default):
    """The code of a status by its name in the variable's CF flags (the package's table for
    files without them); ``default`` where the file has no such status."""
    values, meanings = status.attrs.get("flag_values"), status.attrs.get("flag_meanings")
    if values is None or meanings is None:
        table = STATUS_NAMES
    else:
        table = dict(zip(np.atleast_1d(values).tolist(), str(meanings).split()))
    return {v: k for k, v in table.items()}.get(name, default)


def _impacting_classes(period, impacts, top: int):
    """The p/n pairs of the impacting orbits: the ``top`` most frequent (ties: shorter first)
    in (period, impacts) order, and for every point its pair's rank there (-1: pooled)."""
    key = period.astype(np.int64) * (1 << 32) + impacts.astype(np.int64)
    pairs, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    kept = np.sort(pairs[np.argsort(-counts, kind="stable")[:top]])
    rank = np.full(pairs.size, -1)
    rank[np.searchsorted(pairs, kept)] = np.arange(kept.size)
    labels = [f"{k >> 32}/{k & 0xFFFFFFFF}" for k in kept.tolist()]
    return labels, rank[inverse.reshape(-1)]


def orbit_types(ds, top: int = TOP_ORBITS) -> OrbitTypes:
    """Classify every point of a bifurcation dataset, first match wins: not run (status
    ``not_run``), run stopped early (any other status but ``ok``), non-impacting periodic
    (orbit_impacts 0), each p/n orbit (the ``top`` most frequent; the others 'other periodic'),
    chaotic (no period and ``lyapunov_max`` > 0, only where the variable exists),
    non-impacting with no period found (no impact in any recorded period), no period found.
    Classes that no point has are left out."""
    period = ds["orbit_period"].values
    impacts = ds["orbit_impacts"].values
    status = ds["status"].values
    ok = _status_code(ds["status"], "ok", OK)
    not_run = status == _status_code(ds["status"], "not_run", None)
    failed = ~not_run & (status != ok)
    good = status == ok
    periodic = good & (period > 0)
    none = good & (period <= 0)
    lyapunov = ds["lyapunov_max"].values if "lyapunov_max" in ds else None
    chaotic = none & (lyapunov > 0) if lyapunov is not None else np.zeros_like(none)
    free = np.zeros_like(none)
    if "impacts" in ds:
        recorded = ds["impacts"].transpose(*ds["orbit_period"].dims, ...).values
        free = (np.nansum(recorded, axis=-1) == 0) & np.isfinite(recorded).any(axis=-1)
    impacting = periodic & (impacts != 0)
    pair_labels, rank = _impacting_classes(period[impacting], impacts[impacting], top)
    no_period = NO_PERIOD if lyapunov is None else NO_PERIOD_LYAPUNOV
    classes = [(NON_IMPACTING, periodic & (impacts == 0))]
    for i, label in enumerate(pair_labels):
        classes.append((label, _placed(impacting, rank == i)))
    classes += [(OTHER_PERIODIC, _placed(impacting, rank < 0)),
                (CHAOTIC, chaotic), (NON_IMPACTING_UNSETTLED, none & ~chaotic & free),
                (no_period, none & ~chaotic & ~free), (FAILED, failed), (NOT_RUN, not_run)]
    codes = np.full(period.shape, -1, dtype=np.int16)
    labels, counts = [], []
    for label, mask in classes:
        if np.any(mask):
            codes[mask] = len(labels)
            labels.append(label)
            counts.append(int(mask.sum()))
    colours = _class_colours(labels)
    coded = xr.DataArray(codes, dims=ds["orbit_period"].dims, coords=ds["orbit_period"].coords)
    return OrbitTypes(coded, tuple(labels), colours, np.array(counts))


def _placed(where, values):
    """A mask of ``where``'s shape that is ``values`` at its true entries."""
    out = np.zeros(where.shape, dtype=bool)
    out[where] = values
    return out


def _class_colours(labels) -> tuple:
    palette = iter(ORBIT_COLOURS)
    return tuple(SPECIAL_COLOURS[lb] if lb in SPECIAL_COLOURS else next(palette) for lb in labels)


def _cell_edges(values):
    """Cell boundaries of sorted (possibly non-uniform) centres: the midpoints, the ends
    extended by half the neighbouring spacing."""
    v = np.asarray(values, dtype=float)
    if v.size == 1:
        half = 0.05 * abs(v[0]) or 0.5
        return np.array([v[0] - half, v[0] + half])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def _uniform(values) -> bool:
    step = np.diff(values)
    return step.size > 0 and np.allclose(step, step[0], rtol=1e-6, atol=0.0)


def _draw_types(ax, x, y, codes, cmap, norm):
    """The class image, x and y sorted: an image on a uniform grid, else cells between the
    midpoints of the values; rasterized either way, so a vector file stays small."""
    ix, iy = np.argsort(x, kind="stable"), np.argsort(y, kind="stable")
    x, y, codes = x[ix], y[iy], codes[np.ix_(iy, ix)]
    xe, ye = _cell_edges(x), _cell_edges(y)
    if _uniform(x) and _uniform(y):
        ax.imshow(codes, cmap=cmap, norm=norm, origin="lower", aspect="auto",
                  interpolation="nearest", extent=(xe[0], xe[-1], ye[0], ye[-1]),
                  rasterized=True)
    else:
        ax.pcolormesh(xe, ye, codes, cmap=cmap, norm=norm, rasterized=True)
    ax.set_xlim(xe[0], xe[-1])
    ax.set_ylim(ye[0], ye[-1])


def _share(count: int, total: int) -> str:
    share = 100.0 * count / total
    return "< 0.1 %" if share < 0.1 else f"{share:.1f} %" if share < 10 else f"{share:.0f} %"


def bifurcation_2d(ds, plt):
    """The atlas: the orbit type (:func:`orbit_types`) over the two parameters, one panel per
    continuation direction, a legend of the classes with their share of points."""
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    (d1, p1), (d2, p2) = _swept_dim(ds), _swept_dim(ds, "parameter2")
    directions = _directions(ds)
    types = orbit_types(ds)
    cmap = ListedColormap(types.colours)
    norm = BoundaryNorm(np.arange(len(types.labels) + 1) - 0.5, len(types.labels))
    x, xl, xint = axis_values(ds, d1, p1)
    y, yl, yint = axis_values(ds, d2, p2)
    height = 3.6 if len(directions) > 1 else 4.4
    fig, axes = plt.subplots(1, len(directions), figsize=(WIDTH, height), squeeze=False,
                             layout="constrained", sharey=True)
    for ax, direction in zip(axes[0], directions):
        codes = types.codes if direction is None else types.codes.sel(direction=direction)
        _draw_types(ax, x, y, codes.transpose(d2, d1).values, cmap, norm)
        ax.set_xlabel(with_unit(xl, p1))
        ax.grid(False)
        if xint:
            integer_ticks(ax.xaxis)
        if direction:
            ax.set_title(f"followed {direction}")
    axes[0][0].set_ylabel(with_unit(yl, p2))
    if yint:
        integer_ticks(axes[0][0].yaxis)
    total = int(types.counts.sum())
    handles = [Patch(facecolor=c, edgecolor="0.4", linewidth=0.5,
                     label=f"{lb}: {_share(n, total)}")
               for lb, c, n in zip(types.labels, types.colours, types.counts)]
    fig.legend(handles=handles, loc="outside right center", alignment="left", handlelength=1.2,
               title="orbit type p/n:\nshare of points")
    values = scene_values(ds)
    fig.suptitle("Orbit types of the forced beam, " + scene_title(values, omit=(p1, p2)))
    return fig, _caption_2d(ds, values, (p1, p2), types)


def _caption_2d(ds, values, paths, types):
    a = ds.attrs
    p1, p2 = (parameter(p) for p in paths)
    chain = (f"in {p1.symbol}, each {p2.symbol} a chain of points each starting from its "
             "neighbour's final state")
    follow = {"both": f"followed up (left) and down (right) {chain}",
              "up": f"followed up {chain}", "down": f"followed down {chain}"}
    how = follow.get(str(a.get("continuation", "none")),
                     "every point started from the scene's initial state")
    lyapunov = ("'chaotic': no period found and the largest Lyapunov exponent λ_max (per unit "
                "time, over the recorded periods) positive; 'no period, λ_max ≤ 0': no period "
                "found and λ_max not positive or not available (quasi-periodic, or a transient "
                "not yet settled). " if "lyapunov_max" in ds else
                "'no period found': quasi-periodic, chaotic or not settled (the file has no "
                "lyapunov_max: stability off). ")
    return (f"Orbit types of the forced beam with a stop over the {p1.long_name} {p1.symbol} "
            f"and the {p2.long_name} {p2.symbol} ({scene_title(values, omit=paths, tex=False)}; "
            f"{int(types.counts.sum())} points). A point's class is p/n: the smallest period p "
            f"(in forcing periods) after which the stroboscopic modal state repeats to a "
            f"relative tolerance {a.get('tolerance', '?')}, looked for up to max_period "
            f"{a.get('max_period', '?')} over the last {a.get('record_periods', '?')} periods "
            f"after {a.get('transient_periods', '?')} transient ones, with n impacts per orbit; "
            f"the {TOP_ORBITS} most frequent p/n have their own colour, rarer ones are 'other "
            f"periodic'. White, 'non-impacting (p/0)': a periodic orbit that never touches the "
            f"stop; 'no impact, no period': no impact in any recorded period but still "
            f"drifting (not settled). "
            f"{lyapunov}'run stopped early': any status but ok (e.g. max_impacts, chatter, an "
            f"error); 'not run': not computed yet (an interrupted, streamed run). Each class's "
            f"share of the points is in the legend. Points {how}. {DIMENSIONLESS_NOTE}.")
