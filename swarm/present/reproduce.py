"""``swarm reproduce paper``: the paper's section IV, run, measured, plotted and checked.

Experiments (docs/model.md, section 10), every one an in-process lockstep run (:func:`run_sim`; the
distributed runtime gives the same trajectories) with seed 0:

- A. parameter comparison: Algorithm I on the straight flight with four (k1, k2) cases. The
  paper's Table 3 is not in its text; the cases span the gain plane around the chosen pair
  (docs/model.md section 9), Case 3 being that pair.
- B. straight flight, 4 UAVs (paper-straight): Algorithm I, Algorithm II and the QP baseline.
- C. variable turning radius, 4 UAVs (paper-turn): the same three.
- D. 8 UAVs, Table 4 (paper-8): the same three.

Each run's recording goes to ``DIR/runs``, its figures to ``DIR/figures/<run>/``
(:mod:`swarm.present.plots`), and ``DIR/report.md`` gives a table of metrics per experiment and
algorithm and every claim of the paper stated, checked and marked holds / does not hold with
the numbers. Nothing in the report is typed in by hand: each number comes from a recording.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from swarm.core import config as cfg
from swarm.core.frames import FloatArray
from swarm.core.messages import Telemetry
from swarm.core.metrics import Metrics
from swarm.recording.damage import damage_warnings
from swarm.recording.reader import RecordingReader
from swarm.run.sim import run_sim

GAIN_CASES: tuple[tuple[float, float], ...] = ((0.5, 2.0), (1.0, 4.0), (0.5, 8.0), (2.0, 10.0))
"""(k1, k2) of cases 1-4 of experiment A (Case 3 is the project's Algorithm I pair)."""

CONTROLLERS: tuple[str, ...] = ("backstepping", "dmpc", "qp")
LABELS = {"backstepping": "Algorithm I", "dmpc": "Algorithm II", "qp": "QP baseline"}
FLIGHTS: tuple[tuple[str, str, str], ...] = (
    ("B", "paper-straight", "straight flight, 4 UAVs"),
    ("C", "paper-turn", "variable turning radius, 4 UAVs"),
    ("D", "paper-8", "8 UAVs (Table 4)"),
)

Progress = Callable[[str, int, int], None]
"""Called with (what is running, runs done, runs in all)."""


@dataclass(frozen=True)
class RunOutcome:
    """One run of the reproduction: what was run and what it measured."""

    experiment: str
    label: str  # "Algorithm I", "Case 2 (k1 = 1, k2 = 4)", ...
    scenario: cfg.Scenario
    mcap: Path
    metrics: Metrics
    mean_cost: float  # mean over UAVs and steps of the predicted eq. 12 cost (telemetry)
    position_convergence_s: float | None  # follower formation error settles (< 0.5 m)
    state_convergence_s: float | None  # velocity/heading/pitch errors reach their final band
    figures: list[Path] = field(default_factory=list)


@dataclass(frozen=True)
class Claim:
    text: str
    holds: bool
    evidence: str


def _telemetry_arrays(path: Path, n_agents: int) -> tuple[FloatArray, FloatArray]:
    """(steps, N, 6) errors and (steps, N) costs from a recording's telemetry."""
    reader = RecordingReader(path)
    telemetry = [m for _k, _t, m, _n in reader.entries() if isinstance(m, Telemetry)]
    if reader.damage:  # a run just made here: its recording must be whole
        raise ValueError(f"{path}: " + "; ".join(damage_warnings(reader.damage)))
    steps = max((m.step for m in telemetry), default=-1) + 1
    errors = np.zeros((steps, n_agents, 6))
    costs = np.zeros((steps, n_agents))
    for m in telemetry:
        errors[m.step, m.agent - 1] = m.error
        costs[m.step, m.agent - 1] = m.cost
    return errors, costs


def convergence_time_s(signal: FloatArray, ts_s: float, fraction: float = 0.1) -> float | None:
    """When ``signal`` (steps,) enters and stays within ``fraction`` of its largest deviation
    from its final value (the mean of its last 10 samples); None if it is still outside at the
    end. A steady offset (the velocity error under wind) does not count as not converged."""
    if signal.size == 0:
        return None
    final = float(signal[-10:].mean())
    deviation = np.abs(signal - final)
    band = fraction * float(deviation.max())
    outside = np.flatnonzero(deviation > band)
    if outside.size == 0:
        return 0.0
    if outside[-1] >= signal.size - 1:
        return None
    return float((outside[-1] + 1) * ts_s)


def _measure(experiment: str, label: str, scenario: cfg.Scenario, out: Path) -> RunOutcome:
    result = run_sim(scenario, out=out)
    metrics = result.summary.metrics
    if metrics is None:  # a run just made here has every step
        raise ValueError(f"{out}: no truth recorded")
    errors, costs = _telemetry_arrays(out, scenario.n_agents)
    ts = scenario.time.ts_s
    state_error = np.abs(errors[:, :, 3:]).max(axis=(1, 2))  # worst of v, chi, gamma errors
    return RunOutcome(
        experiment=experiment,
        label=label,
        scenario=scenario,
        mcap=out,
        metrics=metrics,
        mean_cost=float(costs.mean()) if costs.size else math.nan,
        position_convergence_s=metrics.settling_time_s,
        state_convergence_s=convergence_time_s(state_error, ts),
    )


def plan(steps: int | None = None) -> list[tuple[str, str, cfg.Scenario]]:
    """Every run of the reproduction: (experiment, label, scenario)."""
    runs: list[tuple[str, str, cfg.Scenario]] = []
    base = cfg.load_scenario("paper-straight")
    for i, (k1, k2) in enumerate(GAIN_CASES, start=1):
        s = cfg.set_fields(
            cfg.apply_overrides(base, source="reproduce", steps=steps),
            {
                "controller.kind": "backstepping",
                "controller.backstepping.k1": k1,
                "controller.backstepping.k2": k2,
            },
            source="reproduce",
        )
        runs.append(("A", f"Case {i} (k1 = {k1:g}, k2 = {k2:g})", s))
    for experiment, name, _title in FLIGHTS:
        for controller in CONTROLLERS:
            s = cfg.apply_overrides(
                cfg.load_scenario(name), source=name, steps=steps, controller=controller
            )
            runs.append((experiment, LABELS[controller], s))
    return runs


def _file_stem(experiment: str, label: str) -> str:
    keep = "".join(c if c.isalnum() else "-" for c in label.lower())
    return f"{experiment}-" + "-".join(p for p in keep.split("-") if p)


def run_all(
    out_dir: Path,
    *,
    steps: int | None = None,
    figures: bool = True,
    progress: Progress | None = None,
) -> list[RunOutcome]:
    """Run every experiment into ``out_dir`` (recordings, figures) and return the outcomes."""
    runs = plan(steps)
    outcomes: list[RunOutcome] = []
    for done, (experiment, label, scenario) in enumerate(runs):
        stem = _file_stem(experiment, label)
        if progress is not None:
            progress(f"{experiment}: {label}", done, len(runs))
        outcome = _measure(experiment, label, scenario, out_dir / "runs" / f"{stem}.mcap")
        if figures:
            from swarm.present.plots import plot_recording

            written = plot_recording(outcome.mcap, out_dir / "figures" / stem)
            outcome = dataclasses.replace(outcome, figures=written)
        outcomes.append(outcome)
    if progress is not None:
        progress("done", len(runs), len(runs))
    return outcomes


def _by(outcomes: Sequence[RunOutcome], experiment: str, label: str) -> RunOutcome:
    return next(o for o in outcomes if o.experiment == experiment and o.label == label)


def _settle(value: float | None) -> float:
    return math.inf if value is None else value


def _fmt_s(value: float | None) -> str:
    return "never" if value is None else f"{value:.1f} s"


def _per_case(cases: Sequence[RunOutcome], value: Callable[[RunOutcome], str]) -> str:
    """``Case 1 <value>, Case 2 <value>, ...``"""
    return ", ".join(f"{o.label.split(' (')[0]} {value(o)}" for o in cases)


def check_claims(outcomes: Sequence[RunOutcome]) -> list[Claim]:
    """The paper's claims of section IV, each checked on the outcomes."""
    claims: list[Claim] = []
    cases = [o for o in outcomes if o.experiment == "A"]
    if cases:
        costs = [o.mean_cost for o in cases]
        ratio = max(costs) / min(costs) if min(costs) > 0 else math.inf
        claims.append(
            Claim(
                "A: the cost differs greatly between (k1, k2) cases (Fig. 4)",
                ratio >= 2.0,
                "mean predicted cost "
                + _per_case(cases, lambda o: f"{o.mean_cost:.1f}")
                + f": largest / smallest = {ratio:.1f}",
            )
        )
        fastest_position = min(cases, key=lambda o: _settle(o.position_convergence_s))
        fastest_state = min(cases, key=lambda o: _settle(o.state_convergence_s))
        claims.append(
            Claim(
                "A: one pair makes the position errors converge fastest, another the velocity "
                "and angle errors (a trade-off, Figs. 5-6)",
                fastest_position.label != fastest_state.label,
                "position settling "
                + _per_case(cases, lambda o: _fmt_s(o.position_convergence_s))
                + "; velocity/angle convergence "
                + _per_case(cases, lambda o: _fmt_s(o.state_convergence_s)),
            )
        )  # fmt: skip
        cheapest = min(cases, key=lambda o: o.mean_cost)
        claims.append(
            Claim(
                "A: an appropriate pair converges quickly with a small cost",
                cheapest is fastest_position,
                f"the cheapest case ({cheapest.label}) settles in "
                f"{_fmt_s(cheapest.position_convergence_s)}; the fastest is "
                f"{fastest_position.label}",
            )
        )
    for experiment, _name, title in FLIGHTS:
        try:
            one, two = (
                _by(outcomes, experiment, LABELS["backstepping"]),
                _by(outcomes, experiment, LABELS["dmpc"]),
            )
        except StopIteration:
            continue
        m1, m2 = one.metrics, two.metrics
        claims.append(
            Claim(
                f"{experiment} ({title}): Algorithm II converges faster than Algorithm I",
                _settle(m2.settling_time_s) < _settle(m1.settling_time_s),
                f"settling (all errors < 0.5 m) {_fmt_s(m2.settling_time_s)} (II) vs "
                f"{_fmt_s(m1.settling_time_s)} (I)",
            )
        )
        claims.append(
            Claim(
                f"{experiment} ({title}): Algorithm II has the smaller error",
                m2.iae_m_s < m1.iae_m_s,
                f"IAE of the errors {m2.iae_m_s:.2f} (II) vs {m1.iae_m_s:.2f} m s (I); "
                f"formation RMS {m2.formation_rms_m:.3f} vs {m1.formation_rms_m:.3f} m",
            )
        )
        claims.append(
            Claim(
                f"{experiment} ({title}): Algorithm II's inputs jitter less",
                m2.control_tv < m1.control_tv,
                f"control total variation {m2.control_tv:.1f} (II) vs "
                f"{m1.control_tv:.1f} m/s^2 (I)",
            )
        )
        ts_ms = two.scenario.time.ts_s * 1e3
        claims.append(
            Claim(
                f"{experiment} ({title}): Algorithm II's solution time per UAV-step stays "
                f"below Ts = {ts_ms:g} ms",
                m2.solve_ms.max < ts_ms,
                f"estimation + solve p50 {m2.solve_ms.p50:.3f}, p99 "
                f"{m2.solve_ms.p99:.3f}, max {m2.solve_ms.max:.3f} ms on this machine",
            )
        )
    return claims


_COLUMNS: tuple[tuple[str, Callable[[RunOutcome], str]], ...] = (
    ("formation RMS m", lambda o: f"{o.metrics.formation_rms_m:.3f}"),
    ("final m", lambda o: f"{o.metrics.formation_final_m:.3f}"),
    ("leader RMS m", lambda o: f"{o.metrics.leader_tracking_rms_m:.3f}"),
    ("settling s", lambda o: _fmt_s(o.metrics.settling_time_s).removesuffix(" s")),
    ("IAE m s", lambda o: f"{o.metrics.iae_m_s:.2f}"),
    ("control TV", lambda o: f"{o.metrics.control_tv:.1f}"),
    ("effort", lambda o: f"{o.metrics.control_effort:.1f}"),
    ("mean cost", lambda o: f"{o.mean_cost:.2f}"),
    ("solve p50 / p99 ms", lambda o: f"{o.metrics.solve_ms.p50:.3f} / "
                                      f"{o.metrics.solve_ms.p99:.3f}"),
)  # fmt: skip


def write_report(
    outcomes: Sequence[RunOutcome], out_dir: Path, *, wall_time_s: float | None = None
) -> Path:
    """``out_dir/report.md``: metrics per experiment and algorithm, the claims checked."""
    lines = [
        "# The paper's section IV, reproduced",
        "",
        "Written by `swarm reproduce paper` on "
        f"{_dt.datetime.now(_dt.UTC).isoformat(timespec='seconds')}"
        + (f" in {wall_time_s:.0f} s" if wall_time_s is not None else "")
        + ". Every number below comes from the recordings in `runs/` (seed 0, lockstep; solve "
        "times measured on the machine that ran it, everything else deterministic).",
        "",
        "Experiment A runs Algorithm I on the straight flight with four (k1, k2) cases (the "
        "paper's Table 3 is not in its text; Case 3 is this project's pair). Settling: every "
        "error below 0.5 m from then on. Velocity/angle convergence: the worst of the "
        "velocity, heading and pitch errors stays within 10 % of its largest deviation from "
        "its final value (under wind the velocity error keeps a steady offset).",
        "",
        "## Metrics",
        "",
        "| experiment | run | "
        + " | ".join(name for name, _ in _COLUMNS)
        + " | vel/angle conv. s |",
        "|---|---|" + "---|" * (len(_COLUMNS) + 1),
    ]
    for o in outcomes:
        cells = [fmt(o) for _, fmt in _COLUMNS]
        conv = _fmt_s(o.state_convergence_s).removesuffix(" s")
        lines.append(f"| {o.experiment} | {o.label} | " + " | ".join(cells) + f" | {conv} |")
    lines += ["", "## The paper's claims", "", "| claim | verdict | numbers |", "|---|---|---|"]
    for c in check_claims(outcomes):
        verdict = "**holds**" if c.holds else "**does not hold**"
        lines.append(f"| {c.text} | {verdict} | {c.evidence} |")
    lines += ["", "## Figures", ""]
    for o in outcomes:
        if o.figures:
            links = ", ".join(f"[{p.stem}]({p.relative_to(out_dir).as_posix()})" for p in o.figures)
            lines.append(f"- {o.experiment}, {o.label}: {links}")
    path = out_dir / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
