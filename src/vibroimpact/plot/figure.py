"""What every figure shares: matplotlib (optional, imported when a figure is drawn, Agg
backend) with one print style, the colours, the stop line, integer ticks, and the atomic save
that writes the caption beside the image (``<stem>.txt`` and the image's metadata)."""

from __future__ import annotations

import os

import numpy as np

from ..io import atomic_write

WIDTH = 7.0
"""Figure width in inches: one text width of a journal page, so the fonts below are the printed
sizes."""
MIN_FONT = 8.0
"""No text smaller than this many points at the printed size."""
STYLE = {
    "font.size": 9.0, "axes.titlesize": 9.0, "axes.labelsize": 9.0, "figure.titlesize": 10.0,
    "xtick.labelsize": 8.0, "ytick.labelsize": 8.0, "legend.fontsize": 8.0,
    "legend.title_fontsize": 8.0, "lines.linewidth": 1.2, "lines.markersize": 4.0,
    "axes.linewidth": 0.8, "grid.linewidth": 0.5, "grid.alpha": 0.35, "axes.grid": True,
    "legend.frameon": False, "mathtext.fontset": "dejavusans", "savefig.facecolor": "white",
}
"""matplotlib settings of every figure (print sizes at :data:`WIDTH`)."""
DPI = 200
"""Default resolution of a raster figure."""

# Okabe & Ito's colour-blind-safe palette (also distinct in grey).
BLUE, VERMILLION, GREEN, ORANGE = "#0072B2", "#D55E00", "#009E73", "#E69F00"
SKY, PURPLE, YELLOW, BLACK = "#56B4E9", "#CC79A7", "#F0E442", "#000000"
PALETTE = (BLUE, VERMILLION, GREEN, ORANGE, PURPLE, SKY, BLACK, YELLOW)
GREY = "0.55"
"""Points whose run stopped early."""
DIRECTIONS = {
    None: dict(color=BLUE, marker="o", mfc=BLUE, ms=2.4, mew=0.0, zorder=3),
    "up": dict(color=BLUE, marker="o", mfc=BLUE, ms=1.8, mew=0.0, zorder=3),
    "down": dict(color=VERMILLION, marker="o", mfc="none", ms=3.4, mew=0.45, zorder=2),
}
"""Markers of a continuation direction: up small and filled, drawn over down hollow and larger
(and two hues), so a point both reach reads as a dot in a ring."""
METADATA_KEY = {".png": "Description", ".svg": "Description", ".pdf": "Subject"}
"""Where each format keeps the caption in the file's own metadata (none for JPEG)."""


def pyplot():
    """matplotlib.pyplot on the Agg backend with :data:`STYLE`; ``ValueError`` saying how to
    install it."""
    try:
        import matplotlib
    except ImportError:
        raise ValueError("plotting needs matplotlib: pip install 'vibroimpact[plot]'") from None
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    plt.rcParams.update(STYLE)
    plt.rcParams["axes.prop_cycle"] = matplotlib.cycler(color=PALETTE)
    return plt


def check_dpi(dpi) -> int:
    """The resolution, or a one-line ``ValueError``."""
    if not isinstance(dpi, int) or isinstance(dpi, bool) or not 10 <= dpi <= 1000:
        raise ValueError(f"--dpi = {dpi!r}: must be an integer in [10, 1000]")
    return dpi


def caption_path(path) -> str:
    """``fig.png`` -> ``fig.txt``: where the caption of a figure is written."""
    return os.path.splitext(os.fspath(path))[0] + ".txt"


def save_figure(fig, path, dpi: int, caption: str = "") -> str:
    """Save ``fig`` to ``path`` (format from its extension, png without one) atomically -- a
    failed draw leaves no partial figure -- and close it.  A caption goes beside the image:
    into ``<stem>.txt`` and the file's metadata (PNG/SVG ``Description``, PDF ``Subject``)."""
    plt = pyplot()
    ext = os.path.splitext(os.fspath(path))[1].lower()
    key = METADATA_KEY.get(ext or ".png")
    metadata = {key: caption} if caption and key else None
    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format=ext[1:] or "png",
                                                   metadata=metadata), suffix=ext)
    finally:
        plt.close(fig)
    if caption:
        write_caption(path, caption)
    return os.fspath(path)


def write_caption(path, caption: str) -> str:
    """Write the caption of the figure at ``path`` into ``<stem>.txt`` (atomically)."""
    def write(tmp):
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(caption.rstrip() + "\n")
    return atomic_write(caption_path(path), write, suffix=".txt")


def integer_ticks(axis):
    """Ticks at whole numbers only (mode counts, periods)."""
    from matplotlib.ticker import MaxNLocator

    axis.set_major_locator(MaxNLocator(integer=True))


def stop_line(ax, values, horizontal=True, margin=0.15) -> bool:
    """Draw the stop w = 1 if it lies within the data's range (widened by ``margin`` of it);
    otherwise say in a corner on which side it is.  The axis range stays the data's.  Returns
    whether the line was drawn."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return False
    lo, hi = float(v.min()), float(v.max())
    pad = margin * max(hi - lo, 1e-3)
    if lo - pad <= 1.0 <= hi + pad:
        line = ax.axhline if horizontal else ax.axvline
        line(1.0, color="0.3", lw=0.9, ls="--", label="stop $w = 1$")
        return True
    side = ("above" if horizontal else "to the right") if hi < 1.0 else \
        ("below" if horizontal else "to the left")
    ax.text(1.0, 1.01, f"stop at $w = 1$ {side}", transform=ax.transAxes, ha="right",
            va="bottom", fontsize=MIN_FONT, color="0.3")      # above the frame, off the data
    return False
