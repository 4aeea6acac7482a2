"""What every figure shares: matplotlib (optional, imported when a figure is drawn, Agg
backend) and the atomic save."""

from __future__ import annotations

import os

from ..io import atomic_write


def pyplot():
    """matplotlib.pyplot on the Agg backend; ``ValueError`` saying how to install it."""
    try:
        import matplotlib
    except ImportError:
        raise ValueError("plotting needs matplotlib: pip install 'vibroimpact[plot]'") from None
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path, dpi: int) -> str:
    """Save ``fig`` to ``path`` (format from its extension, png without one) atomically -- a
    failed draw leaves no partial figure -- and close it."""
    plt = pyplot()
    ext = os.path.splitext(os.fspath(path))[1]
    try:
        return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format=ext[1:] or "png"),
                            suffix=ext)
    finally:
        plt.close(fig)
