"""Communication mode: neighbours' published plans give u_j along the DMPC horizon."""

from __future__ import annotations

from pathlib import Path

import msgspec
import numpy as np

from agents.agent import AgentLogic
from swarm import config as cfg
from swarm.messages import Plan
from swarm.recorder import read_recording
from swarm.sim import run_sim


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
    assert result.summary["messages"]["published"] == result.summary["messages"]["recorded"]
    assert result.summary["metrics"]["settling_time_s"] is not None
    assert result.summary["metrics"]["formation_final_m"] < 0.5
