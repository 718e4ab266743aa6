"""zenoh's ingress downsampling as the world's session applies it (swarm/core/ingress.py): a
client flooding one key is cut to the cap, while another client's messages on the same key all
arrive - the budget is per link; the started agents' keys are capped on TCP links only, so a
burst over the run's unix socket all arrives. Real sessions on loopback, in this process."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

from swarm.run.launcher import free_port
from swarm.transport.zenoh_bus import ZenohBus, ZenohOptions

pytestmark = pytest.mark.integration

KEY = "swarm/caps/world/truth"
CAP_HZ = 500.0


def test_a_flood_is_cut_per_link_and_the_real_sender_gets_through() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = ZenohBus(
        ZenohOptions(mode="router", listen=(endpoint,), ingress_caps_hz={KEY: CAP_HZ})
    )
    received = {"flood": 0, "real": 0}
    lock = threading.Lock()

    def on_message(_key: str, payload: bytes) -> None:
        with lock:
            received["flood" if payload.startswith(b"f") else "real"] += 1

    client = ZenohOptions(mode="client", connect=(endpoint,), connect_timeout_s=30.0)
    with router, ZenohBus(client) as flooder, ZenohBus(client) as real:
        router.subscribe(KEY, on_message)
        time.sleep(0.5)  # the clients' routes to the subscriber
        stop = threading.Event()
        sent = [0]

        def flood() -> None:
            while not stop.is_set():
                flooder.publish(KEY, b"f" * 40)
                sent[0] += 1

        thread = threading.Thread(target=flood)
        started = time.monotonic()
        thread.start()
        for _ in range(50):  # 20 ms apart: within the cap of its own link
            real.publish(KEY, b"r")
            time.sleep(0.02)
        stop.set()
        thread.join()
        flood_s = time.monotonic() - started
        time.sleep(0.5)
    assert received["real"] == 50, received
    assert sent[0] > 5 * CAP_HZ * flood_s, sent  # a flood well above the cap...
    assert received["flood"] <= CAP_HZ * flood_s + 10, (received, sent, flood_s)  # ...cut to it


def test_an_agents_key_is_capped_over_tcp_and_a_burst_over_the_unix_socket_gets_through(
    tmp_path: Path,
) -> None:
    """An open run's world caps the started agents' keys on TCP links only: a real agent, on
    the run's unix socket, may send a burst (a thawed agent's backlog) and every message of it
    arrives, while a client flooding the same key over TCP is cut to the cap."""
    tcp, unix = f"tcp/127.0.0.1:{free_port()}", f"unixsock-stream/{tmp_path / 'w.sock'}"
    key = "swarm/caps/agent/2/cmd"
    router = ZenohBus(ZenohOptions(mode="router", listen=(tcp, unix), tcp_caps_hz={key: CAP_HZ}))
    received = {"flood": 0, "real": 0}
    lock = threading.Lock()

    def on_message(_key: str, payload: bytes) -> None:
        with lock:
            received["flood" if payload.startswith(b"f") else "real"] += 1

    def client(endpoint: str) -> ZenohBus:
        return ZenohBus(ZenohOptions(mode="client", connect=(endpoint,), connect_timeout_s=30.0))

    with router, client(tcp) as flooder, client(unix) as real:
        router.subscribe(key, on_message)
        time.sleep(0.5)  # the clients' routes to the subscriber
        started = time.monotonic()
        for _ in range(200):  # back to back, both links at once
            real.publish(key, b"r")
            for _ in range(10):
                flooder.publish(key, b"f" * 40)
        flood_s = time.monotonic() - started
        time.sleep(0.5)
    assert received["real"] == 200, received
    assert received["flood"] <= CAP_HZ * flood_s + 10, (received, flood_s)  # 2000 sent
