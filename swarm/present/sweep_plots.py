"""A sweep's plots: each metric against each swept parameter (``swarm sweep``'s ``plots/``).

The rows come from swarm/run/sweep.py (:func:`~swarm.run.sweep.point_means` over the summary
rows); this module only draws them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarm.run.sweep import (
    CONTROLLER,
    PLOT_METRICS,
    UNSAFE_FILE_CHARS,
    Axis,
    Value,
    as_number,
    expand,
    point_label,
    value_text,
)

METRIC_LABELS: Mapping[str, str] = {
    "formation_rms_m": "formation error RMS (m)",
    "formation_rms_last5_m": "formation error RMS, last 5 s (m)",
    "iae_m_s": "IAE of the errors (m s)",
    "control_tv": "control total variation (m/s²)",
    "settling_time_s": "settling time to < 0.5 m (s)",
}
_SHORTHAND_LABELS: Mapping[str, str] = {
    "controller": "controller",
    "dropout": "dropout: loss rate of vision + plan links (-)",
    "burst": "mean loss burst length (messages)",
    "latency": "latency of vision + plan links (s)",
    "jitter": "delay jitter of vision + plan links (s)",
}
_SUFFIX_UNITS: tuple[tuple[str, str], ...] = (
    ("_mps2", "m/s²"),
    ("_mps", "m/s"),
    ("_radps", "rad/s"),
    ("_rad", "rad"),
    ("_m", "m"),
    ("_s", "s"),
    ("_p", "probability"),
)


def parameter_label(name: str) -> str:
    """An axis label with the unit read from the field name's suffix (``_s`` -> s, ...)."""
    if name in _SHORTHAND_LABELS:
        return _SHORTHAND_LABELS[name]
    leaf = name.rsplit(".", 1)[-1]
    unit = next((u for suffix, u in _SUFFIX_UNITS if leaf.endswith(suffix)), None)
    return f"{name} ({unit})" if unit else name


def _is_numeric(values: Sequence[Value]) -> bool:
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)


@dataclass(frozen=True)
class _Series:
    label: str
    x: list[float]
    mean: list[float]
    low: list[float]
    high: list[float]


def _series(
    rows: Sequence[Mapping[str, Any]],
    metric: str,
    x_axis: Axis,
    positions: Sequence[float],
    label: str,
) -> _Series:
    xs, mean, low, high = [], [], [], []
    for value, pos in zip(x_axis.values, positions, strict=True):
        ys = [
            float(r[metric]) for r in rows if r[x_axis.name] == value and r.get(metric) is not None
        ]
        if ys:
            xs.append(pos)
            mean.append(float(np.mean(ys)))
            low.append(min(ys))
            high.append(max(ys))
    return _Series(label=label, x=xs, mean=mean, low=low, high=high)


def _draw(ax: Any, s: _Series, *, numeric: bool) -> None:
    """The mean as a line with a shaded min-max band (numeric x), or as points with min-max
    error bars (categorical x)."""
    if numeric:
        (line,) = ax.plot(s.x, s.mean, marker="o", label=s.label)
        ax.fill_between(s.x, s.low, s.high, color=line.get_color(), alpha=0.2, linewidth=0)
        return
    mean, low, high = np.array(s.mean), np.array(s.low), np.array(s.high)
    spread = np.maximum([mean - low, high - mean], 0.0)  # >= 0 despite rounding in the mean
    ax.errorbar(s.x, mean, yerr=spread, fmt="o", capsize=4, label=s.label)


LOG_SCALE_SPAN = 50.0
"""A metric whose positive values span more than this factor is plotted on a log axis."""


def wants_log_scale(values: Sequence[float]) -> bool:
    """True if ``values`` are all > 0 and span more than :data:`LOG_SCALE_SPAN`: on a linear
    axis the small ones (often the point of the sweep) would sit on the floor."""
    return bool(values) and min(values) > 0.0 and max(values) > LOG_SCALE_SPAN * min(values)


