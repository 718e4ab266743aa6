"""The sensing graph: who observes whom by vision (paper matrix L; docs/model.md section 9).

Edges are (observer, target) pairs of 1-based UAV ids. A valid graph is a directed acyclic
graph in which every follower reaches the leader, UAV 1, and the leader observes no one (it
follows the reference, Assumption 1). The same rules hold for ``formation.sensing`` and for
every ``[[faults.topology]]`` change (docs/faults.md).
"""

from __future__ import annotations

from swarm.core.config.errors import ScenarioError
from swarm.core.config.schema import Scenario


def check_sensing(
    edges: list[tuple[int, int]], n: int, source: str, field: str = "formation.sensing"
) -> None:
    """Refuse ``edges`` among ``n`` UAVs unless they form a valid sensing graph (see above).

    The error names ``field`` and the first problem: an id out of 1..n, a self-loop, a
    duplicate, an edge from the leader, a cycle (listed), or a UAV that cannot reach UAV 1.
    """
    first_seen: dict[tuple[int, int], int] = {}
    targets: list[list[int]] = [[] for _ in range(n + 1)]  # 1-based; index 0 unused
    for k, (obs, tgt) in enumerate(edges):
        edge = f"edge [{k}] {obs} -> {tgt}"
        for role, uid in (("observer", obs), ("target", tgt)):
            if not 1 <= uid <= n:
                raise ScenarioError(source, field, f"{edge}: {role} {uid} is not a UAV id (1..{n})")
        if obs == tgt:
            raise ScenarioError(source, field, f"{edge}: a UAV cannot observe itself (self-loop)")
        if (obs, tgt) in first_seen:
            raise ScenarioError(
                source, field, f"{edge}: duplicate of edge [{first_seen[(obs, tgt)]}]"
            )
        first_seen[(obs, tgt)] = k
        if obs == 1:
            raise ScenarioError(
                source,
                field,
                f"{edge}: the leader (UAV 1) follows the reference and observes no UAV",
            )
        targets[obs].append(tgt)
    for t in targets:
        t.sort()

    # Cycles: iterative depth-first search (formations may hold thousands of UAVs).
    state = [0] * (n + 1)  # 0 unvisited, 1 on the current path, 2 finished
    for root in range(1, n + 1):
        if state[root]:
            continue
        state[root] = 1
        path = [root]
        stack = [iter(targets[root])]
        while stack:
            nxt = next(stack[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                stack.pop()
            elif state[nxt] == 1:
                cycle = [*path[path.index(nxt) :], nxt]
                raise ScenarioError(source, field, "cycle " + " -> ".join(map(str, cycle)))
            elif state[nxt] == 0:
                state[nxt] = 1
                path.append(nxt)
                stack.append(iter(targets[nxt]))

    # Reachability: walk the edges backwards from the leader.
    observers: list[list[int]] = [[] for _ in range(n + 1)]
    for obs in range(1, n + 1):
        for tgt in targets[obs]:
            observers[tgt].append(obs)
    reached = [False] * (n + 1)
    reached[1] = True
    frontier = [1]
    while frontier:
        node = frontier.pop()
        for obs in observers[node]:
            if not reached[obs]:
                reached[obs] = True
                frontier.append(obs)
    for uid in range(2, n + 1):
        if not reached[uid]:
            detail = "" if targets[uid] else " (it observes no UAV)"
            raise ScenarioError(
                source,
                field,
                f"UAV {uid} cannot reach the leader (UAV 1) through the sensing graph{detail}",
            )


def sensing_targets(scenario: Scenario) -> list[list[int]]:
    """For each UAV index (0-based), the sorted indices of the UAVs it observes."""
    targets: list[list[int]] = [[] for _ in range(scenario.n_agents)]
    for obs, tgt in scenario.formation.sensing:
        targets[obs - 1].append(tgt - 1)
    return [sorted(t) for t in targets]
