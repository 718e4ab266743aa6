"""The typed run summary (swarm/results/summary.py) and its degraded rule
(swarm/results/accumulate.py, ``DEGRADING_EVENTS``)."""

from __future__ import annotations

from pathlib import Path

import msgspec
import pytest
from conftest import strict_json_loads

from swarm.core import config as cfg
from swarm.core.messages import Event
from swarm.results.accumulate import DEGRADING_EVENTS, Accumulator
from swarm.results.strict_json import dumps
from swarm.results.summary import RunSummary, command_timing, summarise
from swarm.run.sim import run_sim


def _scenario(steps: int = 12) -> cfg.Scenario:
    return cfg.apply_overrides(
        cfg.load_scenario("paper-straight"),
        source="test",
        steps=steps,
        controller="backstepping",
    )


def test_a_missing_recording_is_a_summary_without_metrics_in_strict_json(tmp_path: Path) -> None:
    summary = summarise(_scenario(), out=tmp_path / "none.mcap", wall_time_s=1.5, launched_ns=0)
    assert summary.metrics is None and summary.steps == 0
    assert summary.status is not None and summary.status.startswith("no recording (")
    assert "FileNotFoundError" in summary.status
    data = strict_json_loads(dumps(summary))
    assert set(data) == set(RunSummary.__struct_fields__)  # every key, null where missing
    assert data["metrics"] is None and data["complete"] is None
    assert data["messages"] == {"published": 0, "recorded": 0, "lost": 0, "duplicated": 0}


def test_the_streaming_summary_of_a_sim_recording_equals_the_sim_summary(tmp_path: Path) -> None:
    out = tmp_path / "sim.mcap"
    sim = run_sim(_scenario(), out=out).summary
    again = summarise(_scenario(), out=out, wall_time_s=0.0, launched_ns=0)
    assert sim.metrics is not None and again.metrics == sim.metrics
    assert again.steps == sim.steps == 12
    assert (again.messages.published, again.messages.recorded) == (
        sim.messages.published,
        sim.messages.recorded,
    )
    assert (again.messages.lost, again.messages.duplicated) == (0, 0)
    assert again.complete is True and again.status == "ok" and again.warnings == []
    assert again.degraded is False and again.lost_agents == []
    # The typed summary round-trips through its own JSON.
    assert msgspec.json.decode(dumps(again), type=RunSummary) == again


def _event(kind: str, source: str, seq: int) -> Event:
    return Event(publisher="world", step=3, seq=seq, t_s=0.3, kind=kind, detail="", source=source)


@pytest.mark.parametrize(
    ("kinds", "degraded"),
    [((), False), (("fault_kill", "fault_restart"), False), (("agent_lost",), True)],
)
def test_degraded_is_an_event_of_the_degrading_kinds(
    kinds: tuple[str, ...], degraded: bool
) -> None:
    acc = Accumulator()
    for seq, kind in enumerate(kinds):
        acc.add("swarm/r/events", seq, _event(kind, "swarm/r/alive/agent/2/0", seq), 10)
    assert acc.degraded() is degraded
    assert acc.degraded() == any(k in DEGRADING_EVENTS for k in kinds)
    assert acc.lost_agents() == ([2] if degraded else [])


def _counted(kind: str, agent: int, count: int, seq: int, publisher: str = "world") -> Event:
    source = f"swarm/r/agent/{agent}/cmd"
    return Event(
        publisher=publisher, step=9, seq=seq, t_s=0.9, kind=kind, detail="", source=source,
        count=count,
    )  # fmt: skip


def test_late_and_missing_commands_are_counted_per_agent_and_only_lockstep_misses_degrade() -> None:
    """The world's end-of-run counts (docs/protocol.md, "A late, missing or bad command"):
    per agent in the summary; a realtime run's late or missing commands do not degrade it, a
    lockstep step without a live agent's command does; a forged count from another publisher
    is ignored."""
    acc = Accumulator()
    acc.add("swarm/r/events", 0, _counted("commands_late", 2, 7, 0), 10)
    acc.add("swarm/r/events", 1, _counted("commands_missing", 2, 3, 1), 10)
    acc.add("swarm/r/events", 2, _counted("commands_missing", 4, 1, 2), 10)
    acc.add("swarm/r/events", 3, _counted("commands_late", 3, 99, 3, publisher="agent-3"), 10)
    assert [(c.agent, c.late, c.missing) for c in command_timing(acc)] == [(2, 7, 3), (4, 0, 1)]
    assert acc.degraded() is False  # realtime: measured, not a failure
    acc.add("swarm/r/events", 4, _event("command_missing", "", 4), 10)
    assert acc.degraded() is True  # lockstep: an agent that did not answer could not act
