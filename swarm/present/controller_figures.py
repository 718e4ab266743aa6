"""The controller's own numbers against time, from agent telemetry: the predicted cost of the
applied plan (paper Figs. 4, 10, 16; eqs. 11-12) and the solve time against the budget Ts
(Figs. 12, 18, 23)."""

from __future__ import annotations

import math
from typing import Final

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

__all__ = ["plot_cost", "plot_solve_time"]

_LOG_DECADES: Final = 2.0
"""A positive series spanning at least this many decades is drawn on a log axis."""


def _finite_range(values: FloatArray) -> tuple[float, float] | None:
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return None
    return float(finite.min()), float(finite.max())


def _spans_decades(values: FloatArray) -> bool:
    positive = values[np.isfinite(values) & (values > 0)]
    if positive.size < 2:
        return False
    low = float(np.percentile(positive, 1))
    return math.log10(float(positive.max()) / low) >= _LOG_DECADES


def plot_cost(
    telemetry_t_s: FloatArray,
    cost: FloatArray,
    *,
    controller: str = "",
    marks: FaultMarks | None = None,
    title: str = "Cost function",
) -> Figure:
    """Paper Figs. 4, 10, 16: predicted cost of the applied plan per UAV (eqs. 11-12,
    dimensionless), ``cost`` (M, N) against ``telemetry_t_s`` (M,), s; on a log axis when the
    positive values span two decades or more."""
    palette = UavPalette(cost.shape[1] if cost.ndim == 2 else 0)
    fig = new_time_figure(1, height_per_row=4.2)
    axes = time_axes(fig, 1)
    ax = axes[0]
    rng = _finite_range(cost)
    if not telemetry_t_s.size or rng is None:
        draw_no_data(ax, "no telemetry")
    elif rng[1] <= 0.0:
        draw_uav_lines(ax, telemetry_t_s, cost, palette)
        who = f"controller {controller!r}" if controller else "the controller"
        draw_no_data(ax, f"{who} reports no predicted cost (0 throughout)", y=0.7)
    else:
        draw_uav_lines(ax, telemetry_t_s, cost, palette)
        if _spans_decades(cost):
            ax.set_yscale("log")
            ax.set_title("log scale (values <= 0 not shown)", fontsize=9, loc="left")
        else:
            ax.set_ylim(bottom=0.0)
    ax.set_ylabel("cost J_i (-)")
    set_time_limits(axes, telemetry_t_s)
    finish_time_figure(fig, axes, palette, marks, title=title)
    return fig


def plot_solve_time(
    telemetry_t_s: FloatArray,
    solve_ms: FloatArray,
    ts_s: float,
    *,
    marks: FaultMarks | None = None,
    title: str = "Solution time",
) -> Figure:
    """Paper Figs. 12, 18, 23: wall time of estimation + control per UAV-step, ``solve_ms``
    (M, N) ms, against ``telemetry_t_s`` (M,), s, with the budget Ts (``ts_s`` s) as a
    horizontal line; a log axis when the budget is 20 or more times the median."""
    palette = UavPalette(solve_ms.shape[1] if solve_ms.ndim == 2 else 0)
    fig = new_time_figure(1, height_per_row=4.2)
    axes = time_axes(fig, 1)
    ax = axes[0]
    budget_ms = ts_s * 1e3
    finite = solve_ms[np.isfinite(solve_ms)]
    if telemetry_t_s.size and finite.size:
        draw_uav_lines(ax, telemetry_t_s, solve_ms, palette)
        p50, p99, top = (float(v) for v in np.percentile(finite, [50, 99, 100]))
        over = int((finite > budget_ms).sum())
        ax.set_title(
            f"all UAV-steps: p50 {p50:.3g} ms, p99 {p99:.3g} ms, max {top:.3g} ms; "
            f"{over} of {finite.size} over Ts",
            fontsize=9,
            loc="left",
        )
        if budget_ms >= 20 * max(p50, 1e-9):
            ax.set_yscale("log")
            ax.set_ylim(max(float(finite.min()) * 0.5, 1e-4), budget_ms * 4.0)
        else:
            ax.set_ylim(0.0, max(top, budget_ms) * 1.2)
    else:
        draw_no_data(ax, "no telemetry")
    ax.axhline(budget_ms, color="#b2182b", linewidth=1.5)
    ax.set_ylabel("solve time (ms)")
    set_time_limits(axes, telemetry_t_s)
    handle = Line2D([], [], color="#b2182b", linewidth=1.5)
    finish_time_figure(
        fig, axes, palette, marks, extra=[(handle, f"budget Ts = {budget_ms:g} ms")], title=title
    )
    return fig
