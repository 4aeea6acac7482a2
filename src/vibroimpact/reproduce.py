"""Reproduce the figures of the seed paper's Section 3 (``vibroimpact reproduce``).

Vyasarayani, McPhee & Birkett, "Modeling impacts between a continuous system and a rigid
obstacle using coefficient of restitution", J. Appl. Mech. 77(2), 2010: Figs. 4-13.

Every figure is computed from the shipped scene files ``examples/paper/`` (and, for Fig. 13, the
timing sweep ``examples/fig13_timing.toml``); each run writes its netCDF dataset into the output
folder beside the PNG, so every curve of every figure can be checked without the picture.

==========  ================================================================================
``fig4``    displacement w(x_i, t) at the stop: collocation sets CP1-CP3 (Table 2) and the
            impulse law, free vibration (Eq. 29), R = 1; (b) magnified at the first impact
``fig5``    velocity w'(x_i, t), same runs
``fig6``    phase plot w(x_i) against w'(x_i), same runs
``fig7``    total energy over time, same runs (collocation creates energy at R = 1)
``fig8``    velocity distribution w'(x) along the beam just before and just after the first
            impact, each collocation set and the impulse law (rebuilt from modal velocities)
``fig9``    displacement at the stop: impulse law against penalty K = 1e12, (a) free,
            (b) forced (Table 3)
``fig10``   velocity at the stop, same runs
``fig11``   phase plot at the stop, same runs
``fig12``   energy of the free beam for R = 1, 0.8, 0.5 (impulse law) and the penalty law
``fig13``   normalised computation time against the number of modes (timing sweep)
==========  ================================================================================

``reproduce(names, out_dir, quick=False)`` runs the named figures (all when ``names`` is
empty) and returns the paths it wrote.  ``quick=True`` cuts every horizon to
:data:`QUICK_T_END` (and the timing sweep to two mode counts, one repeat) for tests.
Datasets shared by several figures are computed and written once per call.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
from pathlib import Path

import numpy as np
import xarray as xr

from . import examples, modal
from .engine import prepare, run, simulate
from .engine.dataset import file_attributes
from .io import DIMENSIONLESS, atomic_write, cf_variable, write_netcdf
from .plot import figure_of, pyplot
from .plot.figure import WIDTH, caption_path, save_figure
from .scene import load_scene, with_value
from .sweep import load_sweep, run_sweep, write_sweep

__all__ = ["FIGURES", "QUICK_T_END", "reproduce", "check_names", "default_sweeps_dir",
           "impact_velocity_profiles", "compare_runs"]

QUICK_T_END = 3.0
"""Horizon of every scene with ``quick=True`` (5 impacts of the free beam; the paper's Fig. 12
observation, R = 0.5 ending above R = 0.8, already holds from t ~ 3)."""
QUICK_TIMING_T_END = 0.5
QUICK_TIMING_MODES = 2
PNG_COLOURS = 128
"""PNGs are stored with an adaptive palette of this many colours (line plots: no visible
change, a third of the size)."""
PROFILE_POINTS = 401
"""Positions x at which the Fig. 8 velocity distributions are evaluated."""
PROFILE_DELTA = 1e-9
"""Fig. 8: the state is sampled at t_impact (1 -/+ PROFILE_DELTA) (times >= 1; absolute below)."""

PAPER = "Vyasarayani, McPhee & Birkett (J. Appl. Mech. 77, 2010)"
FREE = "free vibration, w(x,0) = -1.01 sin(πx), w'(x,0) = 0 (Eq. 29)"
FORCED = "forced, F = 72 at x_f = 0.5, Ω = ω₁ = π² (Table 3), from rest"
T, W, WDOT, E = r"time $t$", r"$w(x_i, t)$", r"$\dot w(x_i, t)$", r"energy $E$"

# dataset name -> (scene file relative to the sweeps folder, legend label, line style)
SCENES = {
    "free_cp1": ("paper/free_cp1.toml", "collocation CP1 = [0.2, 0.3, 0.7]",
                 dict(color="C0", lw=1.1)),
    "free_cp2": ("paper/free_cp2.toml", "collocation CP2 = [0.15, 0.4, 0.8]",
                 dict(color="C1", lw=1.1)),
    "free_cp3": ("paper/free_cp3.toml", "collocation CP3 = [0.1, 0.35, 0.9]",
                 dict(color="C2", lw=1.1)),
    "free_impulse": ("paper/free_impulse.toml", "impulse law, $R$ = 1",
                     dict(color="black", lw=1.1, ls="--")),
    "free_impulse_r08": ("paper/free_impulse_r08.toml", "impulse law, $R$ = 0.8",
                         dict(color="C3", lw=1.1)),
    "free_impulse_r05": ("paper/free_impulse_r05.toml", "impulse law, $R$ = 0.5",
                         dict(color="C4", lw=1.1)),
    "free_penalty": ("paper/free_penalty.toml", "penalty, $K$ = 1e12",
                     dict(color="C5", lw=2.4, alpha=0.7)),
    "forced_impulse": ("paper/forced_impulse.toml", "impulse law, $R$ = 1",
                       dict(color="black", lw=1.1, ls="--")),
    "forced_penalty": ("paper/forced_penalty.toml", "penalty, $K$ = 1e12",
                       dict(color="C5", lw=2.4, alpha=0.7)),
}
COLLOCATION = ("free_cp1", "free_cp2", "free_cp3")
TIMING_SWEEP = "fig13_timing.toml"


# --------------------------------------------------------------------------- helpers


def default_sweeps_dir() -> Path:
    """The shipped examples' folder (``vibroimpact.examples``), where the paper's scenes live."""
    return examples.folder()


def check_names(names) -> list[str]:
    """Validate figure names; return them in order without repeats (all when empty).

    An unknown name is a one-line ``ValueError`` with a did-you-mean suggestion.
    """
    names = list(names or [])
    out = []
    for name in names:
        if name not in FIGURES:
            close = difflib.get_close_matches(str(name), list(FIGURES), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ValueError(f"unknown figure {name!r}{hint} (known: {', '.join(FIGURES)})")
        if name not in out:
            out.append(name)
    return out or list(FIGURES)




class _Context:
    """One ``reproduce`` call: output folder, options, datasets computed so far, paths written."""

    def __init__(self, out_dir, quick, dpi, sweeps_dir, log):
        self.out = Path(out_dir)
        self.quick = quick
        self.dpi = dpi
        self.sweeps = Path(sweeps_dir) if sweeps_dir is not None else default_sweeps_dir()
        self.log = log or (lambda message: None)
        self.datasets = {}
        self.scenes = {}
        self.written = []

    def _record(self, path):
        path = os.fspath(path)
        if path not in self.written:
            self.written.append(path)
        self.log(f"wrote {path}")
        return path

    def scene(self, name):
        """The validated scene of a dataset name (``quick``: horizon cut to QUICK_T_END)."""
        if name not in self.scenes:
            path = self.sweeps / SCENES[name][0]
            scene = load_scene(path)
            if self.quick and scene.solver.t_end > QUICK_T_END:
                scene = with_value(scene, "solver.t_end", QUICK_T_END)
            self.scenes[name] = scene
        return self.scenes[name]

    def dataset(self, name):
        """Simulate a scene once per call and write ``<name>.nc``."""
        if name in self.datasets:
            return self.datasets[name]
        scene = self.scene(name)
        source = self.sweeps / SCENES[name][0]
        ds = simulate(scene)
        if ds.attrs["status"] != "ok":
            raise ValueError(f"{source}: the run stopped early at t = {ds.attrs['t_reached']:.6g} "
                             f"(status {ds.attrs['status']}: {ds.attrs['status_message']})")
        ds.attrs["reproduce_source"] = os.path.relpath(source, self.sweeps.parent)
        ds.attrs["reproduce_quick"] = int(self.quick)
        self._record(write_netcdf(ds, self.out / f"{name}.nc"))
        self.datasets[name] = ds
        return ds

    def write(self, ds, filename):
        return self._record(write_netcdf(ds, self.out / filename))

    def save(self, fig, name, caption):
        """Save ``<name>.png`` atomically with its caption beside it, not in it: ``<name>.txt``
        and the PNG's ``Description``."""
        if self.quick:
            caption += f" QUICK RUN: horizons cut to t = {QUICK_T_END:g}."
        path = save_figure(fig, self.out / f"{name}.png", self.dpi, caption)
        self._record(_compact_png(path))
        self._record(caption_path(path))
        return path


