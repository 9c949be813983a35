"""Matplotlib figures without pyplot (no global backend state): a fixed-size Agg canvas."""

from __future__ import annotations

from pathlib import Path

__all__ = ["new_figure", "save_figure"]


def new_figure(width_px: int, height_px: int, dpi: int = 100):
    """A ``matplotlib.figure.Figure`` of exactly ``width_px`` x ``height_px`` pixels when saved
    with :func:`save_figure`."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width_px / dpi, height_px / dpi), dpi=dpi)
    FigureCanvasAgg(figure)
    return figure


def save_figure(figure, path: str | Path) -> Path:
    """Write ``figure`` as PNG at its own size and dpi (no tight bounding box)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=figure.dpi, format="png")
    return path
