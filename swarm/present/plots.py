"""Figures of one recording: the figure set of the paper's section IV, as PNG files.

The paper shows, for each flight (straight, variable-radius turn, 8 UAVs; Figs. 5-23): the
position error, the velocity / heading / pitch error, the control input, the cost function, the
3D formation trajectory with the virtual navigator, and the solve time per UAV against the
sampling time Ts. :func:`plot_recording` draws the same set from an MCAP recording:

==========================  ===============================================================
``position_error.png``      |p_i - p_1 - d_i| per follower, |p_1 - p_ref| for the leader
                            (truth, :func:`swarm.core.metrics.formation_errors`), and the three
                            components of e1 (telemetry ``error[0:3]``), m
``state_error.png``         e2 = [e_v m/s, e_chi rad, e_gamma rad] (telemetry ``error[3:6]``)
``control_input.png``       applied input [a_x, a_y, a_z] per UAV (truth), m/s^2, with +-a_max
``cost.png``                predicted cost of the applied plan per UAV (telemetry ``cost``)
``trajectory_3d.png``       every UAV's path in 3D and from above, with the reference path
``solve_time.png``          estimation + control wall time per UAV-step, ms, and the Ts budget
==========================  ===============================================================

Figures that need telemetry (``state_error``, ``cost``, ``solve_time``) are left out for a
recording without it; the position error then shows the truth panel only.

Every time axis carries the run's faults: a vertical line per event of the ``events`` channel
(``fault_kill``, ``fault_restart``, ``agent_lost``, ``topology_changed``, ...), a shaded span
while an agent is down (kill / lost -> restart / joined) or frozen (freeze -> thaw), and a grey
rug along the bottom at every step in which an impairment (``agent/<i>/faults``,
``world/faults``) was applied, its height proportional to the number of impairments.

Up to :data:`LEGEND_MAX_UAVS` UAVs get a legend entry each; beyond that lines are thinner,
coloured along a colour map, and a colour bar gives the UAV id.

The figure functions (``plot_*``) take plain numpy arrays and return a
:class:`matplotlib.figure.Figure` (Agg canvas, no pyplot state,
:mod:`swarm.present.figure_canvas`), so that other code (a report writer, a comparison of runs)
can reuse them on series it built itself; :func:`load_series` extracts a :class:`RunSeries`
from a recording.

This module is the figure set; each concept is a module of its own, and every public name is
re-exported here: the series of a recording (:mod:`swarm.present.run_series`), the faults to
mark (:mod:`swarm.present.fault_marks`) and how they are drawn
(:mod:`swarm.present.fault_drawing`), the per-UAV lines (:mod:`swarm.present.uav_lines`), the
frame of a time figure (:mod:`swarm.present.time_axes`), and the figures by family:
:mod:`swarm.present.error_figures`, :mod:`swarm.present.input_figures`,
:mod:`swarm.present.controller_figures` (cost, solve time),
:mod:`swarm.present.trajectory_figure`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Final

from swarm.present.controller_figures import plot_cost, plot_solve_time
from swarm.present.error_figures import plot_position_error, plot_state_error
from swarm.present.fault_drawing import draw_fault_marks, fault_legend
from swarm.present.fault_marks import FaultMarks, MarkedEvent, fault_marks
from swarm.present.figure_canvas import DPI, Figure, save_figure
from swarm.present.input_figures import plot_control_input
from swarm.present.run_series import RunSeries, load_series
from swarm.present.trajectory_figure import plot_trajectory_3d
from swarm.present.uav_lines import LEGEND_MAX_UAVS, UavPalette, draw_uav_lines

__all__ = [
    "DPI",
    "FIGURE_NAMES",
    "LEGEND_MAX_UAVS",
    "TELEMETRY_FIGURES",
    "FaultMarks",
    "MarkedEvent",
    "RunSeries",
    "UavPalette",
    "draw_fault_marks",
    "draw_uav_lines",
    "fault_legend",
    "fault_marks",
    "figures",
    "load_series",
    "plot_control_input",
    "plot_cost",
    "plot_position_error",
    "plot_recording",
    "plot_solve_time",
    "plot_state_error",
    "plot_trajectory_3d",
    "save_figure",
]

FIGURE_NAMES: Final = (
    "position_error",
    "state_error",
    "control_input",
    "cost",
    "trajectory_3d",
    "solve_time",
)
"""File stems written by :func:`plot_recording` (``<name>.png``), in this order."""
TELEMETRY_FIGURES: Final = frozenset({"state_error", "cost", "solve_time"})
"""Figures left out of a recording without telemetry."""


def figures(series: RunSeries) -> dict[str, Figure]:
    """Every figure of :data:`FIGURE_NAMES` that ``series`` has data for, by name."""
    s = series
    out: dict[str, Figure] = {}
    tel = s.has_telemetry
    out["position_error"] = plot_position_error(
        s.t_s,
        s.formation_error_m,
        telemetry_t_s=s.telemetry_t_s if tel else None,
        e1_m=s.error[:, :, 0:3] if tel else None,
        marks=s.marks,
        title=s.title("Position error"),
    )
    if tel:
        out["state_error"] = plot_state_error(
            s.telemetry_t_s,
            s.error[:, :, 3:6],
            marks=s.marks,
            title=s.title("Velocity, heading and pitch error"),
        )
    out["control_input"] = plot_control_input(
        s.input_t_s,
        s.inputs_mps2,
        s.a_max_mps2,
        ts_s=s.ts_s,
        marks=s.marks,
        title=s.title("Control input"),
    )
    if tel:
        out["cost"] = plot_cost(
            s.telemetry_t_s,
            s.cost,
            controller=s.controller,
            marks=s.marks,
            title=s.title("Cost function"),
        )
    out["trajectory_3d"] = plot_trajectory_3d(
        s.positions_m,
        s.reference_m,
        t_s=s.t_s,
        marks=s.marks,
        title=s.title("Formation flight trajectory"),
    )
    if tel:
        out["solve_time"] = plot_solve_time(
            s.telemetry_t_s,
            s.solve_ms,
            s.ts_s,
            marks=s.marks,
            title=s.title("Solution time (estimation + control)"),
        )
    return {name: out[name] for name in FIGURE_NAMES if name in out}


def plot_recording(path: Path, out_dir: Path) -> list[Path]:
    """Draw the figure set of the recording at ``path`` into ``out_dir/<name>.png``
    (:data:`FIGURE_NAMES`; the telemetry figures only if it has telemetry) and return the files
    written, in :data:`FIGURE_NAMES` order."""
    series = load_series(Path(path))
    return [
        save_figure(fig, Path(out_dir) / f"{name}.png") for name, fig in figures(series).items()
    ]
