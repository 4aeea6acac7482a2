"""Figures of the datasets the package writes (matplotlib, Agg; imported only when a figure
is drawn).  Compute modules return datasets; only this package draws.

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
- ``convergence``: :func:`plot_convergence` (energy loss per impact, U and the changes
  against the number of modes).
"""


from __future__ import annotations

import os

from ..io import read_netcdf
from .bifurcation import bifurcation_1d, bifurcation_2d
from .convergence import plot_convergence
from .figure import pyplot, save_figure
from .timing import fig13, work_precision

__all__ = ["plot_dataset", "plot_file", "plot_convergence", "pyplot"]


def plot_dataset(ds, path: str | os.PathLike[str], dpi: int = 130) -> str:
    """Draw the figure for a sweep or convergence dataset into ``path`` (format from its
    extension)."""
    kind = ds.attrs.get("kind")
    if kind == "convergence":
        return plot_convergence(ds, path, dpi=dpi)
    if kind not in ("timing", "bifurcation"):
        raise ValueError(f"kind = {kind!r}: not a vibroimpact sweep dataset "
                         "(expected the attribute kind = 'bifurcation', 'timing' or 'convergence')")
    plt = pyplot()
    title = f"{ds.attrs.get('title', 'vibroimpact sweep')}: {ds.attrs.get('sweep_file', '')}"
    if kind == "timing":
        ladder = ds.sizes.get("setting", 1) > 1
        fig = (work_precision if ladder else fig13)(ds, plt, title)
    else:
        fig = (bifurcation_2d if ds.attrs.get("parameter2") else bifurcation_1d)(ds, plt, title)
    return save_figure(fig, path, dpi)


def plot_file(dataset_path: str | os.PathLike[str], figure_path: str | os.PathLike[str]) -> str:
    """Read a sweep or convergence netCDF file and draw its figure."""
    return plot_dataset(read_netcdf(dataset_path), figure_path)
