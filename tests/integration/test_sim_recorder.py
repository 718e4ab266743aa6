"""``swarm sim``'s recorder in a process of its own (swarm/run/sim_recorder.py): the same file
as the in-process recorder, a finished file when the run fails, a reported failure when the
child dies, and no process left behind."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import psutil
import pytest
from mcap.reader import make_reader

from swarm.core import config as cfg
from swarm.recording.writer import read_recording
from swarm.run import sim as sim_module
from swarm.run.sim import RECORDER_PROCESS_MIN_UAVS, run_sim
from swarm.run.sim_recorder import RecorderProcess, RecorderProcessError

MEASURED = {"solve_ms", "wall_s", "created_utc"}
"""The fields a run measures on the wall clock: they differ between any two runs."""


def _content(path: Path) -> dict[str, Any]:
    """Every record of a recording with the measured fields left out."""

    def strip(data: bytes) -> Any:
        value = json.loads(data)
        if isinstance(value, dict):
            for name in MEASURED:
                value.pop(name, None)
        return value

    with open(path, "rb") as f:
        reader = make_reader(f)
        messages = [
            (ch.topic, sorted(ch.metadata.items()), schema.name if schema else None,
             m.log_time, m.publish_time, m.sequence, strip(m.data))
            for schema, ch, m in reader.iter_messages(log_time_order=False)
        ]  # fmt: skip
        metadata = [
            (r.name, {k: v for k, v in r.metadata.items() if k not in MEASURED})
            for r in reader.iter_metadata()
        ]
        attachments = [(a.name, a.data) for a in reader.iter_attachments()]
    return {"messages": messages, "metadata": metadata, "attachments": attachments}


def _scenario(name: str, steps: int) -> cfg.Scenario:
    if name == "link-down":  # events, faults and the scene's link states in the recording
        link = {"kind": "vision", "source": 1, "target": 2, "start_s": 0.5, "end_s": 1.0}
        return cfg.apply_overrides(
            cfg.load_scenario("paper-straight"),
            source="test",
            steps=steps,
            fields={"faults.link_down": [link]},
        )
    return cfg.apply_overrides(cfg.load_scenario(name), source="test", steps=steps)


@pytest.mark.parametrize("name", ["paper-8", "link-down"])
def test_the_recorder_process_writes_what_the_in_process_recorder_writes(
    tmp_path: Path, name: str
) -> None:
    scenario = _scenario(name, 40)
    inline = run_sim(scenario, out=tmp_path / "inline.mcap", recorder_process=False)
    child = run_sim(scenario, out=tmp_path / "child.mcap", recorder_process=True)
    expected = _content(tmp_path / "inline.mcap")
    assert len(expected["messages"]) == inline.summary.messages.recorded + _derived(expected)
    assert _content(tmp_path / "child.mcap") == expected
    assert child.summary.messages == inline.summary.messages
    assert (child.states == inline.states).all()


def _derived(content: dict[str, Any]) -> int:
    return sum(1 for m in content["messages"] if m[0].startswith("/foxglove/"))


def _children() -> set[int]:
    return {p.pid for p in psutil.Process().children(recursive=True)}


def test_a_run_that_fails_midway_still_finishes_its_recording(tmp_path: Path) -> None:
    """An exception in the steps (here the progress callback's KeyboardInterrupt, as Ctrl-C's
    would be) closes the file with status interrupted, and the child is gone."""
    before = _children()

    def progress(step: int, _total: int) -> None:
        if step == 5:
            raise KeyboardInterrupt

    out = tmp_path / "cut.mcap"
    with pytest.raises(KeyboardInterrupt):
        run_sim(_scenario("paper-8", 20), out=out, progress=progress, recorder_process=True)
    recording = read_recording(out)
    assert recording.metadata["run_end"]["status"] == "interrupted"
    assert "KeyboardInterrupt" in recording.metadata["run_end"]["error"]
    steps = {m.step for key, _t, m in recording.messages if key.endswith("/world/truth")}
    assert steps == set(range(6))  # the final clock's truth of step 5 included
    assert _children() == before


@pytest.fixture
def started(monkeypatch: pytest.MonkeyPatch) -> list[RecorderProcess]:
    """Every RecorderProcess that run_sim starts, in order."""
    made: list[RecorderProcess] = []

    class Watched(RecorderProcess):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            made.append(self)

    monkeypatch.setattr(sim_module, "RecorderProcess", Watched)
    return made


def test_a_recorder_process_that_dies_is_reported(
    tmp_path: Path, started: list[RecorderProcess]
) -> None:
    out = tmp_path / "killed.mcap"

    def progress(step: int, _total: int) -> None:
        if step == 3:
            deadline = time.monotonic() + 30.0
            while out.stat().st_size == 0 and time.monotonic() < deadline:
                time.sleep(0.01)  # the child has started its file (its header is on disk)
            os.kill(started[0].pid, signal.SIGKILL)
            child = psutil.Process(started[0].pid)
            deadline = time.monotonic() + 10.0
            # dead, not reaped: the reaping is the recorder process's (its exit code)
            while child.status() != psutil.STATUS_ZOMBIE and time.monotonic() < deadline:
                time.sleep(0.01)

    before = _children()
    with pytest.raises(
        RecorderProcessError, match=r"ended \(killed by SIGKILL\).*swarm log recover"
    ):
        run_sim(
            _scenario("paper-8", 20),
            out=out,
            progress=progress,
            recorder_process=True,
        )
    assert _children() == before


def test_large_runs_record_in_a_process_small_ones_and_live_ones_in_this_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, started: list[RecorderProcess]
) -> None:
    monkeypatch.setattr(sim_module, "RECORDER_PROCESS_MIN_UAVS", 8)
    assert RECORDER_PROCESS_MIN_UAVS > 8  # the real threshold is larger than this test's
    run_sim(_scenario("paper-straight", 3), out=tmp_path / "4.mcap")
    assert started == []
    run_sim(_scenario("paper-8", 3), out=tmp_path / "8.mcap")
    assert len(started) == 1
    with pytest.raises(ValueError, match="live view"):
        run_sim(
            _scenario("paper-8", 3),
            out=tmp_path / "x.mcap",
            live=object(),  # type: ignore[arg-type]  # refused before it is used
            recorder_process=True,
        )


def _large_sim(out: Path) -> subprocess.Popen[bytes]:
    """`swarm sim --agents 256` (the recorder in its own process) in a session of its own, as
    a terminal runs a command: a signal to its process group is a Ctrl-C at the terminal."""
    argv = [sys.executable, "-m", "cli", "sim", "paper-straight", "--agents", "256"]
    argv += ["--steps", "100000", "-o", str(out), "--json"]
    sim = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
    )
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline and not (
        out.exists() and out.stat().st_size > 1_000_000  # a few chunks: steps are running
    ):
        time.sleep(0.05)
    return sim


def test_ctrl_c_to_a_large_swarm_sim_stops_both_processes_with_a_finished_recording(
    tmp_path: Path,
) -> None:
    """As a user runs it: Ctrl-C at the terminal (SIGINT to the foreground process group)
    once recording is under way: exit 130 within seconds, no traceback, no process left, the
    recording finished and marked interrupted."""
    out = tmp_path / "big.mcap"
    sim = _large_sim(out)
    try:
        children = psutil.Process(sim.pid).children(recursive=True)
        os.killpg(sim.pid, signal.SIGINT)
        stdout, stderr = sim.communicate(timeout=60)  # a hang, not a speed, fails here
    finally:
        if sim.poll() is None:
            sim.kill()
            sim.wait()
    output = (stdout + stderr).decode(errors="replace")
    assert len(children) == 1, children  # the recorder's process
    assert sim.returncode == 130, output
    assert "Traceback" not in output
    assert not any(child.is_running() for child in children)
    recording = read_recording(out)
    assert recording.metadata["run_end"]["status"] == "interrupted"
    clocks = [m for key, _t, m in recording.messages if key.endswith("/world/clock")]
    assert clocks[-1].state == "interrupted"


def test_a_recorder_process_whose_parent_is_killed_finishes_what_it_was_sent(
    tmp_path: Path,
) -> None:
    """SIGKILL to `swarm sim` (no handler of its own can run): its recorder process reads
    what was sent, finishes the file (a complete, readable recording whose run_end says the
    parent went away) and exits."""
    out = tmp_path / "orphan.mcap"
    sim = _large_sim(out)
    try:
        (child,) = psutil.Process(sim.pid).children(recursive=True)
        sim.kill()
        sim.wait()
        child.wait(60)  # not our child: psutil polls until it is gone
    finally:
        if sim.poll() is None:
            sim.kill()
            sim.wait()
    recording = read_recording(out)  # raises on an unfinished file
    end = recording.metadata["run_end"]
    assert end["status"] == "failed" and "parent went away" in end["error"]
    truths = [m for key, _t, m in recording.messages if key.endswith("/world/truth")]
    assert truths and [m.step for m in truths] == list(range(len(truths)))