def _compact_png(path, colours=PNG_COLOURS):
    """Re-store a PNG with an adaptive palette (atomically), keeping its text (the caption);
    no-op without Pillow."""
    try:
        from PIL import Image
        from PIL.PngImagePlugin import PngInfo
    except ImportError:  # pragma: no cover - matplotlib depends on Pillow
        return path
    info = PngInfo()
    with Image.open(path) as im:
        for key, value in im.text.items():
            info.add_text(key, value)
        image = im.convert("RGB").quantize(colors=colours, method=Image.Quantize.MEDIANCUT,
                                           dither=Image.Dither.NONE)
    return atomic_write(path, lambda tmp: image.save(tmp, format="PNG", optimize=True, pnginfo=info),
                        suffix=".png")


def _horizon(ctx, name):
    return ctx.scene(name).solver.t_end


def _plot_runs(ax, ctx, names, x, y, labels=None):
    """Plot variable y against x (a variable name or 't') of each dataset."""
    for name in names:
        ds = ctx.dataset(name)
        xs = ds[x].values
        ax.plot(xs, ds[y].values, label=(labels or {}).get(name, SCENES[name][1]),
                **SCENES[name][2])


def _stop_line(ax, horizontal=True):
    if horizontal:
        ax.axhline(1.0, color="0.4", lw=0.9, ls=":", label="stop $w = 1$")
    else:
        ax.axvline(1.0, color="0.4", lw=0.9, ls=":", label="stop $w = 1$")


