"""The report's ``gain_smoothness`` (swarm/results/gains.py): each agent's gain total variation
and interquartile range, in ``swarm analyze`` (text and --json)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from cli import app
from swarm.core import keys
from swarm.core.messages import Telemetry
from swarm.recording.writer import read_recording
from swarm.results.accumulate import Accumulator
from swarm.results.gains import gain_rows

runner = CliRunner()


def _telemetry(agent: int, step: int, gains: list[float]) -> Telemetry:
    return Telemetry(
        publisher=f"agent/{agent}",
        step=step,
        seq=step,
        agent=agent,
        controller="dmpc",
        solve_ms=1.0,
        cost=0.0,
        gains=gains,
        error=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        u_mps2=(0.0, 0.0, 0.0),
        neighbours_seen=1,
    )


def test_total_variation_and_quartiles_of_the_first_pair() -> None:
    """Agent 2's k1 goes 1, 3, 2, 6 (TV 2 + 1 + 4 = 7), k2 stays 8 (TV 0); the later horizon
    pairs (the 100s) are not the first step's and do not count. Agent 3 reports no gains."""
    acc = Accumulator()
    for step, k1 in enumerate([1.0, 3.0, 2.0, 6.0]):
        acc.add(keys.telemetry("r", 2), step, _telemetry(2, step, [k1, 8.0, 100.0, 100.0]), 0)
        acc.add(keys.telemetry("r", 3), step, _telemetry(3, step, []), 0)
    rows = gain_rows(acc)
    assert [r.uav for r in rows] == [2]
    row = rows[0]
    assert (row.n, row.k1_tv, row.k2_tv) == (4, 7.0, 0.0)
    assert row.k1_mean_step == pytest.approx(7.0 / 3)
    assert (row.k1_q25, row.k1_q75) == tuple(np.percentile([1.0, 3.0, 2.0, 6.0], [25, 75]))
    assert (row.k2_q25, row.k2_q75) == (8.0, 8.0)


def test_analyze_reports_the_gain_smoothness_of_a_dmpc_run(tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    ran = runner.invoke(app, ["sim", "paper-straight", "--steps", "20", "--out", str(out)])
    assert ran.exit_code == 0, ran.output
    result = runner.invoke(app, ["analyze", str(out), "--json"])
    assert result.exit_code == 0, result.output
    rows = json.loads(result.stdout)["gain_smoothness"]
    assert [r["uav"] for r in rows] == [1, 2, 3, 4]
    # Recomputed from the recording's telemetry directly.
    for row in rows:
        pairs = np.array(
            [
                m.gains[:2]
                for _k, _t, m in read_recording(out).messages
                if isinstance(m, Telemetry) and m.agent == row["uav"]
            ]
        )
        tv = np.abs(np.diff(pairs, axis=0)).sum(axis=0)
        assert row["n"] == pairs.shape[0]
        assert row["k1_tv"] == pytest.approx(tv[0]) and row["k2_tv"] == pytest.approx(tv[1])
    assert any(r["k2_tv"] > 0 for r in rows)  # the ACO's gains do move
    text = runner.invoke(app, ["analyze", str(out)])
    assert text.exit_code == 0
    assert "gain smoothness per agent" in text.stdout


def test_no_gain_rows_for_the_input_search(tmp_path: Path) -> None:
    out = tmp_path / "inputs.mcap"
    args = ["sim", "paper-straight", "--steps", "5", "--out", str(out)]
    ran = runner.invoke(app, [*args, "--set", 'controller.dmpc.search="inputs"'])
    assert ran.exit_code == 0, ran.output
    result = runner.invoke(app, ["analyze", str(out), "--json"])
    assert json.loads(result.stdout)["gain_smoothness"] == []
