"""``swarm reproduce paper``: the paper's section IV, run over seeds, measured, plotted and
checked (docs/model.md section 10; the report: docs/reproduce/report.md).

The runs are :func:`swarm.present.reproduce_plan.plan` (experiments A-D, each run for K seeds),
flown in parallel in-process lockstep runs by the sweep runner (:func:`swarm.run.sweep.run_sweep`:
a process pool, resumable, stopped cleanly on Ctrl-C), each recording measured
(:mod:`swarm.present.reproduce_measure`), the claims checked over seeds
(:mod:`swarm.present.reproduce_claims`) and the report's figures drawn
(:mod:`swarm.present.reproduce_figures`). Nothing in the report is typed in by hand: each number
comes from a recording. The report carries the fingerprint of its inputs and one row per run
(the deterministic numbers), which tests/cli/test_reproduce_report.py compares with the
current code (docs/decisions.md, "A report that cannot go stale").
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from swarm.present.reproduce_claims import ALPHA, check_claims, mean_sd
from swarm.present.reproduce_figures import report_figures
from swarm.present.reproduce_measure import RunOutcome, convergence_time_s, measure
from swarm.present.reproduce_plan import (
    DEFAULT_SEEDS,
    FLIGHTS,
    GAIN_CASES,
    PlannedRun,
    fingerprint,
    plan,
)

__all__ = [
    "GAIN_CASES",
    "RunOutcome",
    "check_claims",
    "convergence_time_s",
    "plan",
    "report_fingerprint",
    "run_all",
    "run_row",
    "write_report",
]

Progress = Callable[[str, int, int], None]
"""Called with (what has finished, runs done, runs in all)."""

CLAIMS_SOURCE = Path(__file__).with_name("reproduce_claims.py")


def report_fingerprint(runs: list[PlannedRun]) -> str:
    """The fingerprint a report of ``runs`` carries (:func:`reproduce_plan.fingerprint`)."""
    return fingerprint(runs, CLAIMS_SOURCE)


def fly(
    runs: Sequence[PlannedRun],
    out_dir: Path,
    *,
    jobs: int = 2,
    progress: Progress | None = None,
) -> list[RunOutcome]:
    """Fly ``runs`` ``jobs`` at a time (recordings and records in ``out_dir/runs``; a run whose
    record matches its configuration is not flown again) and measure each recording."""
    from swarm.run import sweep as sw

    runs_dir = out_dir / "runs"
    specs = tuple(
        sw.RunSpec(
            name=r.stem,
            params=(),
            seed=r.seed,
            scenario=r.scenario,
            config_sha256=sw.config_hash(r.scenario),
            mcap=runs_dir / f"{r.stem}.mcap",
            record=runs_dir / f"{r.stem}.json",
        )
        for r in runs
    )
    sweep_plan = sw.SweepPlan(
        source="reproduce",
        base=runs[0].scenario,
        axes=(),
        seeds=tuple(sorted({r.seed for r in runs})),
        out_dir=out_dir,
        runs=specs,
    )
    finished = 0

    def on_record(record: dict[str, object]) -> None:
        nonlocal finished
        finished += 1
        if progress is not None:
            progress(str(record["name"]), finished, len(specs))

    def on_start(skipped: int, total: int) -> None:
        nonlocal finished
        finished = skipped
        if progress is not None:
            progress("resumed" if skipped else "started", skipped, total)

    outcome = sw.run_sweep(
        sweep_plan,
        jobs=jobs,
        on_start=on_start,
        on_record=on_record,
    )
    failed = [r for r in outcome.records if r.get("status") != "ok"]
    if failed:
        raise RuntimeError(
            "runs failed: " + "; ".join(f"{r['name']}: {r.get('error')}" for r in failed)
        )
    return [
        RunOutcome(run=r, mcap=s.mcap, measures=measure(s.mcap))
        for r, s in zip(runs, specs, strict=True)
    ]


def run_all(
    out_dir: Path,
    *,
    steps: int | None = None,
    seeds: int = DEFAULT_SEEDS,
    jobs: int = 2,
    progress: Progress | None = None,
) -> list[RunOutcome]:
    """Every run of :func:`plan` into ``out_dir/runs``, measured."""
    return fly(plan(steps, seeds), out_dir, jobs=jobs, progress=progress)


def _fmt_s(value: float | None) -> str:
    return "never" if value is None else f"{value:.1f}"


RUN_COLUMNS: tuple[tuple[str, Callable[[RunOutcome], str]], ...] = (
    ("followers' RMS m", lambda o: f"{o.measures.follower_rms_m:.3f}"),
    ("last 5 s m", lambda o: f"{o.measures.follower_last5_m:.3f}"),
    ("followers' IAE m s", lambda o: f"{o.measures.follower_iae_m_s:.2f}"),
    ("settling s", lambda o: _fmt_s(o.measures.follower_settling_s)),
    ("vel/angle conv. s", lambda o: _fmt_s(o.measures.state_convergence_s)),
    ("control TV", lambda o: f"{o.measures.control_tv:.1f}"),
    ("mean cost", lambda o: f"{o.measures.mean_cost:.2f}"),
)
"""The deterministic numbers of one run (no wall times): the report's per-run table."""