def _labels(ax, x, y):
    ax.set_xlabel(x)
    ax.set_ylabel(y)


def _legend(fig, ax, ncols=2):
    """One legend for the figure, below the axes (outside the data)."""
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=ncols)


def _free_note(ctx):
    t = _horizon(ctx, "free_impulse")
    return (f"Horizon t = {t:g} and samples every {ctx.scene('free_impulse').output.sample_dt:g} "
            "are our choice (the paper gives no time axis in its text); exact closed-form "
            "solution between impacts (solver.method = exact).")


def _collocation_caption(ctx, what):
    grow = []
    for name in COLLOCATION:
        ds = ctx.dataset(name)
        grow.append(f"{name[-3:].upper()} {ds.attrs['energy_initial']:.4g} → "
                    f"{ds.attrs['energy_final']:.4g}")
    return (f"{what} {PAPER}, Section 3: 4 modes, stop at x_i = 0.5, R = 1, {FREE}. "
            f"Energy initial → final: {', '.join(grow)}; impulse law conserves it "
            f"(relative drift {_drift(ctx.dataset('free_impulse')):.1e}). " + _free_note(ctx))


def _drift(ds):
    e = ds["energy"].values
    e0 = ds.attrs["energy_initial"]
    return float(np.nanmax(np.abs(e - e0)) / e0)


# --------------------------------------------------------------------------- Figs. 4-8


def _collocation_runs(ctx):
    return [*COLLOCATION, "free_impulse"]


def _fig4(ctx):
    plt = pyplot()
    names = _collocation_runs(ctx)
    fig, (ax, axz) = plt.subplots(1, 2, figsize=(WIDTH, 3.6), layout="constrained",
                                  gridspec_kw={"width_ratios": [1.6, 1]})
    _plot_runs(ax, ctx, names, "t", "w")
    _stop_line(ax)
    _labels(ax, T, W)
    ax.set_title("(a) displacement at the stop")
    _legend(fig, ax, ncols=3)
    t1 = float(ctx.dataset("free_impulse").impact_time.values[0])
    lo, hi = t1 - 0.04, t1 + 0.08
    _plot_runs(axz, ctx, names, "t", "w")
    _stop_line(axz)
    ys = [ctx.dataset(n).w.sel(t=slice(lo, hi)).values for n in names]
    ymin = min(float(np.min(y)) for y in ys)
    axz.set_xlim(lo, hi)
    axz.set_ylim(ymin - 0.05 * (1.0 - ymin), 1.0 + 0.08 * (1.0 - ymin))
    axz.axvline(t1, color="0.6", lw=0.6)
    _labels(axz, T, W)
    axz.set_title(f"(b) at the first impact, t = {t1:.4f}")
    fig.suptitle("Fig. 4: collocation CP1-CP3 against the impulse law, free, $R$ = 1, $N$ = 4")
    return ctx.save(fig, "fig4", _collocation_caption(ctx, "Fig. 4 of"))


