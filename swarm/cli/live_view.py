"""``--live``: start the live view of a run and say where it is (swarm/recording/live.py;
docs/foxglove.md)."""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING

from swarm.cli.console import err_console, fail

if TYPE_CHECKING:
    from swarm.recording.live import LiveView

LIVE_HOST = "127.0.0.1"
"""The live view's default address: this machine only (swarm.recording.live.LIVE_HOST)."""
DEFAULT_LIVE_PORT = 8765
"""Foxglove's usual WebSocket port (its "Open connection" dialog proposes it)."""


def start_live_view(
    *, host: str, port: int, wait_s: float, stop: threading.Event | None = None
) -> LiveView:
    """A started live view, its address printed on stderr (``live view: ws://host:port``); with
    ``wait_s`` it returns once a viewer has subscribed, after ``wait_s`` seconds, or as soon as
    ``stop`` (the process's signal flag) is set."""
    from swarm.recording.live import LiveView

    try:
        view = LiveView(host=host, port=port)
    except Exception as exc:  # a port in use, an address not of this machine
        raise fail(f"cannot start the live view on {host}:{port}: {exc}", code=2) from None
    err_console.print(f"live view: {view.address}", highlight=False, soft_wrap=True)
    if wait_s > 0:
        err_console.print(f"waiting up to {wait_s:g} s for a viewer", highlight=False)
        if not view.wait_for_viewer(wait_s, stop=stop):
            err_console.print("no viewer yet: flying anyway", highlight=False)
    return view
