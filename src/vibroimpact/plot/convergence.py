"""The modal-convergence figure: energy loss per impact and U against N, and the changes
from each N to the next against the tolerance."""

from __future__ import annotations

import numpy as np

from ..quantities import DIMENSIONLESS_NOTE
from .figure import BLUE, DPI, GREEN, ORANGE, VERMILLION, WIDTH, integer_ticks, pyplot, save_figure


def _title(ds) -> str:
    a = ds.attrs
    parts = [f"law {a.get('obstacle_law')}", f"x_i = {a.get('obstacle_x'):g}"]
    if a.get("obstacle_law") in ("impulse", "collocation"):
        parts.append(f"R = {a.get('obstacle_restitution'):g}")
    elif a.get("obstacle_law") == "penalty":
        parts.append(f"K = {a.get('obstacle_stiffness'):g}")
    if a.get("forced"):
        parts.append(f"F = {a.get('forcing_amplitude'):g} at x_f = {a.get('forcing_x'):g}, "
                     f"Ω = {a.get('forcing_omega'):.6g}")
    else:
        parts.append("unforced")
    if a.get("beam_damping"):
        parts.append(f"ζ = {a.get('beam_damping'):g}")
    parts.append(f"t_end = {a.get('t_end'):g}")
    verdict = (f"suggested N = {a['suggested_modes']}" if a.get("converged")
               else "not converged in range")
    return "Modal convergence: " + ", ".join(parts) + f"\n{verdict} (tol {a.get('tol'):g})"


def plot_convergence(ds, path, dpi: int = DPI) -> str:
    """Draw :func:`convergence_figure` into ``path``, its caption into ``<stem>.txt``."""
    fig, caption = convergence_figure(ds, pyplot())
    return save_figure(fig, path, dpi, caption)


def convergence_figure(ds, plt):
    """Energy loss per impact (first impact, mean over the compared ones) and U against N, and
    the changes to the next N against the tolerance; (figure, caption)."""
    n = ds["modes"].values
    fig, (ax, axc) = plt.subplots(2, 1, figsize=(WIDTH, 6.4), sharex=True, layout="constrained",
                                  gridspec_kw={"height_ratios": [3, 2]})
    if ds.sizes["impact"]:
        ax.plot(n, ds["energy_loss"].values[:, 0], "o-", color=VERMILLION,
                label="energy loss, first impact")
        ax.plot(n, ds["energy_loss_mean"].values, "s--", color=ORANGE,
                label=f"mean energy loss over the first {ds.sizes['impact']} impacts")
    ax.set_ylabel(r"energy loss per impact $\Delta E$")
    ax.grid(True, alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(n, ds["unit_velocity"].values, "^:", color=BLUE, label=r"$U = \sum_j \phi_j(x_i)^2$")
    ax2.set_ylabel(r"$U = \sum_j \phi_j(x_i)^2$", color=BLUE)
    ax2.grid(False)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="best")
    for name, style, label in (("change_impact_time", "o-", "impact time (abs.)"),
                               ("change_velocity", "s-", "impact velocity (rel.)"),
                               ("change_energy_loss", "^-", "energy loss (rel.)"),
                               ("change_strobe", "d-", "strobe state (rel.)")):
        y = np.asarray(ds[name].values, dtype=float)
        y = np.where(y > 0, y, np.nan)
        if np.any(np.isfinite(y)):
            axc.semilogy(n, y, style, label=label, ms=4)
    axc.axhline(ds.attrs["tol"], color="k", lw=0.8, ls="--", label=f"tol {ds.attrs['tol']:g}")
    if ds.attrs.get("converged"):
        axc.axvline(ds.attrs["suggested_modes"], color=GREEN, lw=1.0, label="suggested N")
    axc.set_xlabel(r"number of modes $N$")
    integer_ticks(axc.xaxis)
    axc.set_ylabel("change to the next N")
    axc.grid(True, which="both", alpha=0.3)
    axc.legend(loc="best")
    fig.suptitle(_title(ds))
    caption = (f"Modal convergence: {_title(ds).replace(chr(10), '; ')}. Top: energy lost at "
               "the first impact and on average over the compared impacts, and U (the inverse "
               "effective mass at the stop), against the number of modes N. Bottom: how much "
               "impact times, velocities, energy losses and the stroboscopic state change from "
               f"each N to the next, against the tolerance. {DIMENSIONLESS_NOTE}.")
    return fig, caption
