"""An agent written elsewhere takes a UAV's place in a real lockstep run (docs/protocol.md):
`swarm run --external-agent 2` starts every process but agent 2's and prints the connection
details; examples/external_agent.py, started on them as a process of its own, flies the worked
plugin's law and the run records the plugin's trajectories within 1e-9 m. Without it, the
start fails (exit 4) naming it."""

from __future__ import annotations

import json
import os
import queue
import re
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np
import pytest
from conftest import truth_messages
from helpers.processes import stop_process

from swarm.core.messages import Command, Event
from swarm.recording.writer import read_recording

ROOT = Path(__file__).resolve().parents[2]
STEPS = "40"
PLUGIN = ("--controller", "examples/formation_pd.py:PLUGIN")
HINT = re.compile(r"start it: .*examples/external_agent\.py --details (\S+\.json)\n")


def _lines(stream: IO[str], into: queue.SimpleQueue[str]) -> None:
    for line in stream:
        into.put(line)


@pytest.fixture
def started() -> Iterator[list[subprocess.Popen[Any]]]:
    """The processes a test starts; each is stopped at the end, whatever happened."""
    processes: list[subprocess.Popen[Any]] = []
    yield processes
    for process in reversed(processes):
        stop_process(process)


def _swarm_run(*args: str) -> subprocess.Popen[str]:
    env = dict(os.environ, COLUMNS="400")
    return subprocess.Popen(
        [sys.executable, "-m", "cli", "run", "paper-straight", "--steps", STEPS, *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env,
    )  # fmt: skip


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`swarm sim` of the worked plugin (paper-straight, STEPS steps), flown once as a process:
    the trajectories both cases of test_the_example_agent_flies_the_plugin_trajectories
    compare with."""
    out = tmp_path_factory.mktemp("plugin") / "plugin.mcap"
    sim = subprocess.run(
        [sys.executable, "-m", "cli", "sim", "paper-straight", "--steps", STEPS, *PLUGIN,
         "--out", str(out)],
        capture_output=True, text=True, cwd=ROOT, timeout=600, check=False,
    )  # fmt: skip
    assert sim.returncode == 0, sim.stderr[-2000:]
    return out


@pytest.mark.parametrize("security", ["--no-secure", "--no-secure --no-pin-sessions", "--secure"])
def test_the_example_agent_flies_the_plugin_trajectories(
    tmp_path: Path, started: list[subprocess.Popen[Any]], security: str, reference: Path
) -> None:
    """Open with pinned sessions (the agent connects with the session id of its details), open
    without, and secure: there the agent connects with the certificate the launcher issued it
    (TLS, mutual authentication; the world's access control lets it send agent 2's keys)."""
    out = tmp_path / "external.mcap"
    flags = security.split()
    run = _swarm_run(*PLUGIN, *flags, "--external-agent", "2", "--out", str(out), "--json")
    started.append(run)
    assert run.stderr is not None and run.stdout is not None
    said: queue.SimpleQueue[str] = queue.SimpleQueue()
    threading.Thread(target=_lines, args=(run.stderr, said), daemon=True).start()
    shown: list[str] = []
    while not (found := HINT.search("".join(shown))):
        shown.append(said.get(timeout=120))
    details = json.loads(Path(found.group(1)).read_text())
    text = "".join(shown)
    assert "external agent 2" in text and details["endpoint"] in text
    assert details["run_id"] in text and details["keys"]["command"] in text
    assert f"details:  {found.group(1)}" in text
    if security == "--secure":
        assert details["endpoint"].startswith("tls/")
        assert details["tls"]["cert"] in text and Path(details["tls"]["key"]).is_file()
    else:
        assert details["endpoint"].startswith("tcp/") and "tls" not in details
        assert ("zid" in details) == ("--no-pin-sessions" not in flags)
        if "zid" in details:  # a secret: in the 0600 file, not on the screen
            assert details["zid"] not in text
        assert Path(found.group(1)).stat().st_mode & 0o077 == 0

    # Its own process, isolated (-I: no PYTHONPATH, no script directory), from elsewhere.
    agent = subprocess.Popen(
        [sys.executable, "-I", str(ROOT / "examples" / "external_agent.py"),
         "--details", found.group(1)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path,
    )  # fmt: skip
    started.append(agent)
    summary_line = run.stdout.read()
    assert run.wait(timeout=600) == 0, "".join(shown) + summary_line
    agent_log, _ = agent.communicate(timeout=60)
    assert agent.returncode == 0, agent_log
    summary = json.loads(summary_line.strip().splitlines()[-1])
    assert summary["steps"] == int(STEPS)

    messages = [m for _k, _t, m in read_recording(out).messages]
    commands = [m for m in messages if isinstance(m, Command) and m.agent == 2]
    assert [c.step for c in commands] == list(range(int(STEPS)))
    assert {c.publisher for c in commands} == {"agent/2"}
    kinds = {m.kind for m in messages if isinstance(m, Event)}
    assert not kinds & {"command_missing", "command_timeout", "rejected_message"}, kinds

    ours, theirs = truth_messages(out), truth_messages(reference)
    assert len(ours) == len(theirs) == int(STEPS) + 1
    gap_m = max(
        float(np.max(np.abs(np.array(a.states)[:, :3] - np.array(b.states)[:, :3])))
        for a, b in zip(ours, theirs, strict=True)
    )
    assert gap_m <= 1e-9, gap_m
    moved_m = np.abs(np.array(ours[-1].states)[1, :3] - np.array(ours[0].states)[1, :3])
    assert float(moved_m.max()) > 1.0  # agent 2 flew: the comparison is not of a parked UAV


def test_a_missing_external_agent_fails_the_start_naming_it(
    unstarted_run: tuple[subprocess.CompletedProcess[str], Path],
) -> None:
    """`swarm run --external-agent 2` with nobody starting agent 2: tests/conftest.py's
    ``unstarted_run`` (one start-up, read by test_runtime.py's startup-failure test too)."""
    done, out = unstarted_run
    assert done.returncode == 4, done.stdout + done.stderr
    said = " ".join(done.stderr.split())
    assert "external-agent-2" in said and "never declared its liveliness token" in said
    assert out.exists()  # a finalised recording that says how the run ended
