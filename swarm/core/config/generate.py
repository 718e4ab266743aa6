"""Generated scenarios: a formation of any size, every other setting from a base scenario.

``swarm sim --agents N`` and the sweeps' ``agents`` axis use it; the layout is the choice of
docs/model.md section 9 ("generated formation"): rows of ceil(sqrt(N)) UAVs 5 m apart behind
the leader, each observing the UAV ahead of it in its column, so the sensing graph is a tree
(``swarm/core/config/sensing.py``).
"""

from __future__ import annotations

import math

import msgspec
import numpy as np

from swarm.core.config.errors import ScenarioError
from swarm.core.config.schema import Scenario, Vec3
from swarm.core.config.validate import validate

GRID_SPACING_M = 5.0
"""Spacing of :func:`generated_scenario` formations (the paper's diamond uses 5 m steps)."""


def grid_formation(n_agents: int) -> tuple[list[Vec3], list[tuple[int, int]]]:
    """Leader in front; followers in rows of width ceil(sqrt(N)) behind it (-y), 5 m apart.

    Columns are centred on the leader's x. A partial last row takes the columns nearest the
    centre, so every follower has a UAV directly ahead of it in its column (or is in the first
    row). Each follower observes that UAV; the first row observes the leader: a tree.
    """
    width = math.ceil(math.sqrt(n_agents))
    centre = (width - 1) / 2
    column_x = [(c - centre) * GRID_SPACING_M for c in range(width)]
    by_centrality = sorted(range(width), key=lambda c: (abs(c - centre), c))
    offsets: list[Vec3] = [(0.0, 0.0, 0.0)]
    sensing: list[tuple[int, int]] = []
    ahead: dict[int, int] = {}  # column -> id of the last UAV placed in it
    remaining = n_agents - 1
    row = 1
    while remaining > 0:
        columns = sorted(by_centrality[: min(width, remaining)])
        for c in columns:
            uid = len(offsets) + 1
            offsets.append((column_x[c], -GRID_SPACING_M * row, 0.0))
            sensing.append((uid, ahead.get(c, 1)))
            ahead[c] = uid
        remaining -= len(columns)
        row += 1
    return offsets, sensing


def grid_scenario(n_agents: int, base: Scenario, seed: int) -> Scenario:
    """``base`` with :func:`grid_formation`'s formation of ``n_agents`` UAVs, the seeded
    initial positions of :func:`generated_scenario`, name ``generated-N`` and ``seed``;
    not validated (the callers validate, after their other changes)."""
    offsets, sensing = grid_formation(n_agents) if n_agents >= 1 else ([], [])
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    jitter = rng.uniform(-1.5, 1.5, size=(len(offsets), 2))
    sx, sy, sz = base.reference.start_m
    positions: list[Vec3] = [
        (sx - 3.0 + dx + float(jx), sy - 3.0 + dy + float(jy), sz + dz)
        for (dx, dy, dz), (jx, jy) in zip(offsets, jitter, strict=True)
    ]
    return msgspec.structs.replace(
        base,
        name=f"generated-{n_agents}",
        description=(
            f"{n_agents} UAVs on a {GRID_SPACING_M:g} m grid behind the leader, sensing tree "
            f"along the columns, seed {seed}; other settings from {base.name}"
        ),
        seed=seed,
        formation=msgspec.structs.replace(base.formation, offsets_m=offsets, sensing=sensing),
        initial=msgspec.structs.replace(base.initial, positions_m=positions),
    )


def generated_scenario(n_agents: int, *, base: Scenario, seed: int | None = None) -> Scenario:
    """A formation of ``n_agents`` UAVs with every other setting taken from ``base``.

    Layout: see :func:`grid_formation`. Initial positions: reference start - (3, 3, 0) + d_i
    + a uniform perturbation of +-1.5 m in x and y (numpy Generator from SeedSequence(seed)),
    at the reference start's altitude. ``seed=None`` uses ``base.seed``; the result's seed is
    the one used. Deterministic for a given seed.
    """
    used_seed = base.seed if seed is None else seed
    source = f"generated-{n_agents} (from {base.name})"
    if n_agents < 1:
        raise ScenarioError(source, "formation.offsets_m", f"needs at least 1 UAV, got {n_agents}")
    if used_seed < 0:
        raise ScenarioError(source, "seed", f"must be >= 0, got {used_seed}")
    return validate(grid_scenario(n_agents, base, used_seed), source=source)
