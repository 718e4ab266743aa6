"""The live view (``--live``, swarm/recording/live.py) seen by a real WebSocket client: a
``swarm sim`` process, and the recorder process of a ``swarm run``, serve Foxglove's protocol
(subprotocol ``foxglove.sdk.v1``) on a port the kernel picks and print the address; the client
(the ``websockets`` package) reads serverInfo and the advertised channels, subscribes to the
scene and receives scene updates and time messages whose time is the simulated time, advancing
with the flight."""

from __future__ import annotations

import json
import os
import queue
import re
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import IO, Any

from helpers.processes import stop_process
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

from swarm.recording import foxglove

ROOT = Path(__file__).resolve().parents[2]
ADDRESS = re.compile(r"live view: (ws://127\.0\.0\.1:(\d+))")
SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA, TIME = 0x01, 0x02
"""Binary opcodes of the server's messages (Foxglove WebSocket protocol)."""
TS_NS = 100_000_000
"""paper-straight's Ts, ns."""


def _lines(stream: IO[str], into: queue.SimpleQueue[str]) -> None:
    for line in stream:
        into.put(line)


def _address(lines: queue.SimpleQueue[str], process: subprocess.Popen[str]) -> str:
    seen: list[str] = []
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=0.5)
        except queue.Empty:
            assert process.poll() is None, f"sim exited {process.returncode}: {''.join(seen)}"
            continue
        seen.append(line)
        found = ADDRESS.search(line)
        if found:
            assert int(found.group(2)) > 0  # the real port, not the 0 asked for
            return found.group(1)
    raise AssertionError(f"no address printed: {''.join(seen)}")


def _connect(address: str, process: subprocess.Popen[str]) -> ClientConnection:
    """A client of ``address``, once its server listens: ``swarm run`` prints the address
    before its recorder process (which serves it) has started."""
    deadline = time.monotonic() + 120
    while True:
        try:
            return connect(address, subprotocols=[SUBPROTOCOL], open_timeout=30)  # type: ignore[list-item]
        except ConnectionRefusedError:
            assert process.poll() is None, f"exited {process.returncode} before serving"
            assert time.monotonic() < deadline, f"nothing listens on {address}"
            time.sleep(0.1)


