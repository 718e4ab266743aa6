"""zenoh's ingress downsampling as the world's session applies it (swarm/core/ingress.py): a
client flooding one key is cut to the cap, while another client's messages on the same key all
arrive - the budget is per link. Real sessions on loopback, in this process."""

from __future__ import annotations

import threading
import time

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