def _fig5(ctx):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(WIDTH, 3.4), layout="constrained")
    _plot_runs(ax, ctx, _collocation_runs(ctx), "t", "w_dot")
    _labels(ax, T, WDOT)
    _legend(fig, ax)
    fig.suptitle("Fig. 5: velocity at the stop, collocation CP1-CP3 against the impulse law")
    return ctx.save(fig, "fig5", _collocation_caption(ctx, "Fig. 5 of"))


def _fig6(ctx):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(WIDTH, 5.0), layout="constrained")
    for name in _collocation_runs(ctx):
        ds = ctx.dataset(name)
        style = dict(SCENES[name][2])
        style["lw"] = 0.7
        ax.plot(ds.w.values, ds.w_dot.values, label=SCENES[name][1], **style)
    _stop_line(ax, horizontal=False)
    _labels(ax, W, WDOT)
    _legend(fig, ax, ncols=3)
    fig.suptitle("Fig. 6: phase plot at the stop, collocation CP1-CP3 against the impulse law")
    return ctx.save(fig, "fig6", _collocation_caption(ctx, "Fig. 6 of"))


def _fig7(ctx):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(WIDTH, 3.4), layout="constrained")
    _plot_runs(ax, ctx, _collocation_runs(ctx), "t", "energy")
    _labels(ax, T, E)
    _legend(fig, ax)
    fig.suptitle("Fig. 7: energy, collocation CP1-CP3 against the impulse law ($R$ = 1: "
                 "$E$ should stay constant)")
    parts = []
    for name in COLLOCATION:
        ds = ctx.dataset(name)
        gain = ds.energy_after.values - ds.energy_before.values
        parts.append(f"{name[-3:].upper()}: {int(np.sum(gain > 0))} of {gain.size} impacts "
                     f"add energy (largest +{np.max(gain):.3g})")
    caption = (f"Fig. 7 of {PAPER}: energy E = ½ Σ (η̇_j² + ω_j² η_j²). " + "; ".join(parts)
               + ". " + _collocation_caption(ctx, "Same runs as Fig. 4 of"))
    return ctx.save(fig, "fig7", caption)


def impact_velocity_profiles(scene, impact_time, x, delta=PROFILE_DELTA):
    """Modal velocities and w'(x) just before and just after the impact at ``impact_time``.

    Runs the engine with two samples at ``impact_time * (1 -/+ delta)`` (absolute ``delta``
    below t = 1): the flight in between changes the velocities by ~ delta * omega_N^2 |eta|,
    far below what the figure shows.  Returns (eta_before, eta_dot_before, eta_after,
    eta_dot_after, w_dot_before(x), w_dot_after(x)), modal arrays over all scene modes.
    """
    model = prepare(scene)
    dt = delta * max(1.0, abs(impact_time))
    times = np.array([impact_time - dt, impact_time + dt])
    res = run(model, scene, impact_time + 2.0 * dt, sample_times=times, energy_audit=False)
    if res.samples.shape[0] != 2 or res.impacts_total < 1:
        raise ValueError(f"no impact found near t = {impact_time!r}")
    na = model.active.size
    full = np.zeros((2, 2, model.n_modes))
    full[:, 0, model.active] = res.samples[:, :na]
    full[:, 1, model.active] = res.samples[:, na:]
    shapes = modal.mode_shapes(np.asarray(x, dtype=np.float64), model.n_modes)
    return full[0, 0], full[0, 1], full[1, 0], full[1, 1], shapes @ full[0, 1], shapes @ full[1, 1]


