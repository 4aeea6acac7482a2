"""The figure of one simulation file (written by ``vibroimpact simulate``): w(x_i, t) where the
run was sampled, the impact velocities and the energy against time, the contacts of a penalty
run, and the impact map (forcing phase against impact velocity) of a forced run."""

from __future__ import annotations

import numpy as np

from ..analysis import impact_map
from ..quantities import DIMENSIONLESS_NOTE
from .figure import BLUE, GREEN, VERMILLION, WIDTH, stop_line
from .labels import scene_title, scene_values

LABELS = {
    "w": r"$w(x_i, t)$",
    "velocity_before": r"$v^-$ before impact",
    "velocity_after": r"$v^+$ after impact",
    "energy": r"$E(t)$ sampled",
    "energy_before": r"$E$ before impact",
    "energy_after": r"$E$ after impact",
    "energy_ends": r"$E$ at the start and the end",
    "contact_duration": "contact duration",
    "impact_map": r"impacts ($\Omega t$ mod $2\pi$, $v^-$)",
}
"""Legend label of each drawn variable (tests find the lines by them)."""
PENALTY_LABELS = {"velocity_before": r"$v^-$ at contact entry",
                  "velocity_after": r"$v^+$ at contact exit",
                  "energy_before": r"$E$ at contact entry", "energy_after": r"$E$ at contact exit"}
FILLED = dict(ls="", marker="o", ms=3.5, mew=0.0)
HOLLOW = dict(ls="", marker="o", ms=5.0, mfc="none", mew=0.8)


def is_simulation(ds) -> bool:
    """A simulation file: no ``kind`` attribute, impacts on an ``impact`` dimension."""
    return ds.attrs.get("kind") is None and "impact" in ds.dims and "impact_time" in ds


def _forced(ds) -> bool:
    return float(ds.attrs.get("forcing_amplitude", 0.0)) != 0.0 and \
        float(ds.attrs.get("forcing_omega", 0.0)) > 0.0


def _legend(ax):
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def _label(ds, name):
    return (PENALTY_LABELS if "contact_duration" in ds else LABELS).get(name, LABELS[name])


def _no_impacts(ax, t_reached):
    ax.text(0.5, 0.5, f"no impacts up to t = {t_reached:g}", transform=ax.transAxes,
            ha="center", va="center")


def _displacement(ax, ds):
    ax.plot(ds["t"].values, ds["w"].values, color=BLUE, lw=1.0, label=LABELS["w"])
    stop_line(ax, ds["w"].values)
    for start, end in zip(ds["stick_start"].values, ds["stick_end"].values):
        ax.axvspan(start, end, color="0.85", lw=0, zorder=0)
    ax.set_ylabel(r"$w(x_i, t)$")
    _legend(ax)


def _velocities(ax, ds, t_reached):
    t = ds["impact_time"].values
    ax.plot(t, ds["velocity_before"].values, color=VERMILLION, label=_label(ds, "velocity_before"),
            **FILLED)
    ax.plot(t, ds["velocity_after"].values, color=BLUE, label=_label(ds, "velocity_after"),
            **HOLLOW)
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_ylabel(r"velocity at $x_i$")
    if t.size == 0:
        _no_impacts(ax, t_reached)
    else:
        _legend(ax)


def _energy(ax, ds):
    if "energy" in ds:
        ax.plot(ds["t"].values, ds["energy"].values, color="0.35", lw=1.0, label=LABELS["energy"])
    t = ds["impact_time"].values
    if t.size:
        ax.plot(t, ds["energy_before"].values, color=VERMILLION, label=_label(ds, "energy_before"),
                **FILLED)
        ax.plot(t, ds["energy_after"].values, color=BLUE, label=_label(ds, "energy_after"), **HOLLOW)
    ends = [ds.attrs.get("energy_initial"), ds.attrs.get("energy_final")]
    if "energy" not in ds and None not in ends:
        ax.plot([0.0, float(ds.attrs.get("t_reached", np.nan))], ends, color="0.35", ls="",
                marker="s", ms=4, label=LABELS["energy_ends"])
    ax.set_ylabel(r"energy $E$")
    if ax.lines:
        _legend(ax)


