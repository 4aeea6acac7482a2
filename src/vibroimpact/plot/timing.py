"""Timing figures: the paper's Fig. 13 (time against modes per law and method) and the
work-precision diagram of a settings ladder, with the scene's error floor and the missed and
extra impacts where the file has them."""

from __future__ import annotations

import numpy as np

from ..quantities import DIMENSIONLESS_NOTE
from .figure import BLACK, PALETTE, WIDTH, integer_ticks
from .labels import scene_title, scene_values

LAW_STYLES = {"impulse": ("-", "o"), "penalty": ("--", "s"), "collocation": (":", "^")}
FLOOR_LABEL = "error floor of the scene (exact from a state perturbed by a few ulps)"
MISSED_LABEL = "missed or extra impacts (counts in the caption)"
WP_FLOOR = 1e-17
"""Where a zero error (the exact method against itself) is drawn on the log axes."""


def _case_label(ds, method, setting=0) -> str:
    """'dopri5 (rtol=1e-09, atol=1e-12)' from the dataset's solver_settings, if any."""
    if "solver_settings" not in ds:
        return str(method)
    text = str(ds["solver_settings"].sel(solver=method).values[setting])
    return f"{method} ({text})" if text else str(method)


def _timing_4d(ds, name):
    """A timing variable as (law, solver, modes, setting) (older files have no setting)."""
    da = ds[name]
    if "setting" not in da.dims:
        da = da.expand_dims(setting=[0], axis=-1)
    return da.transpose("law", "solver", "modes", "setting")


def impact_count_errors(ds):
    """(missed, extra) impacts as (law, solver, modes, setting) arrays, both >= 0: from
    ``missed_impacts`` and ``extra_impacts``, or, in older files, the signed ``missed_impacts``
    (negative: extra); ``None`` without either."""
    if "missed_impacts" not in ds:
        return None
    missed = _timing_4d(ds, "missed_impacts").values.astype(float)
    if "extra_impacts" in ds:
        return missed, _timing_4d(ds, "extra_impacts").values.astype(float)
    return np.where(missed > 0, missed, 0.0), np.where(missed < 0, -missed, 0.0)


def _count_notes(ds, methods, laws, rows):
    """'dopri5, impulse, N = 3: 2 missed' for every case with missed or extra impacts."""
    counts = impact_count_errors(ds)
    if counts is None:
        return []
    notes = []
    for li, mi, ni, si in rows:
        m, e = counts[0][li, mi, ni, si], counts[1][li, mi, ni, si]
        if (np.isfinite(m) and m > 0) or (np.isfinite(e) and e > 0):
            parts = [f"{int(m)} missed" if m > 0 else "", f"{int(e)} extra" if e > 0 else ""]
            where = f"{methods[mi]}, {laws[li]}, N = {int(ds['modes'].values[ni])}"
            if ds.sizes.get("setting", 1) > 1:
                where += f", {_case_label(ds, methods[mi], si)}"
            notes.append(f"{where}: {' and '.join(p for p in parts if p)}")
    return notes


def _flagged(ds, law_i, method_i):
    """(modes, setting) mask of the cases of one law and method with missed or extra impacts;
    ``None`` where the file does not count them."""
    counts = impact_count_errors(ds)
    if counts is None:
        return None
    bad = (np.nan_to_num(counts[0]) > 0) | (np.nan_to_num(counts[1]) > 0)
    return bad[law_i, method_i]


def _floor(ds, name, law, modes_index):
    """The error floor of ``name`` (variable ``<name>_floor``, dims (law, modes)) at the modes
    ``modes_index``, or ``None`` where the file has none."""
    if f"{name}_floor" not in ds:
        return None
    f = np.asarray(ds[f"{name}_floor"].sel(law=law).values, dtype=float)[modes_index]
    return f if np.any(np.isfinite(f) & (f > 0)) else None


