"""The in-process runner: what it records, and that a failing run still leaves a valid file."""

from __future__ import annotations

from pathlib import Path

import pytest

from agents.node import AgentNode
from swarm.core import config as cfg
from swarm.recording.writer import read_recording
from swarm.run.sim import run_sim


def test_every_published_message_is_recorded_in_step_order(tmp_path: Path) -> None:
    s = cfg.apply_overrides(cfg.load_scenario(None), source="default", steps=12)
    out = tmp_path / "r.mcap"
    result = run_sim(s, out=out)
    rec = read_recording(out)
    assert len(rec.messages) == result.summary.messages.published
    truth_steps = [m.step for key, _t, m in rec.messages if key.endswith("world/truth")]
    assert truth_steps == list(range(13))  # steps 0..K
    clock = [m for key, _t, m in rec.messages if key.endswith("world/clock")]
    assert clock[-1].state == "done"  # type: ignore[attr-defined]
    # Per-publisher sequence numbers: 0, 1, 2, ... with no gap or repeat.
    by_publisher: dict[str, list[int]] = {}
    for _key, _t, m in rec.messages:
        by_publisher.setdefault(m.publisher, []).append(m.seq)
    for publisher, seqs in by_publisher.items():
        assert seqs == list(range(len(seqs))), publisher
    # Log times are the simulated time of the message's step.
    for key, t_ns, m in rec.messages:
        if key.endswith("world/truth"):
            assert t_ns == round(m.step * 0.1 * 1e9)


def test_a_crash_mid_run_still_finalises_the_recording(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    s = cfg.apply_overrides(cfg.load_scenario(None), source="default", steps=20)
    original = AgentNode._handle
    calls = {"n": 0}

    def failing(self: AgentNode, key: str, payload: bytes) -> None:
        calls["n"] += 1
        if calls["n"] == 30:
            raise RuntimeError("solver exploded")
        original(self, key, payload)

    monkeypatch.setattr(AgentNode, "_handle", failing)
    out = tmp_path / "crash.mcap"
    with pytest.raises(RuntimeError, match="solver exploded"):
        run_sim(s, out=out)
    rec = read_recording(out)
    assert rec.metadata["run_end"]["status"] == "failed"
    assert "solver exploded" in rec.metadata["run_end"]["error"]
    clock = [m for key, _t, m in rec.messages if key.endswith("world/clock")]
    assert clock[-1].state == "failed"  # type: ignore[attr-defined]
    assert rec.config_json is not None