def _follow(command: str, out: Path) -> tuple[list[int], list[tuple[int, dict[str, Any]]]]:
    """``swarm COMMAND paper-straight --live`` as a process (port 0, waiting up to 60 s for a
    viewer), followed by a client: serverInfo, the advertised scene channel, a subscription,
    then time messages and scene updates until 40 of each (or the flight's end). The server's
    times and the scenes (log time, update); the process must end with exit 0."""
    args = ("paper-straight", "--steps", "150", "--out", str(out))
    live = ("--live", "--live-port", "0", "--live-wait-s", "60")
    process = subprocess.Popen(
        [sys.executable, "-m", "cli", command, *args, *live],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines: queue.SimpleQueue[str] = queue.SimpleQueue()
    assert process.stderr is not None
    threading.Thread(target=_lines, args=(process.stderr, lines), daemon=True).start()
    times: list[int] = []
    scenes: list[tuple[int, dict[str, Any]]] = []
    try:
        with _connect(_address(lines, process), process) as ws:
            assert ws.subprotocol == SUBPROTOCOL
            info = json.loads(ws.recv(timeout=30))
            assert info["op"] == "serverInfo"
            assert "time" in info["capabilities"]
            advertised: dict[str, dict[str, Any]] = {}
            while foxglove.SCENE_TOPIC not in advertised:
                frame = ws.recv(timeout=30)
                assert isinstance(frame, str)
                message = json.loads(frame)
                if message["op"] == "advertise":
                    advertised.update({c["topic"]: c for c in message["channels"]})
            scene = advertised[foxglove.SCENE_TOPIC]
            assert scene["schemaName"] == "foxglove.SceneUpdate"
            assert scene["encoding"] == "json"
            ws.send(
                json.dumps(
                    {"op": "subscribe", "subscriptions": [{"id": 7, "channelId": scene["id"]}]}
                )
            )
            # The flight starts once subscribed (--live-wait-s); read until it ends.
            try:
                while len(scenes) < 40 or len(times) < 40:
                    frame = ws.recv(timeout=60)
                    if isinstance(frame, str):
                        continue  # status, (un)advertise
                    if frame[0] == TIME:
                        (stamp,) = struct.unpack_from("<Q", frame, 1)
                        times.append(stamp)
                    elif frame[0] == MESSAGE_DATA:
                        subscription, log_time = struct.unpack_from("<IQ", frame, 1)
                        assert subscription == 7
                        scenes.append((log_time, json.loads(frame[13:])))
            except ConnectionClosed:
                pass  # the flight ended: the server stopped
        assert process.wait(timeout=120) == 0
    finally:
        stop_process(process)
    return times, scenes


def _advances_with_the_flight(
    times: list[int], scenes: list[tuple[int, dict[str, Any]]], out: Path
) -> None:
    assert len(times) >= 2 and len(scenes) >= 2, (len(times), len(scenes))
    # The server's time is the simulated time k Ts: it advances with the flight, never back.
    assert times == sorted(times) and times[-1] > times[0]
    assert all(t % TS_NS == 0 and t <= 150 * TS_NS for t in times)
    log_times = [t for t, _ in scenes]
    assert log_times == sorted(log_times) and log_times[-1] > log_times[0]
    for _, update in scenes:
        ids = {e["id"] for e in update["entities"]}
        assert {f"uav/{i}" for i in range(1, 5)} <= ids and "reference" in ids
    assert out.exists()  # the recording is written as before


def test_a_client_follows_a_live_sim(tmp_path: Path) -> None:
    out = tmp_path / "live.mcap"
    _advances_with_the_flight(*_follow("sim", out), out)


def test_a_client_follows_a_live_run(tmp_path: Path) -> None:
    """``swarm run --live``: the recorder process serves the view (it waits for the viewer
    before it declares itself alive, so the world starts the flight once it is watched)."""
    out = tmp_path / "live-run.mcap"
    _advances_with_the_flight(*_follow("run", out), out)


def test_a_client_that_does_not_read_never_blocks_the_sender() -> None:
    """The SDK's per-client queue drops for a client that stops reading: logging on the live
    view only queues (swarm/recording/live.py), so the recorder never waits for a viewer."""
    from swarm.recording.live import LiveView

    scene = json.dumps({"deletions": [], "entities": []}).encode()
    view = LiveView(port=0, backlog=16)
    try:
        address = view.address
        with connect(address, subprotocols=[SUBPROTOCOL], open_timeout=30) as ws:  # type: ignore[list-item]
            json.loads(ws.recv(timeout=30))  # serverInfo
            channel = None
            while channel is None:
                message = json.loads(ws.recv(timeout=30))
                if message["op"] == "advertise":
                    channel = next(
                        (c for c in message["channels"] if c["topic"] == foxglove.SCENE_TOPIC),
                        None,
                    )
            ws.send(
                json.dumps(
                    {"op": "subscribe", "subscriptions": [{"id": 1, "channelId": channel["id"]}]}
                )
            )
            assert view.wait_for_viewer(30.0)
            # The client reads nothing more: thousands of messages far past its 16-deep queue.
            for k in range(5000):
                view.derived(foxglove.SCENE_TOPIC, scene, k * TS_NS)
                view.time(k * TS_NS)
            assert view.sent == 5000
    finally:
        view.close()


def test_the_wait_for_a_viewer_ends_when_the_process_is_told_to_stop() -> None:
    """``--live-wait-s``: a signal (the process's stop flag) ends the wait at once, so a
    recorder waiting for a viewer that never comes stops and finalises its file when told to."""
    from swarm.recording.live import LiveView

    stop = threading.Event()
    threading.Timer(0.2, stop.set).start()
    with LiveView(port=0) as view:
        began = time.monotonic()
        assert view.wait_for_viewer(120.0, stop=stop) is False
        waited_s = time.monotonic() - began
    assert stop.is_set() and waited_s < 60.0  # ended by the flag, far before the 120 s