def fig13(ds, plt):
    """Fig. 13: computation time against modes, one line per (law, method), setting 0.

    The paper (Vyasarayani et al. 2010, Fig. 13) plots "normalized computation times" and
    reads the penalty/impulse ratio off it ("nine times slower ... when nine modes are
    considered"); its text does not say what the times are divided by.  Here: by the time of
    the impulse law with the fewest modes for the fastest method there (named in the caption),
    on a log axis because the methods differ by orders of magnitude; (b) the penalty/impulse
    ratio per method, the number the paper quotes; (c) the error against the exact method, with
    the scene's error floor where the file has it.  Returns (figure, caption).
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
        m_ref, ref = methods[int(np.nanargmin(first))], float(np.nanmin(first))
    else:
        m_ref, ref = methods[0], 1.0
    fig, grid = plt.subplots(2, 2, figsize=(WIDTH, 5.8), layout="constrained")
    ax, axr, axe, legend_ax = grid[0, 0], grid[0, 1], grid[1, 0], grid[1, 1]
    ratio_panel = "impulse" in laws and "penalty" in laws
    flagged_any = floor_any = False
    for mi, method in enumerate(methods):
        colour = PALETTE[mi % len(PALETTE)]
        for li, law in enumerate(laws):
            ls, marker = LAW_STYLES.get(law, ("-.", "D"))
            kw = dict(color=colour, ls=ls, marker=marker, ms=4,
                      label=f"{law}, {_case_label(ds, method)}")
            t = wall.sel(law=law, solver=method).isel(setting=0).values[order] / ref
            if np.any(np.isfinite(t)):
                ax.semilogy(modes[order], t, **kw)
            e = err.sel(law=law, solver=method).isel(setting=0).values[order]
            if method != "exact" and np.any(np.isfinite(e) & (e > 0)):
                axe.semilogy(modes[order], np.where(e > 0, e, np.nan), **kw)
                bad = _flagged(ds, li, mi)
                if bad is not None and np.any(bad[order, 0]):
                    flagged_any = True
                    axe.plot(modes[order][bad[order, 0]], np.where(e > 0, e, WP_FLOOR)[bad[order, 0]],
                             ls="", marker="o", ms=9, mfc="none", mec=BLACK, mew=0.9)
        if ratio_panel:
            r = (wall.sel(law="penalty", solver=method).isel(setting=0).values[order]
                 / wall.sel(law="impulse", solver=method).isel(setting=0).values[order])
            if np.any(np.isfinite(r)):
                axr.plot(modes[order], r, color=colour, marker="o", ms=4)
    for law in laws:
        f = _floor(ds, "error", law, order)
        if f is not None:
            floor_any = True
            axe.semilogy(modes[order], f, color="0.45", lw=1.0,
                         ls=LAW_STYLES.get(law, ("-.",))[0], marker="", zorder=1)
    ax.set_ylabel(r"computation time $t/t_0$")
    ax.set_title(f"(a) normalised computation time, $t_0$ = {ref * 1e3:.3g} ms")
    if ratio_panel:
        axr.axhline(1.0, color="0.5", lw=0.8)
        axr.plot([9], [9.0], marker="*", ms=12, color=BLACK, ls="", label="paper (ode45): 9x at N = 9")
        axr.set_ylabel(r"$t_{\mathrm{penalty}} / t_{\mathrm{impulse}}$")
        axr.set_title("(b) penalty / impulse cost, same method")
        axr.legend(loc="upper left")
    else:
        axr.set_axis_off()
    axe.set_ylabel(r"$\max_t |w - w_{\mathrm{exact}}|$ at $x_i$")
    axe.set_title("(c) error against exact, same law and modes")
    if not axe.lines:
        axe.text(0.5, 0.5, "every method is the exact method\n(error 0 by definition)",
                 ha="center", va="center", transform=axe.transAxes)
    for a in (ax, axr, axe):
        a.set_xlabel(r"number of modes $N$")
        integer_ticks(a.xaxis)
        a.grid(True, which="both", alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    handles, labels = _extra_handles(handles, labels, floor_any, flagged_any)
    legend_ax.set_axis_off()
    legend_ax.legend(handles, labels, loc="center", title="law, method (settings)")
    values = scene_values(ds)
    fig.suptitle(_swept_title(ds, values, laws, tex=True))
    rows = [(li, mi, ni, 0) for li in range(len(laws)) for mi in range(len(methods))
            for ni in range(modes.size)]
    return fig, _fig13_caption(ds, values, m_ref, n0, ref, _count_notes(ds, methods, laws, rows))


def _extra_handles(handles, labels, floor, flagged):
    from matplotlib.lines import Line2D

    if floor:
        handles = handles + [Line2D([], [], color="0.45", lw=1.0)]
        labels = labels + ["error floor of the scene\n(exact from a state perturbed by a few ulps)"]
    if flagged:
        handles = handles + [Line2D([], [], ls="", marker="o", ms=9, mfc="none", mec=BLACK)]
        labels = labels + ["missed or extra impacts\n(counts in the caption)"]
    return handles, labels


def _swept_title(ds, values, laws, tex):
    """The base scene without the swept modes and law: R and K both where both laws ran."""
    title = scene_title({p: v for p, v in values.items() if p != "obstacle.law"},
                        omit=("beam.modes",), tex=tex)
    if "penalty" in laws and "obstacle.stiffness" in values:
        title += f", {'$K$' if tex else 'K'} = {values['obstacle.stiffness']:.3g}"
    return title + _t_end(ds, values, tex)


def _t_end(ds, values, tex):
    t_end = ds.attrs.get("t_end", values.get("solver.t_end", float("nan")))
    return (", $t_{\\mathrm{end}}$" if tex else ", t_end") + f" = {t_end:g}"


def _fig13_caption(ds, values, m_ref, n0, ref, notes):
    skipped = ds.attrs.get("skipped", "")
    laws = [str(v) for v in ds["law"].values]
    scene = _swept_title(ds, values, laws, tex=False)
    return (f"Computation time against the number of modes N ({scene}). (a) The "
            f"median wall time of each run divided by t_0 = {ref * 1e3:.3g} ms, the time of the "
            f"impulse law with N = {n0} for the fastest method there ({m_ref}). (b) The cost "
            "ratio of the penalty law to the impulse law for the same method (the paper's "
            "measure: 9x at N = 9 with ode45). (c) The largest difference of w(x_i, t) from the "
            "exact method with the same law and modes"
            + (f"; grey lines: the {FLOOR_LABEL}" if "error_floor" in ds else "") + ". "
            + (f"Missed/extra impacts against exact: {'; '.join(notes)}. " if notes else "")
            + (f"Skipped: {skipped}. " if skipped else "") + DIMENSIONLESS_NOTE + ".")


def work_precision(ds, plt):
    """Work-precision: impact_time_error and energy_error against wall_time_median, log-log,
    one line per method with a marker per ladder rung (exact: a star), for the first law and
    the first mode count; the scene's error floor shaded where the file has it; rungs with
    missed or extra impacts ringed.  Returns (figure, caption)."""
    law = str(ds["law"].values[0])
    n = int(ds["modes"].values[0])
    methods = [str(v) for v in ds["solver"].values]
    wall = _timing_4d(ds, "wall_time_median").sel(law=law, modes=n)
    panels = [("impact_time_error", "(a) impact-time error", "max over the exact impacts of |Δt|"),
              ("energy_error", "(b) final energy error", r"$|E - E_{\mathrm{exact}}| / E$")]
    fig, axes = plt.subplots(1, 2, figsize=(WIDTH, 4.4), layout="constrained")
    floor_any = flagged_any = zero_any = False
    for ax, (name, title, ylabel) in zip(axes, panels):
        err = _timing_4d(ds, name).sel(law=law, modes=n)
        for mi, method in enumerate(methods):
            t, e = wall.sel(solver=method).values, err.sel(solver=method).values
            keep = np.isfinite(t) & np.isfinite(e)
            if not np.any(keep):
                continue
            zero_any |= bool(np.any(keep & (e <= 0)))
            y = np.where(e > 0, e, WP_FLOOR)
            key = str(ds["setting_name"].sel(solver=method).values) if "setting_name" in ds else ""
            colour = PALETTE[mi % len(PALETTE)]
            if method == "exact" and not key:
                ax.loglog(t[keep], y[keep], ls="", marker="*", ms=12, color=colour, mec=BLACK,
                          label="exact (the reference)")
                continue
            ax.loglog(t[keep], y[keep], marker="osD^v<>ph"[mi % 9], ms=4, color=colour,
                      label=method + (f", {key} ladder" if key else f" ({_case_label(ds, method)})"))
            bad = _flagged(ds, 0, mi)
            if bad is not None:
                bad = bad[0] & keep
                if np.any(bad):
                    flagged_any = True
                    ax.plot(t[bad], y[bad], ls="", marker="o", ms=9, mfc="none", mec=BLACK, mew=0.9)
            if key and name == panels[0][0]:
                rungs = ds["setting_value"].sel(solver=method).values[keep]
                for tt, yy, v in zip(t[keep], y[keep], rungs):
                    ax.annotate(f"{v:.0e}", (tt, yy), textcoords="offset points", xytext=(3, 3),
                                fontsize=8, color=colour)
        f = _floor(ds, name, law, [0])
        if f is not None:
            floor_any = True
            ax.axhspan(WP_FLOOR / 10, float(f[0]), color="0.85", zorder=0, lw=0)
            ax.axhline(float(f[0]), color="0.45", lw=1.0, ls="--")
        if zero_any:
            ax.axhline(WP_FLOOR, color="0.6", lw=0.6, ls=":")
        ax.set_xlabel("wall time per run, median (s)")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    handles, labels = _extra_handles(handles, labels, floor_any, flagged_any)
    fig.legend(handles, [lab.replace("\n", " ") for lab in labels], loc="outside lower center", ncols=2)
    values = scene_values(ds)
    fig.suptitle(scene_title({**values, "obstacle.law": law, "beam.modes": n})
                 + _t_end(ds, values, tex=True))
    rows = [(0, mi, 0, si) for mi in range(len(methods)) for si in range(ds.sizes.get("setting", 1))]
    notes = _count_notes(ds, methods, [law], rows)
    scene = scene_title({**values, "obstacle.law": law, "beam.modes": n}, tex=False)
    caption = (f"Work-precision of the methods ({scene}{_t_end(ds, values, tex=False)}): (a) "
               "the largest distance of an exact impact time to the nearest impact of the run, "
               "(b) the relative error of the final energy, against the median wall time of one run; one marker per rung of each method's "
               "settings ladder (labelled with its value), exact as a star"
               + (f"; an error of 0 is drawn at {WP_FLOOR:g}" if zero_any else "")
               + (f"; shaded: below the {FLOOR_LABEL}" if floor_any else "") + ". "
               + (f"Missed/extra impacts against exact: {'; '.join(notes)}. " if notes else "")
               + DIMENSIONLESS_NOTE + ".")
    return fig, caption
