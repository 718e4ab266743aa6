"""One run split across two network namespaces joined by a veth pair (the multi-machine path).

World and recorder run in one namespace, the agents in the other; they can only reach each
other through the veth link, by explicit endpoints. The test creates and removes both
namespaces itself, and needs root and iproute2 (skipped otherwise).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from swarm.core import config as cfg
from swarm.recording.writer import read_recording
from swarm.run.sim import run_sim

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(
        os.geteuid() != 0 or shutil.which("ip") is None, reason="needs root and iproute2"
    ),
]


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True)


@pytest.fixture
def namespaces() -> Iterator[tuple[str, str, str]]:
    tag = f"{os.getpid() % 100000}"
    world_ns, agent_ns = f"swarmw{tag}", f"swarma{tag}"
    veth_w, veth_a = f"vw{tag}", f"va{tag}"
    subnet = 10 + os.getpid() % 200
    world_ip, agent_ip = f"10.213.{subnet}.1", f"10.213.{subnet}.2"
    try:
        _ip("netns", "add", world_ns)
        _ip("netns", "add", agent_ns)
        _ip("link", "add", veth_w, "type", "veth", "peer", "name", veth_a)
        _ip("link", "set", veth_w, "netns", world_ns)
        _ip("link", "set", veth_a, "netns", agent_ns)
        for ns, dev, addr in ((world_ns, veth_w, world_ip), (agent_ns, veth_a, agent_ip)):
            _ip("-n", ns, "addr", "add", f"{addr}/24", "dev", dev)
            _ip("-n", ns, "link", "set", dev, "up")
            _ip("-n", ns, "link", "set", "lo", "up")
    except (subprocess.CalledProcessError, OSError) as exc:
        for ns in (world_ns, agent_ns):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        pytest.skip(f"cannot create network namespaces here: {exc}")
    try:
        yield world_ns, agent_ns, world_ip
    finally:
        for ns in (world_ns, agent_ns):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)


def _stop(processes: list[subprocess.Popen[bytes]]) -> None:
    for sig, wait_s in ((signal.SIGINT, 2.0), (signal.SIGTERM, 1.5), (signal.SIGKILL, 1.0)):
        running = [p for p in processes if p.poll() is None]
        for p in running:
            p.send_signal(sig)
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline and any(p.poll() is None for p in running):
            time.sleep(0.05)


def test_world_and_agents_in_different_namespaces(
    tmp_path: Path, namespaces: tuple[str, str, str]
) -> None:
    world_ns, agent_ns, world_ip = namespaces
    s = cfg.apply_overrides(cfg.load_scenario("paper-straight"), source="netns", steps=40)
    config = tmp_path / "scenario.json"
    config.write_bytes(cfg.to_json(s))
    endpoint = f"tcp/{world_ip}:7447"
    out = tmp_path / "netns.mcap"
    cli = [sys.executable, "-m", "cli"]
    common = [str(config), "--run-id", "netns"]

    def start(ns: str, *args: str) -> subprocess.Popen[bytes]:
        return subprocess.Popen(
            ["ip", "netns", "exec", ns, *cli, *args],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            cwd=Path(__file__).resolve().parents[2],
        )

    processes = [
        start(world_ns, "world", *common, "--listen", endpoint, "--startup-timeout", "60"),
        start(world_ns, "record", *common, "--connect", endpoint, "--out", str(out)),
        start(
            agent_ns,
            "agent",
            *common,
            "--connect",
            endpoint,
            *[a for i in range(1, 5) for a in ("--id", str(i))],
        ),
    ]
    try:
        world, recorder, agents = processes
        assert world.wait(timeout=90) == 0, world.stderr.read().decode() if world.stderr else ""
        assert recorder.wait(timeout=30) == 0
        assert agents.wait(timeout=30) == 0
    finally:
        _stop(processes)
    sim = run_sim(s, out=tmp_path / "sim.mcap")
    rec = read_recording(out)
    truth = sorted(
        (m for k, _t, m in rec.messages if k.endswith("world/truth")), key=lambda m: m.step
    )
    assert [[list(row) for row in m.states] for m in truth] == sim.states.tolist()  # type: ignore[attr-defined]
    assert rec.metadata["run_end"]["status"] == "ok"
    assert any(k.startswith("swarm/netns/agent/4/") for k in rec.channels)