def run_row(o: RunOutcome) -> str:
    """One run's row of the report's table of every run (compared by the staleness test)."""
    return (
        f"| {o.experiment} | {o.label} | {o.seed} | "
        + " | ".join(fmt(o) for _, fmt in RUN_COLUMNS)
        + " |"
    )


def _groups(outcomes: Sequence[RunOutcome]) -> list[tuple[str, str, list[RunOutcome]]]:
    keys: list[tuple[str, str]] = []
    for o in outcomes:
        if (o.experiment, o.label) not in keys:
            keys.append((o.experiment, o.label))
    return [
        (e, lab, [o for o in outcomes if (o.experiment, o.label) == (e, lab)]) for e, lab in keys
    ]


def _summary_row(experiment: str, label: str, runs: list[RunOutcome]) -> str:
    def values(get: Callable[[RunOutcome], float]) -> np.ndarray:
        return np.array([get(o) for o in runs], dtype=np.float64)

    settle = [o.measures.follower_settling_s for o in runs]
    done = np.array([s for s in settle if s is not None])
    settle_text = (
        f"{mean_sd(done, 1)} ({done.size}/{len(runs)})" if done.size else f"never (0/{len(runs)})"
    )
    cells = [
        mean_sd(values(lambda o: o.measures.follower_rms_m)),
        mean_sd(values(lambda o: o.measures.follower_last5_m)),
        mean_sd(values(lambda o: o.measures.follower_iae_m_s), 1),
        settle_text,
        mean_sd(values(lambda o: o.measures.control_tv), 0),
        mean_sd(values(lambda o: o.measures.mean_cost), 2),
        f"{values(lambda o: o.measures.solve_max_ms).max():.2f}",
    ]
    return f"| {experiment} | {label} | " + " | ".join(cells) + " |"


def _settling_lines(outcomes: Sequence[RunOutcome]) -> list[str]:
    """Per experiment: the controllers whose followers settle in every seed, in some, in none."""
    lines = []
    for experiment, _name, title in FLIGHTS:
        groups = [(lab, rs) for e, lab, rs in _groups(outcomes) if e == experiment]
        if not groups:
            continue
        horizon_s = groups[0][1][0].run.scenario.time.steps * groups[0][1][0].run.scenario.time.ts_s
        kinds: dict[str, list[str]] = {"every": [], "some": [], "no": []}
        for label, runs in groups:
            settled = sum(o.measures.follower_settling_s is not None for o in runs)
            kinds["every" if settled == len(runs) else "some" if settled else "no"].append(label)
        lines.append(
            f"- {experiment} ({title}, {horizon_s:g} s): followers settle below 0.5 m in every "
            f"seed: {', '.join(kinds['every']) or 'none'}; in some seeds: "
            f"{', '.join(kinds['some']) or 'none'}; in no seed: {', '.join(kinds['no']) or 'none'}."
        )
    return lines


def _deterministic_labels(outcomes: Sequence[RunOutcome]) -> tuple[list[str], list[str]]:
    """Labels whose runs gave the same numbers for every seed, and the others."""
    same: list[str] = []
    differ: list[str] = []
    for experiment, label, runs in _groups(outcomes):
        rows = {run_row(o).split(" | ", 3)[3] for o in runs}
        (same if len(rows) == 1 else differ).append(f"{experiment} {label}")
    return same, differ


