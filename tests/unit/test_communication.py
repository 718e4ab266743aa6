"""Communication mode: neighbours' plans give u_j along the DMPC horizon, and a bundle is not
handled before the plans of the previous step it overtook (agents/node.py)."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import pytest

import agents.node
from agents.agent import AgentLogic
from agents.node import PLAN_WAIT_S, AgentNode
from swarm.core import config as cfg
from swarm.core import keys
from swarm.core.messages import Plan, Sensors, encode
from swarm.recording.writer import read_recording
from swarm.run.sim import run_sim
from swarm.transport.bus import InMemoryBus
from world.simulation import WorldModel


def _with_communication(name: str = "paper-straight") -> cfg.Scenario:
    s = cfg.load_scenario(name)
    controller = msgspec.structs.replace(s.controller, communication=True)
    return cfg.validate(msgspec.structs.replace(s, controller=controller), source=name)


def _plan(step: int, inputs: list[tuple[float, float, float]]) -> Plan:
    return Plan(publisher="agent/1", step=step, seq=0, agent=1, inputs_mps2=inputs)


def test_plan_inputs_are_shifted_to_the_current_step_and_held() -> None:
    logic = AgentLogic(_with_communication(), 2)
    held = np.array([9.0, 9.0, 9.0])
    plan = _plan(8, [(float(i), 0.0, 0.0) for i in range(5)])
    shifted = logic._plan_inputs(plan, 10, held)
    assert shifted[:, 0].tolist() == [2.0, 3.0, 4.0, 4.0, 4.0]
    # A plan made at or after the current step is not used: the result must not depend on
    # whether the neighbour's newest plan arrived before this bundle.
    assert np.array_equal(
        logic._plan_inputs(_plan(10, [(1.0, 1.0, 1.0)] * 5), 10, held), np.tile(held, (5, 1))
    )
    assert np.array_equal(logic._plan_inputs(None, 10, held), np.tile(held, (5, 1)))


def test_communication_run_publishes_plans_and_converges(tmp_path: Path) -> None:
    s = _with_communication()
    out = tmp_path / "comm.mcap"
    result = run_sim(s, out=out)
    rec = read_recording(out)
    plan_keys = {key for key in rec.channels if key.endswith("/plan")}
    assert plan_keys == {f"swarm/sim/agent/{i}/plan" for i in range(1, 5)}
    plans = [m for key, _t, m in rec.messages if key.endswith("/plan")]
    assert len(plans) == 4 * s.time.steps
    assert all(len(p.inputs_mps2) == s.controller.dmpc.horizon for p in plans)  # type: ignore[attr-defined]
    assert result.summary.messages.published == result.summary.messages.recorded
    assert result.summary.metrics.settling_time_s is not None
    assert result.summary.metrics.formation_final_m < 0.5


def _node_and_bundle(scenario: cfg.Scenario, step: int) -> tuple[Any, Any, list[int]]:
    """Agent 2's node (inline, as in the zenoh runtime) and its bundle made at ``step``."""
    bus = InMemoryBus()
    node = AgentNode(bus, run_id="t", scenario=scenario, agent=2, inline=True)
    node._last_step = step - 1  # it acted on the steps before: this bundle is the next one
    used: list[int] = []
    solve = node.logic.step

    def spy(sensors: Sensors, plans: Any = None) -> Any:
        used.append(plans[1].step if plans and 1 in plans else -1)
        return solve(sensors, plans)

    node.logic.step = spy  # type: ignore[method-assign]
    bundle = WorldModel(scenario).sensor_bundles()[1]
    bundle = msgspec.structs.replace(bundle, step=step, t_s=step * scenario.time.ts_s)
    return node, bundle, used


def _send_plan(node: Any, step: int) -> None:
    node._on_message(keys.plan("t", 1), encode(_plan(step, [(0.1 * step, 0.0, 0.0)] * 5)))


def test_a_bundle_waits_for_the_plan_of_the_previous_step_still_on_its_way(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """zenoh hands plans and bundles over on different threads: a bundle handled before the
    neighbour's plan of the previous step (sent before it) waits for that plan."""
    monkeypatch.setattr(agents.node, "PLAN_WAIT_S", 60.0)  # no timeout in this test
    s = _with_communication()
    node, bundle, used = _node_and_bundle(s, 2)
    _send_plan(node, 0)  # the neighbour sent one for step 0: one for step 1 is expected
    worker = threading.Thread(target=node._on_message, args=(keys.sensors("t", 2), encode(bundle)))
    worker.start()
    time.sleep(0.05)
    assert worker.is_alive() and used == []  # waiting
    _send_plan(node, 1)
    worker.join(timeout=5)
    assert not worker.is_alive() and used == [1]


def test_a_neighbour_that_stops_sending_costs_one_bounded_wait() -> None:
    s = _with_communication()
    node, bundle, used = _node_and_bundle(s, 2)
    waits: list[float | None] = []
    wait_for = node._inline_lock.wait_for

    def counted(predicate: Any, timeout: float | None = None) -> bool:
        waits.append(timeout)
        return wait_for(predicate, 0.01)  # the outcome of the full wait, without its time

    node._inline_lock.wait_for = counted  # type: ignore[method-assign]
    _send_plan(node, 0)
    node._on_message(keys.sensors("t", 2), encode(bundle))
    assert waits == [PLAN_WAIT_S] and used == [0]  # one bounded wait, then on without it
    # Now not expected any more (its newest plan is older than the step before last).
    later = msgspec.structs.replace(bundle, step=3, t_s=3 * s.time.ts_s)
    node._on_message(keys.sensors("t", 2), encode(later))
    assert waits == [PLAN_WAIT_S] and used == [0, 0]


def test_every_plan_that_gets_through_is_recorded_even_late_and_out_of_order() -> None:
    """plan_use = "record": plans released together by a jittery link, or after a newer one
    (reordering), each give their step's applied input; only the newest is the plan store's."""
    s = cfg.set_fields(_with_communication(), {"controller.plan_use": "record"}, source="test")
    node = AgentNode(InMemoryBus(), run_id="t", scenario=s, agent=2)
    for step in (3, 4, 2):
        node._store_plan(_plan(step, [(float(step), 0.0, 0.0)] * 5))
    record = node.logic._records[1]  # type: ignore[index]
    assert {q: u[0] for q, u in record.applied.items()} == {2: 2.0, 3: 3.0, 4: 4.0}
    assert [p.step for p in node._plans[1]] == [3, 4]
