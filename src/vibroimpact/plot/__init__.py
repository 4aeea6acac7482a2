"""Figures of the datasets the package writes (matplotlib, Agg; imported only when a figure
is drawn).  Compute modules return datasets; only this package draws.

Every figure is drawn for print at a text width of 7 in (fonts >= 8 pt, colour-blind-safe
colours, legends outside the data), titled with the scene's physical parameters (the swept ones
left out) and saved with its caption beside it: ``<stem>.txt`` and the image's metadata (PNG/SVG
``Description``, PDF ``Subject``).  :func:`figure_of` picks the figure from the dataset:

- ``bifurcation``, one parameter: every stroboscopic sample ``strobe_w`` against the parameter
  (``forcing.omega`` as Ω/ω₁, from the ``omega_ratio`` coordinate where present), the orbit
  period, and the largest impact velocity per period; with continuation ``both`` the ``up``
  (filled) and ``down`` (hollow, second hue) chains are overlaid; runs that stopped early are
  grey with a triangle at the top.  The stop w = 1 is drawn only within the data's range.
- ``bifurcation`` on a 2-D grid: an atlas of orbit types (:func:`.bifurcation.orbit_types`:
  each p/n orbit, non-impacting, chaotic where ``lyapunov_max`` > 0, no period found, run
  stopped early, not run) with each class's share of points, one panel per direction.
- ``timing`` without a settings ladder: the paper's Fig. 13 (see :func:`.timing.fig13`).
- ``timing`` with a ladder: a work-precision diagram (see :func:`.timing.work_precision`).
- ``convergence``: :func:`plot_convergence`.
- ``continuation``: a branch (stable solid, unstable dashed, special points marked) and its
  multipliers, over bifurcation sweeps and other branches passed as ``over``
  (:func:`.continuation.continuation_figure`).
- a simulation (no ``kind``, an ``impact`` dimension): :func:`.simulation.simulation_figure`.
"""


from __future__ import annotations

import os

from ..analysis import current_names
from ..io import read_netcdf
from .bifurcation import bifurcation_1d, bifurcation_2d
from .continuation import continuation_figure
from .convergence import convergence_figure, plot_convergence
from .figure import DPI, caption_path, check_dpi, pyplot, save_figure
from .simulation import is_simulation, simulation_figure
from .timing import fig13, work_precision

__all__ = ["plot_dataset", "plot_file", "figure_of", "plot_convergence", "pyplot", "check_dpi",
           "caption_path", "DPI"]


def figure_of(ds, over=()):
    """(matplotlib Figure, caption) of a sweep, convergence, continuation or simulation
    dataset; ``over``: datasets to draw beneath a continuation branch."""
    ds = current_names(ds)
    kind = ds.attrs.get("kind")
    if kind is None and is_simulation(ds):
        kind = "simulation"
    if over and kind != "continuation":
        raise ValueError(f"--over: only with a continuation dataset (this one is kind = "
                         f"{kind!r})")
    if kind not in ("timing", "bifurcation", "convergence", "simulation", "continuation"):
        found = f"kind = {kind!r}" if kind is not None else "no 'kind' attribute and no impact dimension"
        raise ValueError(f"{found}: not a vibroimpact sweep dataset (expected a sweep, convergence "
                         "or simulation file written by vibroimpact)")
    plt = pyplot()
    if kind == "continuation":
        return continuation_figure(ds, plt, [current_names(o) for o in over])
    if kind == "convergence":
        return convergence_figure(ds, plt)
    if kind == "simulation":
        return simulation_figure(ds, plt)
    if kind == "timing":
        ladder = ds.sizes.get("setting", 1) > 1
        return (work_precision if ladder else fig13)(ds, plt)
    return (bifurcation_2d if ds.attrs.get("parameter2") else bifurcation_1d)(ds, plt)


def plot_dataset(ds, path: str | os.PathLike[str], dpi: int = DPI, over=()) -> str:
    """Draw the figure of a dataset into ``path`` (format from its extension) and its caption
    into ``<stem>.txt``; returns ``path``.  ``over``: for a continuation branch, bifurcation
    sweeps of the same parameter and other branches to draw with it."""
    check_dpi(dpi)
    fig, caption = figure_of(ds, over or ())
    return save_figure(fig, path, dpi, caption)


def plot_file(dataset_path: str | os.PathLike[str], figure_path: str | os.PathLike[str],
              dpi: int = DPI) -> str:
    """Read a sweep, convergence or simulation netCDF file and draw its figure."""
    return plot_dataset(read_netcdf(dataset_path), figure_path, dpi)