def _plot_file(metric: str, name: str) -> str:
    return f"{metric}_vs_{UNSAFE_FILE_CHARS.sub('-', name)}.png"


def plot_metric(
    rows: Sequence[Mapping[str, Any]],
    axes: Sequence[Axis],
    metric: str,
    x_axis: Axis,
    *,
    title: str,
    path: Path,
) -> bool:
    """One figure: ``metric`` against ``x_axis``, mean over seeds with a min-max band, one line
    per controller, one panel per combination of the other swept parameters. False (and no
    file) if no run has a value of the metric."""
    from swarm.present.figure_canvas import new_figure, save_figure

    ok = [r for r in rows if r["status"] == "ok"]
    if not any(r.get(metric) is not None for r in ok):
        return False
    others = [a for a in axes if a.name not in (x_axis.name, CONTROLLER)]
    panels = expand(others)
    lines = [] if x_axis.name == CONTROLLER else list(dict.fromkeys(r[CONTROLLER] for r in ok))
    numeric = _is_numeric(x_axis.values)
    positions = (
        [as_number(x_axis.name, v) for v in x_axis.values]
        if numeric
        else [float(i) for i in range(len(x_axis.values))]
    )
    ncols = math.ceil(math.sqrt(len(panels)))
    nrows = math.ceil(len(panels) / ncols)
    fig = new_figure(max(4.8 * ncols, 7.0), 3.6 * nrows + 0.6)
    grid = fig.subplots(nrows, ncols, squeeze=False, sharex=True, sharey=True)
    seeds = len({r["seed"] for r in ok})
    for k, panel in enumerate(panels):
        ax = grid[k // ncols][k % ncols]
        members = [r for r in ok if all(r[n] == v for n, v in panel)]
        groups = [(str(c), [r for r in members if r[CONTROLLER] == c]) for c in lines] or [
            ("mean", members)
        ]
        for label, group in groups:
            _draw(ax, _series(group, metric, x_axis, positions, label), numeric=numeric)
        if panel:
            ax.set_title(point_label(panel), fontsize=10)
        if not numeric:
            ax.set_xticks(positions, [value_text(v) for v in x_axis.values])
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelbottom=True)  # sharex hides them above the bottom row
        if k + ncols >= len(panels):  # the lowest panel of its column
            ax.set_xlabel(parameter_label(x_axis.name))
    values = [float(r[metric]) for r in ok if r.get(metric) is not None]
    log = wants_log_scale(values)
    for row_axes in grid:
        row_axes[0].set_ylabel(METRIC_LABELS.get(metric, metric) + (", log scale" if log else ""))
        if log:
            row_axes[0].set_yscale("log")  # shared by the whole row
    for ax in grid.flat[len(panels) :]:
        ax.set_visible(False)
    legend = (
        f"mean of {seeds} seed{'s' if seeds != 1 else ''}; {'band' if numeric else 'bars'}: min-max"
    )
    if any(r.get(metric) is None for r in ok):
        legend += "\n(runs without a value, e.g. never settled, left out)"
    grid[0][0].legend(
        title=legend,
        fontsize=8,
        title_fontsize=8,
    )
    fig.suptitle(title)
    save_figure(fig, path, dpi=100)
    return True


def make_plots(
    rows: Sequence[Mapping[str, Any]], axes: Sequence[Axis], out_dir: Path, *, scenario: str
) -> list[Path]:
    """Every :data:`PLOT_METRICS` metric against every swept parameter (the controller is a
    line, unless it is the only parameter swept) into ``out_dir/plots/*.png``."""
    x_axes = [a for a in axes if a.name != CONTROLLER] or [a for a in axes if a.name == CONTROLLER]
    plot_dir = out_dir / "plots"
    plot_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for x_axis in x_axes:
        for metric in PLOT_METRICS:
            path = plot_dir / _plot_file(metric, x_axis.name)
            title = f"{scenario}: {METRIC_LABELS[metric].rsplit(' (', 1)[0]} vs {x_axis.name}"
            if plot_metric(rows, axes, metric, x_axis, title=title, path=path):
                written.append(path)
    return written