def _fig8(ctx):
    names = _collocation_runs(ctx)
    x = np.linspace(0.0, 1.0, PROFILE_POINTS)
    cases = []
    rows = {k: [] for k in ("t", "db", "da", "vb", "va", "eb", "ea", "vib", "via")}
    for name in names:
        ds = ctx.dataset(name)
        scene = ctx.scene(name)
        t1 = float(ds.impact_time.values[0])
        eb, db, ea, da, vb, va = impact_velocity_profiles(scene, t1, x)
        omega = modal.frequencies(scene.beam.modes)
        phi_i = modal.mode_shapes(scene.obstacle.x, scene.beam.modes)
        cases.append("impulse" if scene.obstacle.law == "impulse" else name[-3:].upper())
        for key, value in (("t", t1), ("db", db), ("da", da), ("vb", vb), ("va", va),
                           ("eb", modal.energy(eb, db, omega)), ("ea", modal.energy(ea, da, omega)),
                           ("vib", phi_i @ db), ("via", phi_i @ da)):
            rows[key].append(value)

    arrays = {key: np.asarray(values) for key, values in rows.items()}

    def var(dims, key, long_name):
        return cf_variable(dims, arrays[key], long_name)

    n = ctx.scene(names[0]).beam.modes
    out = xr.Dataset(
        {
            "impact_time": var(("case",), "t", "time of the first impact"),
            "velocity_before": var(("case", "x"), "vb", "w'(x) just before the first impact"),
            "velocity_after": var(("case", "x"), "va", "w'(x) just after the first impact"),
            "eta_dot_before": var(("case", "mode"), "db", "modal velocity just before the first impact"),
            "eta_dot_after": var(("case", "mode"), "da", "modal velocity just after the first impact"),
            "energy_before": var(("case",), "eb", "total energy just before the first impact"),
            "energy_after": var(("case",), "ea", "total energy just after the first impact"),
            "stop_velocity_before": var(("case",), "vib", "w'(x_i) just before the first impact"),
            "stop_velocity_after": var(("case",), "via", "w'(x_i) just after the first impact"),
        },
        coords={"case": ("case", np.array(cases, dtype=object), {"long_name": "impact law / collocation set"}),
                "x": ("x", x, {"long_name": "position along the beam", "units": DIMENSIONLESS}),
                "mode": ("mode", np.arange(1, n + 1), {"long_name": "mode number j",
                                                       "units": DIMENSIONLESS})},
        attrs={**file_attributes("Fig. 8: pre- and post-impact velocity distributions (first "
                                 "impact)", "vibroimpact reproduce fig8"),
               "source": PAPER, "scenes": ", ".join(SCENES[n_][0] for n_ in names),
               "method": (f"engine sampled at t_impact (1 -/+ {PROFILE_DELTA:g}); "
                          "w'(x) = sum_j phi_j(x) eta_dot_j"),
               "reproduce_quick": int(ctx.quick)},
    )
    ctx.write(out, "fig8_velocity_profiles.nc")

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(WIDTH, 4.0), layout="constrained")
    ax.plot(x, rows["vb"][0], color="0.55", lw=3.0, alpha=0.8,
            label=f"before impact (all cases), $\\dot w(x_i)$ = {rows['vib'][0]:.4g}")
    for name, case, va in zip(names, cases, rows["va"]):
        style = dict(SCENES[name][2])
        ax.plot(x, va, label=f"after: {SCENES[name][1]}", **style)
        points = ctx.scene(name).obstacle.points
        if points:
            p = np.asarray(points)
            ax.plot(p, modal.mode_shapes(p, n) @ rows["db"][0], ls="", marker="o", ms=5,
                    mfc="none", color=style["color"])
    ax.axvline(ctx.scene(names[0]).obstacle.x, color="0.4", lw=0.8, ls=":",
               label=f"stop $x_i$ = {ctx.scene(names[0]).obstacle.x:g}")
    _labels(ax, r"position $x$", r"$\dot w(x)$")
    _legend(fig, ax)
    fig.suptitle("Fig. 8: velocity along the beam just before and after the first impact "
                 f"($t$ = {rows['t'][0]:.4f})")
    gains = ", ".join(f"{c} {eb:.4g} → {ea:.4g}" for c, eb, ea in
                      zip(cases, rows["eb"], rows["ea"]))
    caption = (f"Fig. 8 of {PAPER}: w'(x) = Σ φ_j(x) η̇_j rebuilt from the modal velocities, "
               f"sampled by the engine at t_impact(1 ∓ {PROFILE_DELTA:g}); circles: collocation "
               "points, where the post-impact velocity equals the pre-impact one (Eq. 14). "
               f"Energy before → after this impact: {gains}. {FREE}.")
    return ctx.save(fig, "fig8", caption)


