"""Recorded controller problem instances: every TrackingProblem an agent solved in a real run.

The benchmarks time and audit the controllers on the problems the closed loop really poses, not
on synthetic ones. :func:`fly` runs a scenario in-process exactly as ``swarm.run.sim.run_sim`` does
(the same :class:`~world.simulation.WorldModel` and :class:`~agents.agent.AgentLogic`, in
lockstep: sensors of step k, every agent's step, integrate to k + 1) but without the bus, the
recorder or the metrics; the trajectory is bit-for-bit the one ``run_sim`` produces (the test
``tests/integration/test_benchmarks_smoke.py`` checks it). :func:`record` puts a
:class:`RecordingController`
in front of each agent's controller (``AgentLogic.controller`` is a public attribute; no code is
patched) and keeps every problem with the result the controller returned in closed loop.

The paper's three built-in scenarios at 150 steps give (4 + 4 + 8) x 150 = 2400 instances.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from agents.agent import AgentLogic
from agents.interface import Controller, ControlResult
from agents.prediction import TrackingProblem
from swarm.core import config as cfg
from swarm.core.frames import FloatArray
from world.simulation import WorldModel

PAPER_SCENARIOS = ("paper-straight", "paper-turn", "paper-8")
"""The built-in scenarios the benchmarks draw their instances from."""

SAMPLE_SEED = 2024
"""Seed of the deterministic subsampling of :func:`sample`."""

T = TypeVar("T")


@dataclass(frozen=True)
class RecordedProblem:
    """One agent's problem at one step of a recorded run, with its closed-loop answer."""

    scenario: cfg.Scenario  # the scenario as run (controller override applied)
    agent: int  # 1-based UAV id
    step: int  # control period k
    problem: TrackingProblem
    result: ControlResult  # what the agent's (warm-started) controller returned at step k


class RecordingController:
    """A :class:`~agents.controllers.Controller` that forwards to ``inner`` and keeps every call.

    ``calls`` holds (problem, result) in call order; the caller drains it.
    """

    def __init__(self, inner: Controller) -> None:
        self.inner = inner
        self.name = inner.name
        self.calls: list[tuple[TrackingProblem, ControlResult]] = []

    def solve(self, problem: TrackingProblem) -> ControlResult:
        result = self.inner.solve(problem)
        self.calls.append((problem, result))
        return result


AgentsHook = Callable[[list[AgentLogic]], None]
"""Called once with the agents, after they are built and before step 0."""

StepObserver = Callable[[int, list[AgentLogic]], None]
"""Called after every agent has handled step k: (k, agents)."""


def fly(
    scenario: cfg.Scenario,
    *,
    prepare: AgentsHook | None = None,
    observe: StepObserver | None = None,
) -> FloatArray:
    """Run ``scenario`` closed loop in-process; returns the true states (K + 1, N, 6).

    ``prepare`` may replace the agents' controllers before the first step; ``observe`` is called
    after each step. No bus and no recorder: in-process every command arrives, so the world's
    missing-command policy never acts, and the messages' float round trips are exact, so this
    is the loop of ``swarm.run.sim.run_sim`` minus its I/O.
    """
    world = WorldModel(scenario)
    agents = [AgentLogic(scenario, agent) for agent in range(1, scenario.n_agents + 1)]
    if prepare is not None:
        prepare(agents)
    states = [world.x.copy()]
    for k in range(scenario.time.steps):
        bundles = world.sensor_bundles()
        commands = np.array(
            [logic.step(bundle).u_mps2 for logic, bundle in zip(agents, bundles, strict=True)]
        )
        if observe is not None:
            observe(k, agents)
        world.advance(commands)
        states.append(world.x.copy())
    return np.stack(states)


def scenario_for(name: str, *, controller: str, steps: int | None = None) -> cfg.Scenario:
    """A built-in scenario with the controller (and optionally the step count) overridden."""
    return cfg.apply_overrides(
        cfg.load_scenario(name), source=name, controller=controller, steps=steps
    )


def sample(items: Sequence[T], count: int | None, *, seed: int = SAMPLE_SEED) -> list[T]:
    """A deterministic subsample of ``count`` items in their original order (all if None)."""
    if count is None or count >= len(items):
        return list(items)
    chosen = np.sort(np.random.default_rng(seed).choice(len(items), size=count, replace=False))
    return [items[int(i)] for i in chosen]


def record_scenario(scenario: cfg.Scenario) -> list[RecordedProblem]:
    """Every problem the agents of ``scenario`` hand to their controllers, by step then agent."""
    recorded: list[RecordedProblem] = []
    spies: list[RecordingController] = []

    def prepare(agents: list[AgentLogic]) -> None:
        for logic in agents:
            builtin = logic.controller  # a built-in on the API (agents/builtin_controllers.py)
            spy = RecordingController(builtin.solver)  # type: ignore[attr-defined]
            builtin.solver = spy  # type: ignore[attr-defined]
            spies.append(spy)

    def observe(k: int, agents: list[AgentLogic]) -> None:
        for logic, spy in zip(agents, spies, strict=True):
            for problem, result in spy.calls:
                recorded.append(RecordedProblem(scenario, logic.agent, k, problem, result))
            spy.calls.clear()

    fly(scenario, prepare=prepare, observe=observe)
    return recorded


def record(
    scenario_names: Iterable[str],
    *,
    controller: str = "dmpc",
    steps: int | None = None,
    max_per_scenario: int | None = None,
    progress: bool = False,
) -> list[RecordedProblem]:
    """Run each named built-in scenario with ``controller``; keep every problem handed to it.

    All steps are always run (the closed loop, and the ACO's warm start, depend on every step);
    ``max_per_scenario`` then keeps a deterministic sample of each scenario's instances.
    ``steps`` overrides the scenarios' step count. ``progress`` reports each scenario on stderr.
    Instances are ordered by scenario (as named), then step, then agent.
    """
    recorded: list[RecordedProblem] = []
    for name in scenario_names:
        own = record_scenario(scenario_for(name, controller=controller, steps=steps))
        recorded.extend(sample(own, max_per_scenario))
        if progress:
            print(f"recorded {name} ({controller}): {len(own)} problems", file=sys.stderr)
    return recorded


def record_problems(
    scenario_names: Iterable[str],
    *,
    controller: str = "dmpc",
    max_per_scenario: int | None = None,
) -> list[TrackingProblem]:
    """The problems of :func:`record`, without their context."""
    return [
        r.problem
        for r in record(scenario_names, controller=controller, max_per_scenario=max_per_scenario)
    ]


def progress_printer(label: str, total: int) -> Callable[[int], None]:
    """A progress callback for long loops, on stderr: ``label: done/total``.

    On a terminal one line is rewritten about every 2 %; otherwise a line is printed at each
    quarter.
    """
    tty = sys.stderr.isatty()
    every = max(total // (50 if tty else 4), 1)

    def report(done: int) -> None:
        if done % every and done != total:
            return
        end = "\n" if (done == total or not tty) else ""
        print(f"\r{label}: {done}/{total}", end=end, file=sys.stderr, flush=True)

    return report
