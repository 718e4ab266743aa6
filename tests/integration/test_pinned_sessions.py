"""Pinned sessions of an open run (swarm/security/pins.py; docs/security.md, "Open runs: pinned
sessions"): the world's session admits the sessions the run started and no other.

The attacker is tests/helpers/rogue.py (zenoh and the standard library only), started as its
own process and stopped by its PID. A stock zenoh client that is told of no subscriber sends
nothing, so to test the world's own refusal (ingress) too, one test's sender is a pinned
session that is told of the world's subscriber but may not publish the key: another agent
process.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import scenario, truth_hash
from helpers.rogue import once

from swarm.core import keys
from swarm.run.launcher import Child, RunOptions, free_port, run_distributed
from swarm.run.sim import run_sim
from swarm.security.acl import access_control
from swarm.security.pins import make_pins
from swarm.transport.zenoh_bus import ZenohBus, ZenohOptions

pytestmark = pytest.mark.integration

ROGUE = Path(__file__).parents[1] / "helpers" / "rogue.py"
ATTACKS = (*once("any", 0), "impersonate", "flood")
"""Every attack the rogue has: its single messages, the impersonation and the flood."""


def _stop(process: subprocess.Popen[str]) -> str:
    if process.poll() is None:
        process.terminate()
    stdout, _ = process.communicate(timeout=30)
    return stdout


def test_a_session_the_run_did_not_start_changes_nothing(tmp_path: Path) -> None:
    """Every attack of test_rogue.py at once, again and again for the whole run, and a flood of
    5,000 messages a second, from a session with an id of its own: the pinned open run (the
    default of --no-secure) flies the unattacked flight bit for bit, ends ok, and no receiver
    saw a single forged message (no rejection anywhere: nothing reached Python)."""
    steps, run_id = 150, "pinned1"
    run_sim(scenario("paper-straight", steps=steps), out=tmp_path / "clean.mcap")
    rogue: list[subprocess.Popen[str]] = []

    def spawned(children: list[Child]) -> None:
        world = next(c for c in children if c.role == "world")
        assert "--pins" in world.argv and "--tls" not in world.argv
        endpoint = world.argv[world.argv.index("--listen") + 1]
        attacks = [a for name in ATTACKS for a in ("--attack", name)]
        argv = [sys.executable, str(ROGUE), "--connect", endpoint, "--run", run_id, "--blind"]
        rogue.append(subprocess.Popen([*argv, *attacks], stdout=subprocess.PIPE, text=True))

    flying: list[float] = []  # unix time of each step the launcher saw

    try:
        result = run_distributed(
            scenario("paper-straight", steps=steps),
            out=tmp_path / "a.mcap",
            options=RunOptions(run_id=run_id, secure=False),
            on_spawned=spawned,
            progress=lambda _step, _total: flying.append(time.time()),
        )
    finally:
        stdout = _stop(rogue[0]) if rogue else ""
    fired = {
        words[1]: float(words[3]) for words in (line.split() for line in stdout.splitlines())
        if words[:1] == ["fired"]
    }  # fmt: skip
    assert set(fired) == set(ATTACKS), stdout
    assert rogue[0].returncode == -signal.SIGTERM  # attacking still when the run was over
    # every attack was under way while the run flew (and went on until the rogue was stopped)
    assert flying and max(fired.values()) < flying[-1], (fired, flying[0], flying[-1])
    summary = result.summary
    assert result.exit_code == 0, summary.exit
    assert summary.status == "ok" and summary.complete and summary.steps == steps
    assert summary.degraded is False and summary.conflicts == []
    assert truth_hash(tmp_path / "a.mcap") == truth_hash(tmp_path / "clean.mcap")
    assert summary.rejections == [], summary.rejections
    assert summary.messages.lost == 0 and summary.seq_jumps == 0


def test_the_world_admits_only_the_pinned_sessions() -> None:
    """The world's session with a run's pinned access control (swarm/cli/roles.py builds the
    same): agent 2's process publishes its command; the rogue with an id of its own sends its
    forgery at the same key and it does not arrive; agents 3 and 4's process, which is told of
    the world's subscriber, publishes on agent 2's key and the world drops it, while its own
    agent 3's commands arrive (so it did send); and the rogue
    taking agent 2's process's id while that process is connected is refused the connection."""
    run_id, endpoint = "pinned2", f"tcp/127.0.0.1:{free_port()}"
    pins = make_pins({"agents-1-2": (1, 2), "agents-3-4": (3, 4)})
    zids = {role: pin.zid for role, pin in pins.items()}
    acl = access_control({"agents-1-2": (1, 2), "agents-3-4": (3, 4)}, run=run_id, zids=zids)
    world = ZenohOptions(mode="router", listen=(endpoint,), access_control=acl, zid=zids["world"])

    def client(role: str) -> ZenohOptions:
        return ZenohOptions(
            mode="client", connect=(endpoint,), connect_timeout_s=30.0, zid=zids[role]
        )

    got: list[bytes] = []
    lock = threading.Lock()

    def on_command(_key: str, payload: bytes) -> None:
        with lock:
            got.append(payload)

    cmd, own = keys.command(run_id, 2), keys.command(run_id, 3)
    with ZenohBus(world) as router:
        router.subscribe(keys.commands(run_id), on_command)
        with ZenohBus(client("agents-1-2")) as agent, ZenohBus(client("agents-3-4")) as other:
            # the routes to the world's subscriber: each pinned process gets a probe through
            deadline = time.monotonic() + 30.0
            while time.monotonic() < deadline:
                agent.publish(cmd, b"probe")
                other.publish(own, b"probe 3")
                time.sleep(0.05)
                with lock:
                    if b"probe" in got and b"probe 3" in got:
                        got.clear()
                        break
            else:
                pytest.fail(f"no route to the world's subscriber in 30 s: {got}")
            base = [sys.executable, str(ROGUE), "--connect", endpoint, "--run", run_id]
            stranger = subprocess.Popen(
                [*base, "--blind", "--attack", "impersonate", "--limit-s", "1.5"],
                stdout=subprocess.PIPE,
                text=True,
            )
            taker = subprocess.Popen(
                [*base, "--zid", zids["agents-1-2"], "--blind", "--limit-s", "3"],
                stdout=subprocess.PIPE,
                text=True,
            )
            try:
                for i in range(20):
                    agent.publish(cmd, b"real %d" % i)
                    other.publish(cmd, b"from agents 3-4")  # agent 2's key: dropped
                    other.publish(own, b"own %d" % i)  # its own agent 3's: admitted
                    time.sleep(0.05)
                taker_out = taker.communicate(timeout=60)[0]
                stranger_out = stranger.communicate(timeout=60)[0]
            finally:
                _stop(taker)
                _stop(stranger)
            time.sleep(0.3)
    assert "fired impersonate" in stranger_out, stranger_out
    assert taker.returncode == 3 and "refused" in taker_out, taker_out
    with lock:
        late_probes = [p for p in got if p.startswith(b"probe")]
        mine = [p for p in got if not p.startswith(b"probe")]
    assert len(late_probes) <= 2, got  # at most the last probes, still on their way
    expected = [m for i in range(20) for m in (b"real %d" % i, b"own %d" % i)]
    assert sorted(mine) == sorted(expected), got


def test_roles_refuse_pins_with_tls_and_a_bad_pins_file(tmp_path: Path) -> None:
    """``--pins`` names an open run's sessions: with ``--tls`` it is refused, and a pins file
    with a wrong field is refused naming it, before any session opens (exit 2)."""
    bad = tmp_path / "pins.json"
    bad.write_text(json.dumps({"world": {"zid": "not hex", "agents": []}}))
    base = [sys.executable, "-m", "cli", "world", "paper-straight", "--listen"]
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    both = subprocess.run(
        [*base, endpoint, "--pins", str(bad), "--tls", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert both.returncode == 2 and "--pins is for open runs" in both.stderr, both.stderr
    wrong = subprocess.run(
        [*base, endpoint, "--pins", str(bad)], capture_output=True, text=True, timeout=120
    )
    assert wrong.returncode == 2 and "'world'.zid" in wrong.stderr, wrong.stderr
