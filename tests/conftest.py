"""Fixtures and helpers shared by every kind of test (unit/, property/, integration/, cli/).

Tests under integration/ start real processes and zenoh sessions on loopback; they are marked
``integration`` here by folder, so ``pytest -m "not integration"`` runs the rest.
"""

from __future__ import annotations

import hashlib
import struct
import tempfile
from pathlib import Path

import pytest

from swarm.core import config as cfg
from swarm.core.messages import Truth
from swarm.recording.writer import read_recording


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if "integration" in Path(str(item.path)).parts:
            item.add_marker(pytest.mark.integration)


@pytest.fixture(autouse=True)
def _run_directories_under_pytest(
    request: pytest.FixtureRequest,
    monkeypatch: pytest.MonkeyPatch,
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    """A run's temporary directory (swarm/run/launcher.py: kept when the run fails, degrades or
    does not start) goes under pytest's own temporary root, which pytest prunes, instead of
    /tmp: also for a `swarm run` the test starts as a process (TMPDIR)."""
    if "unit" in Path(str(request.node.path)).parts:
        return
    base = tmp_path_factory.mktemp("run-dirs")
    monkeypatch.setattr(tempfile, "tempdir", str(base))
    monkeypatch.setenv("TMPDIR", str(base))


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
