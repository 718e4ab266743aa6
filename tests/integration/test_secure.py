"""Secure runs on real processes and real zenoh over loopback (docs/security.md): a secure
lockstep run records the plain run's truth bit for bit, a process without a certificate cannot
join, and one with agent 2's certificate cannot publish on agent 1's or the world's keys, nor
hear them - the flight and the metrics stay those of the unattacked run. One secure run, attacked
while it flies (the ``attacked`` fixture), carries both claims: the attacks are refused, so it is
the secure run that must equal the plain one (tests/README.md, "Suite time")."""

from __future__ import annotations

import ast
import contextlib
import json
import subprocess
import sys
import threading
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import msgspec
import pytest
from conftest import scenario, truth_hash

from swarm.core import keys
from swarm.core.messages import Clock, Command, Truth, encode
from swarm.recording.writer import read_recording
from swarm.run.launcher import Child, RunOptions, RunResult, run_distributed

pytestmark = pytest.mark.integration

INJECTOR = Path(__file__).resolve().parents[1] / "helpers" / "rogue_injector.py"
STEPS = 80
"""Long enough (a second or two of lockstep) for the injectors, started with the run's
processes, to be connected while it flies."""


def _run(
    out: Path, *, secure: bool, on_spawned: object = None, run_id: str | None = None
) -> RunResult:
    return run_distributed(
        scenario("paper-straight", steps=STEPS),
        out=out,
        # one process per agent: the injectors present agent-2's own certificate; the plain
        # run unpinned, with no access control at all (what the secure run is compared with)
        options=RunOptions(
            secure=secure,
            pin_sessions=False,
            startup_timeout_s=120,
            run_id=run_id,
            agents_per_process=1,
        ),
        on_spawned=on_spawned,  # type: ignore[arg-type]
    )


@pytest.fixture(scope="module")
def plain(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, RunResult]:
    out = tmp_path_factory.mktemp("plain") / "plain.mcap"
    result = _run(out, secure=False)
    assert result.exit_code == 0, result.summary.exit
    return out, result


def _flight_metrics(result: RunResult) -> dict[str, object]:
    """The reported metrics but the solve times (wall-clock, never equal between two runs)."""
    assert result.summary.metrics is not None
    metrics = msgspec.structs.asdict(result.summary.metrics)
    del metrics["solve_ms"]
    return metrics


def _counts(path: Path) -> Counter[str]:
    return Counter(k.split("/", 2)[2] for k, _t, _m in read_recording(path).messages)


def test_the_injector_knows_zenoh_and_the_standard_library_only() -> None:
    tree = ast.parse(INJECTOR.read_text())
    imported = {
        (node.module if isinstance(node, ast.ImportFrom) else alias.name).split(".")[0]
        for node in ast.walk(tree)
        if isinstance(node, ast.Import | ast.ImportFrom)
        for alias in node.names
    }
    assert "zenoh" in imported
    assert imported - {"zenoh", "__future__"} <= sys.stdlib_module_names, imported


class Injector:
    """A rogue process (tests/helpers/rogue_injector.py) and what it printed, read as it
    comes by a thread of its own (so that waiting for one line loses none of the others)."""

    def __init__(
        self, endpoint: str, certs: Path, role: str | None, puts: list[str], listen: list[str]
    ) -> None:
        argv = [sys.executable, str(INJECTOR), "--connect", endpoint]
        argv += ["--ca", str(certs / "ca.crt"), "--connect-timeout", "60" if role else "5"]
        if role is not None:
            argv += ["--cert", str(certs / f"{role}.crt"), "--key", str(certs / f"{role}.key")]
        argv += [a for p in puts for a in ("--put", p)]
        argv += [a for k in listen for a in ("--listen", k)]
        self.process = subprocess.Popen(
            argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True
        )
        self.lines: list[str] = []
        self.connected = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.lines.append(line.strip())
            if line.strip() == "connected":
                self.connected.set()

    def result(self, *, wait_s: float = 0.0) -> dict[str, object]:
        """Its JSON line, once it has ended by itself (within ``wait_s``) or on SIGTERM
        (SIGKILL if even that fails)."""
        process = self.process
        if wait_s > 0:
            with contextlib.suppress(subprocess.TimeoutExpired):
                process.wait(timeout=wait_s)
        for stop in (process.terminate, process.kill):
            if process.poll() is None:
                stop()
                with contextlib.suppress(subprocess.TimeoutExpired):
                    process.wait(timeout=10)
        self._reader.join(timeout=10)
        lines = [line for line in self.lines if line.startswith("{")]
        assert lines, f"the injector printed no result: {self.lines!r}"
        result: dict[str, object] = json.loads(lines[-1])
        return result