# --------------------------------------------------------------------------- Figs. 9-11


def compare_runs(ref, other):
    """Agreement of two runs (impulse vs penalty): impact times and velocities, histories.

    Impacts are paired in order (penalty: contact start and entry/exit velocities).  Returns
    a dict: ``impacts_ref``, ``impacts_other``, ``paired``; ``time_abs`` (max |dt|),
    ``time_rel`` (max |dt| / t), ``velocity_before_rel`` and ``velocity_after_rel`` (max |dv|
    over the max |v| of the reference), ``w_rel`` and ``w_dot_rel`` (max sampled difference
    at x_i over the reference's max |w|, |w'|).
    """
    n = min(ref.sizes["impact"], other.sizes["impact"])
    out = dict(impacts_ref=int(ref.sizes["impact"]), impacts_other=int(other.sizes["impact"]),
               paired=int(n))
    t_a, t_b = ref.impact_time.values[:n], other.impact_time.values[:n]
    out["time_abs"] = float(np.max(np.abs(t_a - t_b))) if n else math.nan
    out["time_rel"] = float(np.max(np.abs(t_a - t_b) / np.abs(t_a))) if n else math.nan
    for key in ("velocity_before", "velocity_after"):
        a, b = ref[key].values[:n], other[key].values[:n]
        out[f"{key}_rel"] = float(np.max(np.abs(a - b)) / np.max(np.abs(a))) if n else math.nan
    if n:
        v = ref.velocity_after.values[0]
        out["first_velocity_after_rel"] = float(abs(v - other.velocity_after.values[0]) / abs(v))
    if "contact_duration" in other:
        out["contact_duration_sum"] = float(np.sum(other.contact_duration.values[:n]))
    if "w" in ref and "w" in other:
        k = min(ref.sizes["t"], other.sizes["t"])
        for key in ("w", "w_dot"):
            a, b = ref[key].values[:k], other[key].values[:k]
            out[f"{key}_rel"] = float(np.nanmax(np.abs(a - b)) / np.nanmax(np.abs(a)))
    return out


def _agreement_text(ctx):
    parts = []
    for case in ("free", "forced"):
        c = compare_runs(ctx.dataset(f"{case}_impulse"), ctx.dataset(f"{case}_penalty"))
        parts.append(
            f"{case}: {c['impacts_ref']} impacts / {c['impacts_other']} contacts, impact time vs "
            f"contact start max |Δt| = {c['time_abs']:.1e}, velocity before/after rel. diff. "
            f"{c['velocity_before_rel']:.1e}/{c['velocity_after_rel']:.1e}, w(x_i,t) rel. diff. "
            f"{c['w_rel']:.1e}, total contact time {c.get('contact_duration_sum', math.nan):.1e}")
    return ("Measured agreement, " + "; ".join(parts) + ". Each penalty contact lasts "
            "π/√(K U) = 1.6e-6 (U = Σ φ_j(x_i)² = 4) where the impulse law is instantaneous; "
            "the small time shifts this leaves add up over the contacts (max |Δt| is of the order "
            "of the total contact time) and make the velocity and displacement differences.")


