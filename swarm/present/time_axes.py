"""The frame of a time-series figure: stacked panels sharing the time axis (s), its limits, the
per-UAV components of a telemetry array, and the finish every such figure gets (fault marks on
every panel, the UAV legend or colour bar, the faults' legend, the title).

Used by the figures of :mod:`swarm.present.error_figures`, :mod:`swarm.present.input_figures`
and :mod:`swarm.present.controller_figures`.
"""

from __future__ import annotations

from collections.abc import Sequence

from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize

from swarm.core.frames import FloatArray
from swarm.present.fault_drawing import draw_fault_marks, fault_legend
from swarm.present.fault_marks import FaultMarks
from swarm.present.figure_canvas import Figure, draw_no_data, new_figure
from swarm.present.uav_lines import UavPalette, draw_uav_lines

__all__ = [
    "draw_component_panels",
    "finish_time_figure",
    "new_time_figure",
    "set_time_limits",
    "time_axes",
]


def new_time_figure(rows: int, *, height_per_row: float = 2.3, width: float = 11.5) -> Figure:
    """A figure for ``rows`` stacked panels of ``height_per_row`` inches, ``width`` inches wide."""
    return new_figure(width, height_per_row * rows + 1.3)


def time_axes(fig: Figure, rows: int) -> list[Axes]:
    """``rows`` panels of ``fig``, one above the other, sharing x (time, s), with a grid."""
    grid = fig.subplots(rows, 1, sharex=True, squeeze=False)
    axes = [grid[r][0] for r in range(rows)]
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time t (s)")
    return axes


def set_time_limits(axes: Sequence[Axes], *series: FloatArray) -> None:
    """x limits of the shared time axis: from the earliest first to the latest last time of
    the non-empty ``series`` (s); unchanged if they are all empty or a single instant."""
    times = [s for s in series if s.size]
    if not times:
        return
    t0 = min(float(s[0]) for s in times)
    t1 = max(float(s[-1]) for s in times)
    if t1 > t0:
        axes[0].set_xlim(t0, t1)


def finish_time_figure(
    fig: Figure,
    axes: Sequence[Axes],
    palette: UavPalette,
    marks: FaultMarks | None,
    *,
    extra: Sequence[tuple[Artist, str]] = (),
    title: str = "",
) -> None:
    """Fault marks on every axis, then the legend (or colour bar) to the right of the axes,
    the fault marks' legend, and the title."""
    for ax in axes:
        draw_fault_marks(ax, marks)
    entries: list[tuple[Artist, str]] = []
    if palette.legend:
        for line in axes[0].get_lines():
            gid = line.get_gid()
            if gid is not None and gid.startswith("uav-"):
                entries.append((line, str(line.get_label())))
    else:
        mappable = ScalarMappable(norm=Normalize(0.5, palette.n + 0.5), cmap=palette.cmap)
        bar = fig.colorbar(mappable, ax=list(axes), location="right", pad=0.01, aspect=40)
        bar.set_label(f"UAV id (1 = leader; {palette.n} UAVs, one line each)")
    entries.extend(extra)
    if marks is not None:
        entries.extend(fault_legend(marks))
    if entries:
        fig.legend(
            [h for h, _ in entries],
            [label for _, label in entries],
            loc="outside right upper",
            fontsize=8,
            frameon=False,
        )
    if title:
        fig.suptitle(title, fontsize=11)


def draw_component_panels(
    axes: Sequence[Axes],
    t_s: FloatArray,
    values: FloatArray,
    labels: Sequence[str],
    palette: UavPalette,
) -> None:
    """Component c of the telemetry ``values`` (M, N, C) against ``t_s`` (M,) on ``axes[c]``,
    one line per UAV, labelled ``labels[c]``, with the zero line."""
    for c, (ax, label) in enumerate(zip(axes, labels, strict=True)):
        if t_s.size:
            draw_uav_lines(ax, t_s, values[:, :, c], palette)
        else:
            draw_no_data(ax, "no telemetry")
        ax.set_ylabel(label)
        ax.axhline(0.0, color="0.6", linewidth=0.6, zorder=1)
