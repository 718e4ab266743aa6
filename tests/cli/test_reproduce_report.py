"""The checked-in docs/reproduce/report.md is the report the current code writes.

Two checks, in the test command's time budget (a full reproduce takes minutes): the report's
fingerprint (every run's resolved configuration and the claim definitions,
swarm/present/reproduce_plan.py ``fingerprint``) equals the current one, and a few of its runs,
flown again now, give exactly the row the report prints for them (docs/decisions.md, "A report
that cannot go stale"). A change of the scenarios, the claims or the flight's code fails one of
them until the report is written again.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from swarm.present.reproduce import plan, report_fingerprint, run_row
from swarm.present.reproduce_measure import RunOutcome, measure
from swarm.run.sim import run_sim

REPORT = Path(__file__).parents[2] / "docs" / "reproduce" / "report.md"
REGENERATE = "run `python -m cli reproduce paper --out docs/reproduce` and commit the report"


def _report() -> str:
    return REPORT.read_text(encoding="utf-8")


def test_report_fingerprint_is_current() -> None:
    found = re.search(r"<!-- fingerprint: ([0-9a-f]+) -->", _report())
    assert found is not None, f"{REPORT} has no fingerprint: {REGENERATE}"
    assert found[1] == report_fingerprint(plan()), (
        f"{REPORT} was written for other scenarios, seeds or claims: {REGENERATE}"
    )


# Deterministic Algorithm I on the straight flight, and one seed of the stochastic Algorithm II.
SAMPLES = [("B", "Algorithm I", 0), ("B", "Algorithm II", 1)]


@pytest.mark.parametrize(("experiment", "label", "seed"), SAMPLES)
def test_report_rows_match_a_fresh_flight(
    tmp_path: Path, experiment: str, label: str, seed: int
) -> None:
    run = next(r for r in plan() if (r.experiment, r.label, r.seed) == (experiment, label, seed))
    out = tmp_path / f"{run.stem}.mcap"
    run_sim(run.scenario, out=out)
    row = run_row(RunOutcome(run=run, mcap=out, measures=measure(out)))
    assert row in _report(), f"{REPORT} does not print this run as flown now:\n{row}\n{REGENERATE}"