def write_report(
    outcomes: Sequence[RunOutcome],
    out_dir: Path,
    *,
    wall_time_s: float | None = None,
    jobs: int | None = None,
) -> Path:
    """``out_dir/report.md`` and its figures (``out_dir/figures``)."""
    runs = [o.run for o in outcomes]
    seeds = sorted({o.seed for o in outcomes})
    figures = report_figures(outcomes, out_dir / "figures")
    same, differ = _deterministic_labels(outcomes)
    p_min = 0.5 ** len(seeds)
    timing = (
        f" in {wall_time_s:.0f} s ({jobs} runs in parallel, on a 2-core machine shared with other "
        "work: solve times and the wall time depend on it)"
        if wall_time_s is not None
        else ""
    )
    lines = [
        "# The paper's section IV, reproduced",
        "",
        f"<!-- fingerprint: {report_fingerprint(runs)} -->",
        "Written by `python -m cli reproduce paper --out docs/reproduce` (`swarm reproduce paper`) "
        f"on {_dt.datetime.now(_dt.UTC).isoformat(timespec='seconds')}{timing}: "
        f"{len(outcomes)} in-process lockstep runs, seeds {seeds[0]}..{seeds[-1]} of every run. "
        "Every number below comes from the recordings; only the solve times depend on the "
        "machine. Fingerprint of the inputs (every run's resolved configuration and the claim "
        f"definitions): `{report_fingerprint(runs)}`; tests/cli/test_reproduce_report.py fails "
        "when it, or the numbers of a re-flown run, differ from this file.",
        "",
        "## What is run",
        "",
        "- **Algorithm I** is the paper's literal Algorithm I: only the printed eq. 31 as the "
        'input (`controller.backstepping.law = "eq31"`). **Algorithm I, eq. 25** is the full '
        "backstepping law of eq. 25 (the project's default for `backstepping`), the stronger "
        "baseline. **Algorithm II** is the DMPC with ACO, whose prediction uses eq. 25. "
        "docs/model.md section 6 gives both laws.",
        "- A: Algorithm I on paper-straight with four (k1, k2) cases (Table 3 is not in the "
        "paper's text; Case 3 is this project's pair). B: paper-straight, C: paper-turn, D: "
        "paper-8, each with the four controllers.",
        "- paper-8 flies at the paper's 6 m/s with input limits a_max = da_max = 10 m/s^2 per "
        "axis, **which the paper does not print** (docs/model.md section 9; the sensitivity "
        "study of a_max x da_max x speed: docs/reproduce/sensitivity.md). The 4-UAV "
        "scenarios keep 5 m/s^2.",
        "- What the seed changes: in these scenarios only the ACO's draws (no sensor noise, "
        "the paper's deterministic wind). Runs with the same numbers in every seed: "
        + (", ".join(same) if same else "none")
        + "; runs that vary with the seed: "
        + (", ".join(differ) if differ else "none")
        + ".",
        "- Errors are the followers' (UAVs 2..N): formation error |p_i - p_1 - d_i| as RMS over "
        "the run and over the last 5 s, its IAE (the second metric), and settling (every "
        "follower below 0.5 m from then on). Velocity/angle convergence: the worst velocity, "
        "heading and pitch error enters and stays within 10 % of its largest deviation from its "
        "final value.",
        f"- Statistics: mean ± sample standard deviation over the {len(seeds)} seeds. "
        '"II better than I": paired one-sided Wilcoxon signed-rank test over seeds, holds '
        f"when II's mean is lower and p < {ALPHA}; settling: the sign test. With "
        f"{len(seeds)} seeds the smallest achievable p is {p_min:.3f}, so a claim holds only if "
        'II is better in (almost) every seed (docs/decisions.md, "Claims over seeds").',
        "",
        "## Metrics, mean ± sd over seeds",
        "",
        "| experiment | run | followers' RMS m | last 5 s m | followers' IAE m s | "
        "settling s (seeds settled) | control TV | mean cost | largest solve ms |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    lines += [_summary_row(e, lab, rs) for e, lab, rs in _groups(outcomes)]
    lines += ["", "## Which controllers settle", ""]
    lines += _settling_lines(outcomes)
    lines += [
        "",
        "Why the literal Algorithm I settles slowly or not at all: eq. 31 drops the virtual "
        "control's k1 k2 J^-1 e1 (docs/model.md sections 6 and 12.18), so the along-track "
        "position error is fed back with gain 1 instead of 1 + k1 k2, and that channel's modes "
        "solve lambda^2 + (k1 + k2) lambda + 1 = 0: for k1 + k2 >> 2 one pole is near "
        "-1 / (k1 + k2), a time constant of k1 + k2 seconds. Table 4 starts UAVs 2, 5 and 8 "
        "ahead of their slots, an along-track error the follower must remove by slowing down.",
    ]
    lines += [
        "",
        "## The paper's claims",
        "",
        "| exp. | the paper says | test | numbers | verdict |",
        "|---|---|---|---|---|",
    ]
    for c in check_claims(outcomes, ts_s=outcomes[0].run.scenario.time.ts_s):
        verdict = "**holds**" if c.holds else "**does not hold**"
        lines.append(f"| {c.experiment} | {c.wording} | {c.test} | {c.evidence} | {verdict} |")
    lines += ["", "## Figures", ""]
    for path in figures:
        rel = path.relative_to(out_dir).as_posix()
        lines.append(f"![{path.stem}]({rel})")
        lines.append("")
    lines += [
        "## Every run",
        "",
        "| experiment | run | seed | " + " | ".join(name for name, _ in RUN_COLUMNS) + " |",
        "|---|---|---|" + "---|" * len(RUN_COLUMNS),
    ]
    lines += [run_row(o) for o in outcomes]
    path = out_dir / "report.md"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
