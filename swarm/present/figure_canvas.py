"""The one place the presentation layer makes a matplotlib figure and writes it as PNG.

Every figure of swarm/present/ (the recording's figure set, :mod:`swarm.present.plots`; the
comparison overlay, :mod:`swarm.present.analysis_view`; a sweep's plots,
:mod:`swarm.present.sweep_plots`) is a :class:`matplotlib.figure.Figure` on an Agg canvas made
by :func:`new_figure`: no pyplot, no global state, no display (docs/architecture.md, section
"Layers"). :data:`Figure` is re-exported for the other modules' annotations.
"""

from __future__ import annotations

from pathlib import Path
from typing import Final

from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["DPI", "Figure", "draw_no_data", "new_figure", "save_figure"]

DPI: Final = 110
"""Resolution of the PNG files written by :func:`save_figure` unless told, dots per inch."""


def new_figure(width_in: float, height_in: float) -> Figure:
    """A figure of ``width_in`` x ``height_in`` inches, constrained layout, on an Agg canvas."""
    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: Path, *, dpi: int = DPI) -> Path:
    """Write ``fig`` as PNG to ``path`` (parent directories created); returns ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, format="png")
    return path


def draw_no_data(ax: Axes, text: str, *, y: float = 0.5) -> None:
    """Say on ``ax`` that there is nothing to draw: grey ``text`` centred at height ``y``
    (axes fraction)."""
    ax.text(
        0.5,
        y,
        text,
        transform=ax.transAxes,
        ha="center",
        va="center",
        color="0.4",
        fontsize=10,
    )