def _laws_figure(ctx, number, what, x, y, xlabel, ylabel):
    plt = pyplot()
    phase = x != "t"
    fig, axes = plt.subplots(1, 2, figsize=(WIDTH, 3.4 if not phase else 3.9), layout="constrained")
    for ax, case, title in zip(axes, ("free", "forced"),
                               ("(a) free vibration", "(b) forced vibration")):
        for name in (f"{case}_impulse", f"{case}_penalty"):
            ds = ctx.dataset(name)
            style = dict(SCENES[name][2])
            if phase:
                style["lw"] = style["lw"] * 0.6
            ax.plot(ds[x].values, ds[y].values, label=SCENES[name][1], **style)
        if y == "w":
            _stop_line(ax)
        elif phase:
            _stop_line(ax, horizontal=False)
        _labels(ax, xlabel, ylabel)
        ax.set_title(f"{title}, $t \\leq$ {_horizon(ctx, case + '_impulse'):g}")
    _legend(fig, axes[0], ncols=3)
    fig.suptitle(f"Fig. {number}: {what} at the stop, impulse law ($R$ = 1) against penalty "
                 "($K$ = 1e12)")
    caption = (f"Fig. {number} of {PAPER}: (a) {FREE}; (b) {FORCED} (the forced initial state "
               f"is our choice: the paper does not state it). Horizons t = "
               f"{_horizon(ctx, 'free_impulse'):g} (free) and {_horizon(ctx, 'forced_impulse'):g} "
               "(forced) are our choice. Penalty contact (Eq. 27-28) and flight both solved in "
               "closed form. " + _agreement_text(ctx))
    return ctx.save(fig, f"fig{number}", caption)


def _fig9(ctx):
    return _laws_figure(ctx, 9, "displacement", "t", "w", T, W)


def _fig10(ctx):
    return _laws_figure(ctx, 10, "velocity", "t", "w_dot", T, WDOT)


def _fig11(ctx):
    return _laws_figure(ctx, 11, "phase plot", "w", "w_dot", W, WDOT)


# --------------------------------------------------------------------------- Figs. 12-13


def _fig12(ctx):
    plt = pyplot()
    names = ["free_impulse", "free_impulse_r08", "free_impulse_r05"]
    fig, ax = plt.subplots(figsize=(WIDTH, 3.6), layout="constrained")
    finals = {}
    for name in names:
        ds = ctx.dataset(name)
        finals[name] = ds.attrs["energy_final"]
        ax.plot(ds.t.values, ds.energy.values,
                label=f"{SCENES[name][1]}: final $E$ = {finals[name]:.5g}", **SCENES[name][2])
    ds = ctx.dataset("free_penalty")
    ax.plot(ds.t.values, ds.energy.values,
            label=f"{SCENES['free_penalty'][1]}: final $E$ = {ds.attrs['energy_final']:.5g}",
            **SCENES["free_penalty"][2])
    penalty_note = f" Penalty (K = 1e12) relative energy drift at the samples {_drift(ds):.1e}."
    _labels(ax, T, E)
    _legend(fig, ax)
    fig.suptitle("Fig. 12: energy of the free beam, impulse law ($R$ = 1, 0.8, 0.5) and penalty")
    r08, r05 = finals["free_impulse_r08"], finals["free_impulse_r05"]
    impacts = {n: ctx.dataset(n).sizes["impact"] for n in ("free_impulse_r08", "free_impulse_r05")}
    observation = ("as the paper observes, the R = 0.5 beam ends with more energy than the "
                   "R = 0.8 beam" if r05 > r08 else
                   "unlike the paper's observation, the R = 0.5 beam ends with less energy than "
                   "the R = 0.8 beam at this horizon")
    caption = (f"Fig. 12 of {PAPER}: {FREE}. R = 1 conserves energy (relative drift "
               f"{_drift(ctx.dataset('free_impulse')):.1e}); at t = {_horizon(ctx, 'free_impulse'):g} "
               f"{observation} ({r05:.6g} vs {r08:.6g}; {impacts['free_impulse_r05']} vs "
               f"{impacts['free_impulse_r08']} impacts: R = 0.5 loses more at the first impact, "
               "then its impacts become weak)." + penalty_note + " " + _free_note(ctx))
    return ctx.save(fig, "fig12", caption)


def _timing_spec(ctx):
    spec = load_sweep(ctx.sweeps / TIMING_SWEEP)
    if ctx.quick:
        law, method, modes = spec.axes
        modes = dataclasses.replace(modes, values=tuple(modes.values[:QUICK_TIMING_MODES]))
        base = spec.base
        if base.solver.t_end > QUICK_TIMING_T_END:
            base = with_value(base, "solver.t_end", QUICK_TIMING_T_END)
        spec = dataclasses.replace(spec, base=base, axes=(law, method, modes), repeats=1,
                                   error_samples=min(spec.error_samples, 100))
    return spec


