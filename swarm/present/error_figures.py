"""The tracking errors against time: position error (paper Figs. 5, 13, 19) and the velocity,
heading and pitch error (Figs. 6, 14, 20); docs/model.md gives e = x_ref - x."""

from __future__ import annotations

import numpy as np

from swarm.core.frames import FloatArray
from swarm.present.fault_marks import FaultMarks
from swarm.present.figure_canvas import Figure, draw_no_data
from swarm.present.time_axes import (
    draw_component_panels,
    finish_time_figure,
    new_time_figure,
    set_time_limits,
    time_axes,
)
from swarm.present.uav_lines import UavPalette, draw_uav_lines

__all__ = ["plot_position_error", "plot_state_error"]


def plot_position_error(
    t_s: FloatArray,
    formation_error_m: FloatArray,
    *,
    telemetry_t_s: FloatArray | None = None,
    e1_m: FloatArray | None = None,
    marks: FaultMarks | None = None,
    title: str = "Position error",
) -> Figure:
    """Paper Figs. 5, 13, 19. Top: ``formation_error_m`` (K, N) against ``t_s`` (K,), s:
    |p_1 - p_ref| for the leader, |p_i - p_1 - d_i| for follower i, m. Below, when ``e1_m``
    (M, N, 3) is given against ``telemetry_t_s`` (M,): its x, y, z components, m."""
    n = formation_error_m.shape[1] if formation_error_m.ndim == 2 else 0
    if e1_m is not None and e1_m.ndim == 3:
        n = max(n, e1_m.shape[1])
    palette = UavPalette(n)
    with_e1 = e1_m is not None and telemetry_t_s is not None
    rows = 4 if with_e1 else 1
    fig = new_time_figure(rows, height_per_row=2.3 if with_e1 else 3.6)
    axes = time_axes(fig, rows)
    ax = axes[0]
    if t_s.size:
        draw_uav_lines(ax, t_s, formation_error_m, palette, leader="leader: tracking")
    else:
        draw_no_data(ax, "no truth messages in this recording")
    ax.set_ylabel("error norm (m)")
    ax.set_title(
        "formation error |p_i - p_1 - d_i| (followers), tracking error |p_1 - p_ref| (leader)",
        fontsize=9,
        loc="left",
    )
    ax.set_ylim(bottom=0.0)
    tel_t = telemetry_t_s if telemetry_t_s is not None else np.zeros(0)
    if with_e1 and e1_m is not None:
        draw_component_panels(axes[1:], tel_t, e1_m, [f"e1,{c} (m)" for c in "xyz"], palette)
        axes[1].set_title(
            "e1 = p_ref - p, against the mean neighbour reference (agent telemetry)",
            fontsize=9,
            loc="left",
        )
    set_time_limits(axes, t_s, tel_t)
    finish_time_figure(fig, axes, palette, marks, title=title)
    return fig


def plot_state_error(
    telemetry_t_s: FloatArray,
    e2: FloatArray,
    *,
    marks: FaultMarks | None = None,
    title: str = "Velocity, heading and pitch error",
) -> Figure:
    """Paper Figs. 6, 14, 20: ``e2`` (M, N, 3) = [e_v m/s, e_chi rad, e_gamma rad] (telemetry
    ``error[3:6]``) against ``telemetry_t_s`` (M,), s."""
    palette = UavPalette(e2.shape[1] if e2.ndim == 3 else 0)
    fig = new_time_figure(3)
    axes = time_axes(fig, 3)
    labels = (
        "e_v, airspeed (m/s)",
        "e_chi, heading (rad)",
        "e_gamma, pitch (rad)",
    )
    draw_component_panels(axes, telemetry_t_s, e2, labels, palette)
    axes[0].set_title(
        "e2 = [v_ref - v, chi_ref - chi, gamma_ref - gamma] (agent telemetry)",
        fontsize=9,
        loc="left",
    )
    set_time_limits(axes, telemetry_t_s)
    finish_time_figure(fig, axes, palette, marks, title=title)
    return fig
