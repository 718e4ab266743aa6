"""`swarm reproduce paper`: every experiment run, measured from its recording, every claim
checked with its numbers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from cli import app
from swarm.present.reproduce import (
    CONTROLLERS,
    GAIN_CASES,
    check_claims,
    convergence_time_s,
    plan,
    run_all,
    write_report,
)
from swarm.run.sim import run_sim


def test_convergence_time_of_a_decay_with_an_offset() -> None:
    t = np.arange(100) * 0.1
    signal = 0.5 + 2.0 * np.exp(-t)  # deviation from the final 0.5 falls below 0.2 at ln 10
    assert convergence_time_s(signal, 0.1) == pytest.approx(2.4, abs=0.11)
    assert convergence_time_s(np.ones(10), 0.1) == 0.0
    growing = np.linspace(0.0, 1.0, 50)  # never settles: still moving at the end
    assert convergence_time_s(growing, 0.1) is None


def test_plan_covers_every_experiment() -> None:
    runs = plan(steps=10)
    assert [e for e, _l, _s in runs].count("A") == len(GAIN_CASES)
    for experiment in "BCD":
        labels = [label for e, label, _s in runs if e == experiment]
        assert len(labels) == len(CONTROLLERS)
    assert {s.time.steps for _e, _l, s in runs} == {10}
    gains = [(s.controller.backstepping.k1, s.controller.backstepping.k2) for e, _l, s in runs
             if e == "A"]  # fmt: skip
    assert gains == list(GAIN_CASES)


def test_report_numbers_come_from_the_runs(tmp_path: Path) -> None:
    outcomes = run_all(tmp_path, steps=40, figures=False)
    report = write_report(outcomes, tmp_path).read_text()
    assert len(outcomes) == len(GAIN_CASES) + 3 * len(CONTROLLERS)
    for o in outcomes:
        assert o.mcap.is_file()
        assert f"| {o.experiment} | {o.label} | {o.metrics.formation_rms_m:.3f} |" in report
    # The same scenario run again gives the same metrics: the report is reproducible.
    b2 = next(o for o in outcomes if o.experiment == "B" and o.label == "Algorithm II")
    again = run_sim(b2.scenario, out=tmp_path / "again.mcap").summary.metrics
    assert again is not None and again.iae_m_s == b2.metrics.iae_m_s
    claims = check_claims(outcomes)
    assert len(claims) == 3 + 3 * 4
    for claim in claims:  # each claim's row: its text, its own verdict, its numbers
        verdict = "**holds**" if claim.holds else "**does not hold**"
        assert f"| {claim.text} | {verdict} | {claim.evidence} |" in report


def test_cli_reproduce_writes_the_report(tmp_path: Path) -> None:
    result = CliRunner().invoke(
        app, ["reproduce", "paper", "-o", str(tmp_path), "--steps", "15", "--no-figures"]
    )
    assert result.exit_code == 0, result.output
    assert (tmp_path / "report.md").is_file()
    assert "The paper's claims" in (tmp_path / "report.md").read_text()
    bad = CliRunner().invoke(app, ["reproduce", "thesis", "-o", str(tmp_path)])
    assert bad.exit_code == 2
