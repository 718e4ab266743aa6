"""The report's own figures (docs/reproduce/report.md): the paper's Fig. 4 and the Algorithm I
vs II overlays, each quantity of both algorithms on one axis (seed 0 of each run).

- Fig. 4, "Cost function of different parameters": the predicted eq. 12 cost (mean over the
  UAVs) against time for the four (k1, k2) cases of experiment A.
- Overlays of experiments B-D (the paper's Figs. 7/9, 13/15, 19-23 side by side): the
  followers' formation error (RMS over UAVs 2..N) and the applied input |u| (mean over the
  UAVs) against time, for Algorithm I (eq. 31), Algorithm I with eq. 25, Algorithm II and the
  QP baseline.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from swarm.core.metrics import SETTLING_THRESHOLD_M
from swarm.present.figure_canvas import new_figure, save_figure
from swarm.present.reproduce_measure import RunOutcome
from swarm.present.reproduce_plan import ALGORITHMS, FLIGHTS

_STYLE = {
    "Algorithm I": {"color": "tab:red", "linestyle": "-"},
    "Algorithm I, eq. 25": {"color": "tab:orange", "linestyle": "--"},
    "Algorithm II": {"color": "tab:blue", "linestyle": "-"},
    "QP baseline": {"color": "0.45", "linestyle": ":"},
}


def _first_seed(outcomes: Sequence[RunOutcome], experiment: str) -> list[RunOutcome]:
    runs = [o for o in outcomes if o.experiment == experiment]
    if not runs:
        return []
    seed = min(o.seed for o in runs)
    return [o for o in runs if o.seed == seed]


def figure_4(outcomes: Sequence[RunOutcome], path: Path) -> Path | None:
    """Fig. 4: the predicted cost of each (k1, k2) case against time (log scale)."""
    runs = _first_seed(outcomes, "A")
    if not runs:
        return None
    fig = new_figure(7.0, 4.0)
    ax = fig.add_subplot()
    ts = runs[0].run.scenario.time.ts_s
    for o in runs:
        cost = o.measures.cost
        ax.plot([k * ts for k in range(cost.size)], cost, label=o.label)
    ax.set_yscale("log")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("predicted eq. 12 cost, mean over UAVs")
    ax.set_title(
        "Fig. 4: cost function of different parameters\n"
        f"Algorithm I (eq. 31), paper-straight, seed {runs[0].seed}"
    )
    ax.grid(True, alpha=0.3)
    ax.legend()
    return save_figure(fig, path)


def overlay(outcomes: Sequence[RunOutcome], experiment: str, title: str, path: Path) -> Path | None:
    """Followers' formation error and applied |u| of every algorithm of ``experiment``."""
    runs = _first_seed(outcomes, experiment)
    if not runs:
        return None
    fig = new_figure(8.0, 6.5)
    top, bottom = fig.subplots(2, 1, sharex=True)
    order = [a.label for a in ALGORITHMS]
    for o in sorted(runs, key=lambda o: order.index(o.label) if o.label in order else 99):
        m = o.measures
        style = _STYLE.get(o.label, {})
        top.plot(m.t_s, m.follower_error_m, label=o.label, **style)
        bottom.plot(m.t_s[:-1], m.input_norm_mps2, label=o.label, **style)
    top.axhline(SETTLING_THRESHOLD_M, color="k", linewidth=0.8, alpha=0.5)
    top.set_yscale("log")
    top.set_ylabel("followers' formation error,\nRMS over UAVs 2..N (m)")
    top.set_title(f"{experiment}: {title}, Algorithm I vs II (seed {runs[0].seed})")
    top.legend(fontsize=8)
    bottom.set_ylabel("applied |u|, mean over UAVs (m/s²)")
    bottom.set_xlabel("t (s)")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    return save_figure(fig, path)


def report_figures(outcomes: Sequence[RunOutcome], figures_dir: Path) -> list[Path]:
    """Fig. 4 and the B-D overlays into ``figures_dir``; the paths written."""
    written = [figure_4(outcomes, figures_dir / "fig4-cost-of-gain-cases.png")]
    for experiment, _name, title in FLIGHTS:
        written.append(
            overlay(outcomes, experiment, title, figures_dir / f"{experiment}-overlay-i-vs-ii.png")
        )
    return [p for p in written if p is not None]