def _fig13(ctx):
    spec = _timing_spec(ctx)
    ctx.log(f"timing sweep {ctx.sweeps / TIMING_SWEEP}: laws {', '.join(spec.axes[0].values)}, "
            f"methods {', '.join(spec.axes[1].values)}, modes {list(spec.axes[2].values)}, "
            f"{spec.repeats} repeats")
    ds = run_sweep(spec, jobs=1)
    ds.attrs["title"] = (f"Fig. 13 of {PAPER}: computation time, forced case of Table 3 "
                         "from rest" + (" (QUICK RUN)" if ctx.quick else ""))
    ds.attrs["reproduce_quick"] = int(ctx.quick)
    path = ctx.out / "fig13_timing.nc"
    write_sweep(ds, path)
    ctx._record(path)
    fig, caption = figure_of(ds)
    return ctx.save(fig, "fig13", f"Fig. 13 of {PAPER}, forced case of Table 3 from rest: "
                    + caption[0].lower() + caption[1:])


FIGURES = {
    "fig4": ("displacement at x_i: collocation CP1-CP3 vs impulse law, free, R = 1 "
             "(with the first impact magnified)", _fig4),
    "fig5": ("velocity at x_i: collocation CP1-CP3 vs impulse law", _fig5),
    "fig6": ("phase plot at x_i: collocation CP1-CP3 vs impulse law", _fig6),
    "fig7": ("energy over time: collocation CP1-CP3 (energy grows) vs impulse law", _fig7),
    "fig8": ("velocity distribution along the beam before/after the first impact", _fig8),
    "fig9": ("displacement at x_i: impulse law vs penalty K = 1e12, free and forced", _fig9),
    "fig10": ("velocity at x_i: impulse law vs penalty K = 1e12, free and forced", _fig10),
    "fig11": ("phase plot at x_i: impulse law vs penalty K = 1e12, free and forced", _fig11),
    "fig12": ("energy over time for R = 1, 0.8, 0.5 (impulse) and penalty, free", _fig12),
    "fig13": ("normalised computation time against modes (timing sweep)", _fig13),
}
"""Figure name -> (description, function(context) -> path of the PNG)."""


def reproduce(names, out_dir, quick=False, *, dpi=110, sweeps_dir=None, log=None) -> list[str]:
    """Regenerate the named figures (all if ``names`` is empty) into ``out_dir``.

    Writes each figure's netCDF dataset(s) and ``figN.png``; returns the written paths
    (datasets shared by several figures are computed and listed once).  ``quick``: short
    horizons (tests).  ``sweeps_dir``: the folder holding ``paper/*.toml`` and
    ``fig13_timing.toml`` (default: the shipped ``vibroimpact/examples``).  ``log``: called with a
    line of progress text.  Unknown names raise ``ValueError`` before any work.
    """
    names = check_names(names)
    sweeps = Path(sweeps_dir) if sweeps_dir is not None else default_sweeps_dir()
    if not (sweeps / "paper").is_dir():
        raise ValueError(f"{sweeps / 'paper'}: folder of the paper's scene files not found "
                         "(pass a folder holding paper/*.toml as sweeps_dir / --sweeps)")
    if not isinstance(dpi, int) or isinstance(dpi, bool) or not 10 <= dpi <= 1000:
        raise ValueError(f"--dpi = {dpi!r}: must be an integer in [10, 1000]")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"-o {out_dir}: is a file, expected a folder")
    if not out.parent.is_dir():
        raise ValueError(f"-o {out_dir}: parent folder {str(out.parent)!r} does not exist")
    out.mkdir(exist_ok=True)
    if not os.access(out, os.W_OK):
        raise ValueError(f"-o {out_dir}: folder is not writable")
    ctx = _Context(out, bool(quick), dpi, sweeps, log)
    for name in names:
        ctx.log(f"{name}: {FIGURES[name][0]}")
        FIGURES[name][1](ctx)
    return list(ctx.written)