def _contacts(ax, ds, t_reached):
    t = ds["impact_time"].values
    ax.plot(t, ds["contact_duration"].values, color=GREEN, label=LABELS["contact_duration"], **FILLED)
    ax.set_ylabel("contact duration")
    if t.size == 0:
        _no_impacts(ax, t_reached)
    else:
        _legend(ax)


def _impact_map(ax, ds):
    m = impact_map(ds)
    ax.plot(m["phase"].values, m["velocity"].values, color=VERMILLION, label=LABELS["impact_map"],
            **FILLED)
    ax.set_xlim(0.0, 2.0 * np.pi)
    ax.set_xticks(np.arange(5) * np.pi / 2)
    ax.set_xticklabels(["0", r"$\pi/2$", r"$\pi$", r"$3\pi/2$", r"$2\pi$"])
    ax.set_xlabel(r"forcing phase at impact $\Omega t$ mod $2\pi$")
    ax.set_ylabel(r"impact velocity $v^-$")
    if m.sizes["impact"] == 0:
        _no_impacts(ax, float(ds.attrs.get("t_reached", np.nan)))
    else:
        _legend(ax)


def simulation_figure(ds, plt):
    """The panels the file can fill, against time (shared axis), and the impact map below
    when forced; (figure, caption)."""
    t_reached = float(ds.attrs.get("t_reached", np.nan))
    panels = ([_displacement] if "t" in ds.dims and "w" in ds else []) + [_velocities, _energy]
    if "contact_duration" in ds:
        panels.append(_contacts)
    forced = _forced(ds)
    rows = len(panels) + int(forced)
    fig = plt.figure(figsize=(WIDTH, 1.6 * rows + 0.9), layout="constrained")
    axes = fig.subplots(rows, 1, squeeze=False)[:, 0]
    for i, (ax, draw) in enumerate(zip(axes, panels)):
        if i:
            ax.sharex(axes[0])
        if draw in (_velocities, _contacts):
            draw(ax, ds, t_reached)
        else:
            draw(ax, ds)
        if i < len(panels) - 1:
            ax.tick_params(labelbottom=False)
    axes[len(panels) - 1].set_xlabel(r"time $t$")
    if np.isfinite(t_reached) and t_reached > 0:
        axes[0].set_xlim(0.0, t_reached)
    if forced:
        _impact_map(axes[-1], ds)
    values = scene_values(ds)
    fig.suptitle(scene_title(values) + f", $t \\leq$ {t_reached:g}")
    return fig, _caption(ds, values, panels, forced, t_reached)


def _caption(ds, values, panels, forced, t_reached):
    n = ds.sizes["impact"]
    penalty = "contact_duration" in ds
    events = f"{n} {'contacts' if penalty else 'impacts'}" if n else "no impacts"
    parts = [f"One simulation ({scene_title(values, tex=False)}; method "
             f"{ds.attrs.get('method', '?')}, status {ds.attrs.get('status', '?')}, t ≤ "
             f"{t_reached:g}, {events})."]
    if _displacement in panels:
        parts.append("The displacement at the stop w(x_i, t) at the sampled times (grey bands: "
                     "the beam held on the stop).")
    parts.append("The velocity at x_i just before (v⁻, filled) and after (v⁺, hollow) each "
                 + ("penalty contact (at its entry and exit)" if penalty else "impact")
                 + "; the modal energy just before and after it"
                 + (" and at the samples" if "energy" in ds else ", and at the start and the end")
                 + ".")
    if penalty:
        parts.append("The duration of each contact (penetration > 0).")
    if forced:
        parts.append("The impact map: the forcing phase Ω t mod 2π against the impact velocity "
                     "v⁻ of every impact.")
    return " ".join(parts) + f" {DIMENSIONLESS_NOTE}."
