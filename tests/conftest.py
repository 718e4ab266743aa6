"""Fixtures and helpers shared by every kind of test (unit/, property/, integration/, cli/).

Tests under integration/ start real processes and zenoh sessions on loopback; they are marked
``integration`` here by folder, so ``pytest -m "not integration"`` runs the rest.
"""

from __future__ import annotations

import hashlib
import struct
from pathlib import Path

import pytest

from swarm.core import config as cfg
from swarm.core.messages import Truth
from swarm.recording.writer import read_recording


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if "integration" in Path(str(item.path)).parts:
            item.add_marker(pytest.mark.integration)


def scenario(
    name: str, *, steps: int, controller: str = "dmpc", agents: int | None = None
) -> cfg.Scenario:
    """A built-in scenario with the CLI's overrides applied (validated)."""
    return cfg.apply_overrides(
        cfg.load_scenario(name), source=name, steps=steps, controller=controller, agents=agents
    )


def truth_messages(path: Path) -> list[Truth]:
    """The recording's truth messages in step order."""
    truth = [m for _k, _t, m in read_recording(path).messages if isinstance(m, Truth)]
    return sorted(truth, key=lambda m: m.step)


def truth_hash(path: Path) -> tuple[int, str]:
    """(truth messages, SHA-256 of every step's states and applied inputs as little-endian
    doubles): equal hashes mean bit-for-bit equal trajectories."""
    h = hashlib.sha256()
    truth = truth_messages(path)
    for m in truth:
        h.update(struct.pack("<q", m.step))
        for s in m.states:
            h.update(struct.pack("<6d", *s))
        for u in m.inputs_mps2:
            h.update(struct.pack("<3d", *u))
    return len(truth), h.hexdigest()
