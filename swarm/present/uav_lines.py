"""One line per UAV: its colour, width and legend label (:class:`UavPalette`), and the lines.

Up to :data:`LEGEND_MAX_UAVS` UAVs get a legend entry each; beyond that lines are thinner,
coloured along a colour map, and the figure shows a colour bar of the UAV id instead
(:mod:`swarm.present.plots`, module docstring).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

from matplotlib.axes import Axes
from matplotlib.colors import Colormap
from matplotlib.lines import Line2D

from swarm.core.frames import FloatArray

__all__ = ["LEGEND_MAX_UAVS", "UavPalette", "draw_uav_lines"]

LEGEND_MAX_UAVS: Final = 10
"""Up to this many UAVs, one legend entry per UAV; beyond, a colour bar of the UAV id."""


@dataclass(frozen=True)
class UavPalette:
    """Colours and line width of the per-UAV lines of a figure of ``n`` UAVs."""

    n: int

    @property
    def legend(self) -> bool:
        """One legend entry per UAV (else a colour bar)."""
        return self.n <= LEGEND_MAX_UAVS

    @property
    def cmap(self) -> Colormap:
        from matplotlib import colormaps

        return colormaps["tab10" if self.legend else "viridis"]

    @property
    def linewidth(self) -> float:
        return 1.4 if self.n <= LEGEND_MAX_UAVS else (0.9 if self.n <= 32 else 0.6)

    def color(self, i: int) -> tuple[float, float, float, float]:
        """Colour of UAV i+1 (0-based index)."""
        if self.legend:
            rgba: tuple[float, float, float, float] = self.cmap(i % 10)
        else:
            rgba = self.cmap(i / max(self.n - 1, 1))
        return rgba

    def label(self, i: int, leader: str = "leader") -> str:
        return f"UAV {i + 1}" + (f" ({leader})" if i == 0 and leader else "")


def draw_uav_lines(
    ax: Axes,
    t_s: FloatArray,
    values: FloatArray,
    palette: UavPalette,
    *,
    drawstyle: str = "default",
    leader: str = "leader",
) -> list[Line2D]:
    """One line per UAV: ``values`` (K, N) against ``t_s`` (K,). Each line has the gid
    ``uav-<i>`` (1-based) and, when the palette has a legend, the label ``UAV <i>``."""
    lines: list[Line2D] = []
    for i in range(values.shape[1]):
        (line,) = ax.plot(
            t_s,
            values[:, i],
            color=palette.color(i),
            linewidth=palette.linewidth,
            drawstyle=drawstyle,
            label=palette.label(i, leader) if palette.legend else "_nolegend_",
            zorder=2.0 + (0.1 if i == 0 else 0.0),
        )
        line.set_gid(f"uav-{i + 1}")
        lines.append(line)
    return lines