@dataclass
class Attacked:
    """The secure run under attack and what its injectors printed."""

    out: Path
    result: RunResult
    world: Child
    outcomes: list[dict[str, object]]


@pytest.fixture(scope="module")
def attacked(tmp_path_factory: pytest.TempPathFactory) -> Attacked:
    """One secure lockstep run (paper-straight, STEPS steps) attacked while it flies by three
    injectors: one without a certificate, one with agent 2's that puts a forged command on
    agent 1's key, a clock and a truth, and one with agent 2's that listens to the world's
    truth and agents 1's and 2's sensors. Read by
    test_a_secure_lockstep_run_equals_the_plain_run_bit_for_bit (the attacks are refused, so
    it is also the unattacked secure run) and test_attacks_change_nothing_in_a_secure_run."""
    out = tmp_path_factory.mktemp("attacked") / "attacked.mcap"
    run_id = "attacked"
    forged_clock = encode(Clock(publisher="world", step=0, seq=0, t_s=0.0, state="done")).hex()
    forged_command = encode(
        Command(publisher="agent-1", step=0, seq=0, agent=1, u_mps2=(5.0, 5.0, 5.0))
    ).hex()
    forged_truth = "7b7d"  # '{}'
    injectors: list[Injector] = []
    spawned: list[Child] = []

    def attack(children: list[Child]) -> None:
        spawned.extend(children)
        world = next(c for c in children if c.role == "world")
        endpoint = world.argv[world.argv.index("--listen") + 1]
        certs = Path(world.argv[world.argv.index("--tls") + 1])
        puts = [
            f"{keys.command(run_id, 1)}={forged_command}",
            f"{keys.clock(run_id)}={forged_clock}",
            f"{keys.truth(run_id)}={forged_truth}",
        ]
        listen = [keys.truth(run_id), keys.sensors(run_id, 1), keys.sensors(run_id, 2)]
        injectors.append(Injector(endpoint, certs, "agent-2", puts, []))
        injectors.append(Injector(endpoint, certs, "agent-2", [], listen))
        for injector in injectors:
            injector.connected.wait(timeout=60)
        injectors.insert(0, Injector(endpoint, certs, None, puts, listen))

    try:
        result = _run(out, secure=True, on_spawned=attack, run_id=run_id)
    finally:
        outcomes = [p.result(wait_s=30.0 if i == 0 else 0.0) for i, p in enumerate(injectors)]
    world = next(c for c in spawned if c.role == "world")
    return Attacked(out=out, result=result, world=world, outcomes=outcomes)


def test_a_secure_lockstep_run_equals_the_plain_run_bit_for_bit(
    attacked: Attacked, plain: tuple[Path, RunResult]
) -> None:
    result = attacked.result
    assert result.exit_code == 0, result.summary.exit
    world = attacked.world
    assert any(a.startswith("tls/127.0.0.1:") for a in world.argv)
    certs = Path(world.argv[world.argv.index("--tls") + 1])
    assert not certs.exists()  # the run's CA and keys went with it
    assert truth_hash(attacked.out) == truth_hash(plain[0])
    assert _flight_metrics(result) == _flight_metrics(plain[1])
    assert result.summary.messages.recorded == plain[1].summary.messages.recorded


def test_attacks_change_nothing_in_a_secure_run(
    attacked: Attacked, plain: tuple[Path, RunResult]
) -> None:
    result, run_id = attacked.result, "attacked"
    anonymous, agent2, eavesdropper = attacked.outcomes
    assert anonymous["connected"] is False, anonymous
    assert "Unable to connect" in str(anonymous["error"]), anonymous  # refused, not stopped
    assert agent2["connected"] is True, agent2
    assert isinstance(agent2["puts"], int) and agent2["puts"] > 0
    assert eavesdropper["connected"] is True, eavesdropper
    heard = eavesdropper["heard"]
    assert isinstance(heard, dict)
    assert heard[keys.truth(run_id)] == 0
    assert heard[keys.sensors(run_id, 1)] == 0
    assert heard[keys.sensors(run_id, 2)] > 0  # it is in the run: it hears what agent 2 may
    assert result.exit_code == 0, result.summary.exit
    counted, unattacked = _counts(attacked.out), _counts(plain[0])
    for key in ("agent/1/cmd", "world/clock", "world/truth"):
        assert counted[key] == unattacked[key], key  # nothing forged arrived
    truths = [m for _k, _t, m in read_recording(attacked.out).messages if isinstance(m, Truth)]
    assert len(truths) == STEPS + 1
    assert truth_hash(attacked.out) == truth_hash(plain[0])
    assert _flight_metrics(result) == _flight_metrics(plain[1])
