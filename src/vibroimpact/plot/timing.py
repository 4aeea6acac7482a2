"""Timing figures: the paper's Fig. 13 (time against modes per law and method) and the
work-precision diagram of a settings ladder."""

from __future__ import annotations

import math

import numpy as np

try:
    import tomllib
except ImportError:  # pragma: no cover - Python < 3.11
    import tomli as tomllib


def _case_label(ds, method, setting=0) -> str:
    """'dopri5 (rtol=1e-09, atol=1e-12)' from the dataset's solver_settings, if any."""
    if "solver_settings" not in ds:
        return str(method)
    text = str(ds["solver_settings"].sel(solver=method).values[setting])
    return f"{method} ({text})" if text else str(method)


def _timing_4d(ds, name):
    """A timing variable as (law, method, modes, setting) (older files have no setting)."""
    da = ds[name]
    if "setting" not in da.dims:
        da = da.expand_dims(setting=[0], axis=-1)
    return da.transpose("law", "solver", "modes", "setting")


def _scene_title(ds) -> str:
    """One line of the base scene's parameters (from the scene_toml attribute)."""
    try:
        s = tomllib.loads(ds.attrs.get("scene_toml", ""))
    except (tomllib.TOMLDecodeError, TypeError):     # a title is not worth failing over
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


def fig13(ds, plt, title):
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
    methods = [str(v) for v in ds["solver"].values]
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
            t = wall.sel(law=law, solver=method).isel(setting=0).values[order] / ref
            kw = dict(color=colour, ls=styles.get(law, "-."), marker="o" if law == "impulse" else "s",
                      ms=4, label=f"{law}, {label_m}")
            if np.any(np.isfinite(t)):
                ax.semilogy(modes[order], t, **kw)
            e = err.sel(law=law, solver=method).isel(setting=0).values[order]
            if np.any(np.isfinite(e) & (e > 0)):
                axe.semilogy(modes[order], np.where(e > 0, e, np.nan), **kw)
        if ratio_panel:
            r = (wall.sel(law="penalty", solver=method).isel(setting=0).values[order]
                 / wall.sel(law="impulse", solver=method).isel(setting=0).values[order])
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


def work_precision(ds, plt, title):
    """Work-precision: impact_time_error and energy_error against wall_time_median, log-log,
    one line per method with a marker per ladder rung (exact: a star), for the first law and
    the first mode count of the dataset."""
    law = str(ds["law"].values[0])
    n = int(ds["modes"].values[0])
    methods = [str(v) for v in ds["solver"].values]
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
            t = wall.sel(solver=method).values
            e = err.sel(solver=method).values
            keep = np.isfinite(t) & np.isfinite(e)
            if not np.any(keep):
                continue
            zero = keep & (e <= 0)
            floor_used |= bool(np.any(zero))
            y = np.where(e > 0, e, WP_FLOOR)
            key = str(ds["setting_name"].sel(solver=method).values) if "setting_name" in ds else ""
            colour = colours[mi % len(colours)]
            if method == "exact" and not key:
                ax.loglog(t[keep], y[keep], ls="", marker="*", ms=15, color=colour,
                          mec="k", label="exact (the reference)")
                continue
            label = method + (f", {key} ladder" if key else f" ({_case_label(ds, method)})")
            ax.loglog(t[keep], y[keep], marker=markers[mi % len(markers)], ms=5, color=colour,
                      label=label)
            if key:
                values = ds["setting_value"].sel(solver=method).values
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
            mv = missed.sel(solver=method).values
            if np.any(np.isfinite(mv) & (mv != 0)):
                notes.append(f"{method} missed impacts per rung: "
                             + ", ".join("-" if not np.isfinite(x) else f"{int(x)}" for x in mv))
    scene = _scene_title(ds)
    fig.suptitle(f"{title}\nwork-precision: law {law}, {n} modes; {scene}"
                 + ("\n" + "; ".join(notes) if notes else ""), fontsize=9)
    fig.tight_layout()
    return fig
