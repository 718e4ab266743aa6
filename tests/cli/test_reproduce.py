"""`swarm reproduce paper`: every experiment run over seeds, measured from its recording, every
claim checked with its numbers; and each kind of claim shown to be able to fail
(docs/reproduce/report.md, swarm/present/reproduce_claims.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from cli import app
from swarm.core import config as cfg
from swarm.present.reproduce import GAIN_CASES, convergence_time_s, plan, run_row
from swarm.present.reproduce_claims import (
    check_claims,
    compare_lower,
    compare_settling,
    paired_less_p,
    solve_time_claim,
)
from swarm.present.reproduce_measure import RunMeasures, RunOutcome
from swarm.present.reproduce_plan import ALGORITHMS, PlannedRun


def test_convergence_time_of_a_decay_with_an_offset() -> None:
    t = np.arange(100) * 0.1
    signal = 0.5 + 2.0 * np.exp(-t)  # deviation from the final 0.5 falls below 0.2 at ln 10
    assert convergence_time_s(signal, 0.1) == pytest.approx(2.4, abs=0.11)
    assert convergence_time_s(np.ones(10), 0.1) == 0.0
    growing = np.linspace(0.0, 1.0, 50)  # never settles: still moving at the end
    assert convergence_time_s(growing, 0.1) is None


def test_plan_covers_every_experiment_and_seed() -> None:
    runs = plan(steps=10, seeds=5)
    assert sum(r.experiment == "A" for r in runs) == 5 * len(GAIN_CASES)
    for experiment in "BCD":
        labels = {r.label for r in runs if r.experiment == experiment}
        assert labels == {a.label for a in ALGORITHMS}
        assert sum(r.experiment == experiment for r in runs) == 5 * len(ALGORITHMS)
    assert {r.scenario.time.steps for r in runs} == {10}
    assert {r.seed for r in runs} == set(range(5))
    assert {r.scenario.seed for r in runs} == set(range(5))
    # Algorithm I is the printed eq. 31 everywhere, in experiment A too.
    one = [r for r in runs if r.label == "Algorithm I" or r.experiment == "A"]
    assert {r.scenario.controller.backstepping.law for r in one} == {"eq31"}
    assert {r.scenario.controller.kind for r in one} == {"backstepping"}
    eq25 = [r for r in runs if r.label == "Algorithm I, eq. 25"]
    assert {r.scenario.controller.backstepping.law for r in eq25} == {"eq25"}
    assert len({r.stem for r in runs}) == len(runs)
    with pytest.raises(ValueError, match="--seeds"):
        plan(seeds=0)


_SCENARIO = cfg.load_scenario("paper-straight")


def _outcome(experiment: str, label: str, seed: int, **values: float | None) -> RunOutcome:
    measures: dict[str, object] = {
        "follower_rms_m": 1.0,
        "follower_last5_m": 0.1,
        "follower_iae_m_s": 10.0,
        "follower_settling_s": 5.0,
        "state_convergence_s": 3.0,
        "control_tv": 100.0,
        "mean_cost": 10.0,
        "solve_max_ms": 1.0,
        "t_s": np.zeros(1),
        "follower_error_m": np.zeros(1),
        "input_norm_mps2": np.zeros(0),
        "cost": np.zeros(1),
    } | values
    return RunOutcome(
        run=PlannedRun(experiment, label, seed, _SCENARIO),
        mcap=Path("x.mcap"),
        measures=RunMeasures(**measures),  # type: ignore[arg-type]
    )


def _pair(two: list[float], one: list[float], name: str) -> list[RunOutcome]:
    return [_outcome("B", "Algorithm II", s, **{name: v}) for s, v in enumerate(two)] + [
        _outcome("B", "Algorithm I", s, **{name: v}) for s, v in enumerate(one)
    ]


def test_smaller_error_claim_holds_only_when_ii_is_lower_in_every_seed_of_five() -> None:
    """Paired one-sided Wilcoxon over 5 seeds: the smallest p is 1/32; one seed where II is
    worse (smallest rank) gives p = 2/32 > 0.05: the claim fails."""
    one = [1.0, 1.0, 1.0, 1.0, 1.0]

    def rms(m: RunMeasures) -> float:
        return m.follower_rms_m

    better = _pair([0.5, 0.6, 0.7, 0.8, 0.9], one, "follower_rms_m")
    holds = compare_lower("B", "w", "rms", rms, better, unit="m")
    assert holds is not None and holds.holds
    assert "p = 0.031" in holds.evidence
    once_worse = _pair([0.5, 0.6, 0.7, 0.8, 1.01], one, "follower_rms_m")
    fails = compare_lower("B", "w", "rms", rms, once_worse, unit="m")
    assert fails is not None and not fails.holds
    assert "p = 0.062" in fails.evidence
    assert paired_less_p(np.ones(5), np.ones(5)) == 1.0


def test_settling_claim_fails_when_ii_never_settles() -> None:
    never = _pair([None] * 5, [5.0] * 5, "follower_settling_s")  # type: ignore[list-item]
    claim = compare_settling("B", "w", never)
    assert claim is not None and not claim.holds
    faster = _pair([4.0] * 5, [None] * 5, "follower_settling_s")  # type: ignore[list-item]
    claim = compare_settling("B", "w", faster)
    assert claim is not None and claim.holds


def test_solve_time_claim_fails_above_ts() -> None:
    slow = [_outcome("B", "Algorithm II", s, solve_max_ms=150.0 if s == 2 else 1.0)
            for s in range(5)]  # fmt: skip
    claim = solve_time_claim("B", "w", slow, 0.1)
    assert claim is not None and not claim.holds and "150.00 ms" in claim.evidence
    fast = [_outcome("B", "Algorithm II", s) for s in range(5)]
    claim = solve_time_claim("B", "w", fast, 0.1)
    assert claim is not None and claim.holds


def test_case_claims_can_fail() -> None:
    """Equal costs: no 'great difference'; the cheapest case is not the first to settle."""
    cases = [
        _outcome("A", f"Case {i} (k1 = 1, k2 = {i})", 0, mean_cost=10.0 + i,
                 follower_settling_s=10.0 - i)
        for i in range(1, 5)
    ]  # fmt: skip
    great, trade_off, appropriate = check_claims(cases)
    assert not great.holds and "ratio 1.27" in great.evidence
    assert trade_off.holds  # the state converges at 3.0 s in every case: Case 1 first
    assert not appropriate.holds
    # No trade-off: the case whose followers settle first (Case 4) also converges first in
    # velocity and angles.
    one_best = [
        _outcome("A", f"Case {i} (k1 = 1, k2 = {i})", 0, follower_settling_s=10.0 - i,
                 state_convergence_s=5.0 - i)
        for i in range(1, 5)
    ]  # fmt: skip
    assert not check_claims(one_best)[1].holds


def test_cli_reproduce_writes_the_report(tmp_path: Path) -> None:
    result = CliRunner().invoke(
        app,
        ["reproduce", "paper", "-o", str(tmp_path), "--steps", "8", "--seeds", "1", "-j", "2"],
    )
    assert result.exit_code == 0, result.output
    report = (tmp_path / "report.md").read_text()
    assert "The paper's claims" in report
    assert report.count("| A | Case ") == 2 * len(GAIN_CASES)  # metrics and every-run tables
    for name in ("fig4-cost-of-gain-cases", "B-overlay-i-vs-ii", "D-overlay-i-vs-ii"):
        assert (tmp_path / "figures" / f"{name}.png").is_file()
    bad = CliRunner().invoke(app, ["reproduce", "thesis", "-o", str(tmp_path)])
    assert bad.exit_code == 2 and "'paper' or 'sensitivity'" in bad.output
    assert run_row  # the staleness test's row format: tests/cli/test_reproduce_report.py
