"""``swarm reproduce sensitivity``: paper-8's input limits and reference speed, swept
(docs/reproduce/sensitivity.md; the choice it supports: docs/model.md section 9).

The paper prints no input bounds (it names the set U_i, section III.B). This study flies
paper-8 (Table 4) for every a_max x da_max x reference speed of the grid below with each
controller of the report (Algorithm I as eq. 31 and as eq. 25, Algorithm II, the QP; seed 0) and
tabulates the followers' settling time (every follower below 0.5 m from then on) and last-5-s
formation error RMS, with a heat-map figure per speed. The runs are flown by the same runner
as the report (:func:`swarm.present.reproduce.fly`).
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from swarm.core import config as cfg
from swarm.present.figure_canvas import new_figure, save_figure
from swarm.present.reproduce import Progress, fly
from swarm.present.reproduce_measure import RunOutcome
from swarm.present.reproduce_plan import ALGORITHMS, PlannedRun

A_MAX_MPS2: tuple[float, ...] = (5.0, 10.0, 20.0)
"""Input amplitude bounds per axis swept, m/s^2 (0.5, 1 and 2 g)."""
DA_MAX_MPS2: tuple[float, ...] = (5.0, 10.0, 20.0)
"""Input rate bounds per axis and period swept, m/s^2 per Ts."""
SPEEDS_MPS: tuple[float, ...] = (3.0, 6.0)
"""Reference speeds swept: the former paper-8 speed and the paper's."""


def _label(algorithm: str, a_max: float, da_max: float, speed: float) -> str:
    return f"{algorithm} | a_max {a_max:g} | da_max {da_max:g} | v {speed:g}"


def sensitivity_plan(steps: int | None = None) -> list[PlannedRun]:
    """Every run of the study (seed 0)."""
    base = cfg.load_scenario("paper-8")
    runs = []
    for speed in SPEEDS_MPS:
        for a_max in A_MAX_MPS2:
            for da_max in DA_MAX_MPS2:
                for algorithm in ALGORITHMS:
                    s = cfg.apply_overrides(
                        base,
                        source="paper-8",
                        steps=steps,
                        seed=0,
                        controller=algorithm.kind,
                        fields={
                            **dict(algorithm.fields),
                            "reference.speed_mps": speed,
                            "vehicle.a_max_mps2": [a_max] * 3,
                            "vehicle.da_max_mps2": [da_max] * 3,
                        },
                    )
                    runs.append(
                        PlannedRun("S", _label(algorithm.label, a_max, da_max, speed), 0, s)
                    )
    return runs


def _grid(outcomes: Sequence[RunOutcome], algorithm: str, speed: float, what: str) -> np.ndarray:
    """(a_max, da_max) grid of settling times (NaN = never) or last-5-s errors."""
    grid = np.full((len(A_MAX_MPS2), len(DA_MAX_MPS2)), np.nan)
    for i, a in enumerate(A_MAX_MPS2):
        for j, d in enumerate(DA_MAX_MPS2):
            o = next(o for o in outcomes if o.label == _label(algorithm, a, d, speed))
            m = o.measures
            if what == "settling":
                grid[i, j] = np.nan if m.follower_settling_s is None else m.follower_settling_s
            else:
                grid[i, j] = m.follower_last5_m
    return grid


def _figure(outcomes: Sequence[RunOutcome], path: Path, horizon_s: float) -> Path:
    fig = new_figure(3.0 * len(ALGORITHMS), 2.9 * len(SPEEDS_MPS))
    axes = fig.subplots(len(SPEEDS_MPS), len(ALGORITHMS), squeeze=False)
    for r, speed in enumerate(SPEEDS_MPS):
        for c, algorithm in enumerate(ALGORITHMS):
            ax = axes[r][c]
            grid = _grid(outcomes, algorithm.label, speed, "settling")
            shown = np.where(np.isnan(grid), horizon_s, grid)
            ax.imshow(shown, vmin=0.0, vmax=horizon_s, cmap="viridis_r", origin="lower")
            last5 = _grid(outcomes, algorithm.label, speed, "last5")
            for i in range(grid.shape[0]):
                for j in range(grid.shape[1]):
                    text = "never" if np.isnan(grid[i, j]) else f"{grid[i, j]:.1f} s"
                    colour = "w" if shown[i, j] > horizon_s / 2 else "k"
                    label = f"{text}\n{last5[i, j]:.2f} m"
                    ax.text(j, i, label, ha="center", va="center", fontsize=7, color=colour)
            ax.set_xticks(range(len(DA_MAX_MPS2)), [f"{d:g}" for d in DA_MAX_MPS2])
            ax.set_yticks(range(len(A_MAX_MPS2)), [f"{a:g}" for a in A_MAX_MPS2])
            ax.set_xlabel("da_max (m/s² per Ts)")
            ax.set_ylabel("a_max (m/s²)")
            ax.set_title(f"{algorithm.label}, v = {speed:g} m/s", fontsize=9)
    fig.suptitle(
        "paper-8: followers' settling time (< 0.5 m) and last-5-s RMS error, seed 0", fontsize=10
    )
    return save_figure(fig, path)


def write_sensitivity(outcomes: Sequence[RunOutcome], out_dir: Path) -> Path:
    """``out_dir/sensitivity.md`` and ``out_dir/figures/sensitivity.png``."""
    horizon_s = outcomes[0].run.scenario.time.steps * outcomes[0].run.scenario.time.ts_s
    figure = _figure(outcomes, out_dir / "figures" / "sensitivity.png", horizon_s)
    lines = [
        "# paper-8: input limits x reference speed",
        "",
        "Written by `python -m cli reproduce sensitivity --out docs/reproduce` on "
        f"{_dt.datetime.now(_dt.UTC).isoformat(timespec='seconds')}: paper-8 (Table 4, "
        f"{horizon_s:g} s) for every a_max x da_max (per axis, m/s^2 and m/s^2 per Ts) x "
        "reference speed, each controller, seed 0. The paper prints no input limits; "
        "docs/model.md section 9 says which are chosen and why. Settling: every follower below "
        "0.5 m from then on; last 5 s: the followers' formation error RMS over the last 5 s.",
        "",
        f"![sensitivity]({figure.relative_to(out_dir).as_posix()})",
        "",
        "| controller | v m/s | a_max | da_max | settling s | last 5 s m | followers' RMS m |",
        "|---|---|---|---|---|---|---|",
    ]
    for o in outcomes:
        algorithm, a, d, v = (part.split(" ")[-1] for part in o.label.split(" | "))
        algorithm = o.label.split(" | ")[0]
        m = o.measures
        settle = "never" if m.follower_settling_s is None else f"{m.follower_settling_s:.1f}"
        lines.append(
            f"| {algorithm} | {v} | {a} | {d} | {settle} | {m.follower_last5_m:.3f} | "
            f"{m.follower_rms_m:.3f} |"
        )
    path = out_dir / "sensitivity.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def run_sensitivity(
    out_dir: Path, *, steps: int | None = None, jobs: int = 2, progress: Progress | None = None
) -> Path:
    """Fly the study into ``out_dir/runs`` and write ``out_dir/sensitivity.md``."""
    outcomes = fly(sensitivity_plan(steps), out_dir, jobs=jobs, progress=progress)
    return write_sensitivity(outcomes, out_dir)
