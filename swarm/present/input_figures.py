"""The applied control input against time, with its bounds (paper Figs. 9, 15, 21)."""

from __future__ import annotations

import numpy as np
from matplotlib.lines import Line2D

from swarm.core.frames import FloatArray
from swarm.present.fault_marks import FaultMarks
from swarm.present.figure_canvas import Figure, draw_no_data
from swarm.present.time_axes import (
    finish_time_figure,
    new_time_figure,
    set_time_limits,
    time_axes,
)
from swarm.present.uav_lines import UavPalette, draw_uav_lines

__all__ = ["plot_control_input"]


def plot_control_input(
    period_start_s: FloatArray,
    inputs_mps2: FloatArray,
    a_max_mps2: FloatArray,
    *,
    ts_s: float,
    marks: FaultMarks | None = None,
    title: str = "Control input",
) -> Figure:
    """Paper Figs. 9, 15, 21: the input applied over each period, ``inputs_mps2`` (K, N, 3)
    [a_x, a_y, a_z] in the velocity frame, m/s^2, held from ``period_start_s`` (K,) for
    ``ts_s`` s (a staircase), with the bounds +-``a_max_mps2`` (3,) dashed."""
    n = inputs_mps2.shape[1] if inputs_mps2.ndim == 3 else 0
    palette = UavPalette(n)
    fig = new_time_figure(3)
    axes = time_axes(fig, 3)
    if period_start_s.size:
        t = np.append(period_start_s, period_start_s[-1] + ts_s)
        u = np.concatenate([inputs_mps2, inputs_mps2[-1:]], axis=0)
    else:
        t, u = period_start_s, inputs_mps2
    names = ("a_x, along v", "a_y, lateral", "a_z, normal")
    for c, (ax, name) in enumerate(zip(axes, names, strict=True)):
        if t.size:
            draw_uav_lines(ax, t, u[:, :, c], palette, drawstyle="steps-post")
        else:
            draw_no_data(ax, "no applied inputs in this recording")
        limit = float(a_max_mps2[c])
        for sign in (1.0, -1.0):
            ax.axhline(sign * limit, color="0.25", linestyle=(0, (4, 3)), linewidth=1.0)
        ax.set_ylim(-1.2 * limit, 1.2 * limit)
        ax.set_ylabel(f"{name} (m/s²)")
    axes[0].set_title(
        "applied input per UAV, velocity frame (truth; zero-order hold over Ts)",
        fontsize=9,
        loc="left",
    )
    set_time_limits(axes, t)
    limits = "/".join(dict.fromkeys(f"{float(a):g}" for a in a_max_mps2))
    handle = Line2D([], [], color="0.25", linestyle=(0, (4, 3)), linewidth=1.0)
    finish_time_figure(
        fig, axes, palette, marks, extra=[(handle, f"±a_max ({limits} m/s²)")], title=title
    )
    return fig
