"""The formation's flight in 3D and from above, with the virtual navigator's reference path
(paper Figs. 11, 17, 22)."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from swarm.core.frames import FloatArray
from swarm.present.fault_drawing import event_style
from swarm.present.fault_marks import FaultMarks
from swarm.present.figure_canvas import Figure, draw_no_data, new_figure
from swarm.present.uav_lines import UavPalette

__all__ = ["plot_trajectory_3d"]


def plot_trajectory_3d(
    positions_m: FloatArray,
    reference_m: FloatArray,
    *,
    t_s: FloatArray | None = None,
    marks: FaultMarks | None = None,
    title: str = "Formation flight trajectory",
) -> Figure:
    """Paper Figs. 11, 17, 22: every UAV's path ``positions_m`` (K, N, 3), m, in 3D (left) and
    seen from above (right), with the reference path ``reference_m`` (K, 3) (the virtual
    navigator, a star at its last position); each UAV's start is a circle, its end a diamond.
    With ``t_s`` (K,) and ``marks``, a cross marks where each event's UAV was at that time."""
    n = positions_m.shape[1] if positions_m.ndim == 3 else 0
    palette = UavPalette(n)
    fig = new_figure(15.5, 7.0)
    grid = fig.add_gridspec(1, 2, width_ratios=(1.3, 1.0), wspace=0.12)
    ax3: Any = fig.add_subplot(grid[0, 0], projection="3d")
    top: Axes = fig.add_subplot(grid[0, 1])
    markersize = 5.0 if palette.legend else 2.5
    if positions_m.shape[0] == 0:
        draw_no_data(top, "no truth messages in this recording")
    for i in range(n if positions_m.shape[0] else 0):
        p = positions_m[:, i, :]
        color = palette.color(i)
        label = palette.label(i) if palette.legend else "_nolegend_"
        (line,) = ax3.plot(p[:, 0], p[:, 1], p[:, 2], color=color, lw=palette.linewidth)
        line.set_gid(f"uav-{i + 1}")
        (line2,) = top.plot(p[:, 0], p[:, 1], color=color, lw=palette.linewidth, label=label)
        line2.set_gid(f"uav-{i + 1}")
        for ax in (ax3, top):
            start = (p[0, 0], p[0, 1], p[0, 2]) if ax is ax3 else (p[0, 0], p[0, 1])
            end = (p[-1, 0], p[-1, 1], p[-1, 2]) if ax is ax3 else (p[-1, 0], p[-1, 1])
            ax.plot(*[[v] for v in start], marker="o", ms=markersize, color=color, mfc="white")
            ax.plot(*[[v] for v in end], marker="D", ms=markersize, color=color)
    if reference_m.shape[0]:
        r = reference_m
        ax3.plot(r[:, 0], r[:, 1], r[:, 2], color="black", linestyle="--", lw=1.0)
        ax3.plot([r[-1, 0]], [r[-1, 1]], [r[-1, 2]], marker="*", ms=12, color="black")
        top.plot(r[:, 0], r[:, 1], color="black", linestyle="--", lw=1.0)
        top.plot([r[-1, 0]], [r[-1, 1]], marker="*", ms=12, color="black")
    event_entries: list[tuple[Artist, str]] = []
    if marks is not None and t_s is not None and t_s.size and positions_m.shape[0]:
        hits = [e for e in marks.events if e.agent is not None and 1 <= e.agent <= n]
        for ev in hits:
            assert ev.agent is not None
            k = int(np.clip(np.searchsorted(t_s, ev.t_s), 0, t_s.size - 1))
            p = positions_m[k, ev.agent - 1]
            ev_color, _ = event_style(ev.kind)
            ax3.plot([p[0]], [p[1]], [p[2]], marker="X", ms=9, color=ev_color, linestyle="none")
            top.plot([p[0]], [p[1]], marker="X", ms=9, color=ev_color, linestyle="none")
        for kind in dict.fromkeys(e.kind for e in hits):
            ev_color, _ = event_style(kind)
            handle = Line2D([], [], marker="X", ms=8, color=ev_color, linestyle="none")
            event_entries.append((handle, f"{kind}: where the UAV was"))
    _frame_3d(ax3, positions_m, reference_m)
    ax3.set_xlabel("x, east (m)")
    ax3.set_ylabel("y, north (m)")
    ax3.set_zlabel("z, up (m)")
    ax3.set_title("3D", fontsize=9)
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x, east (m)")
    top.set_ylabel("y, north (m)")
    top.set_title("seen from above (x-y)", fontsize=9)
    top.grid(True, alpha=0.3)
    extra: list[tuple[Artist, str]] = [
        (
            Line2D([], [], color="black", linestyle="--", marker="*", ms=10),
            "reference path (virtual navigator * at the end)",
        ),
        (Line2D([], [], color="0.3", marker="o", mfc="white", linestyle="none"), "start"),
        (Line2D([], [], color="0.3", marker="D", linestyle="none"), "end"),
        *event_entries,
    ]
    entries: list[tuple[Artist, str]] = []
    if palette.legend:
        entries = [
            (line, str(line.get_label()))
            for line in top.get_lines()
            if (line.get_gid() or "").startswith("uav-")
        ]
    else:
        mappable = ScalarMappable(norm=Normalize(0.5, n + 0.5), cmap=palette.cmap)
        bar = fig.colorbar(mappable, ax=top, location="right", pad=0.01, aspect=40)
        bar.set_label(f"UAV id (1 = leader; {n} UAVs)")
    entries.extend(extra)
    fig.legend(
        [h for h, _ in entries],
        [label for _, label in entries],
        loc="outside right upper",
        fontsize=8,
        frameon=False,
    )
    fig.suptitle(title, fontsize=11)
    return fig


def _frame_3d(ax3: Any, positions_m: FloatArray, reference_m: FloatArray) -> None:
    """Equal x-y scale; z at least a fifth of the horizontal extent, so a flat flight is not
    stretched into noise."""
    pts = [a.reshape(-1, 3) for a in (positions_m, reference_m) if a.size]
    if not pts:
        return
    allp = np.concatenate(pts, axis=0)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    centre = (lo + hi) / 2.0
    half_xy = max(float((hi - lo)[:2].max()) / 2.0, 1.0) * 1.05
    half_z = max(float(hi[2] - lo[2]) / 2.0 * 1.05, half_xy / 5.0)
    ax3.set_xlim(centre[0] - half_xy, centre[0] + half_xy)
    ax3.set_ylim(centre[1] - half_xy, centre[1] + half_xy)
    ax3.set_zlim(centre[2] - half_z, centre[2] + half_z)
    for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
        axis.set_major_locator(MaxNLocator(nbins=5 if axis is not ax3.zaxis else 4))
    ax3.set_box_aspect((1.0, 1.0, max(min(half_z / half_xy, 1.0), 0.25)), zoom=0.92)
