"""The live view: a run's derived Foxglove channels served over Foxglove's WebSocket protocol
while it flies (``--live``; docs/foxglove.md, "Watching a run live";
docs/decisions.md, "The live view").

:class:`LiveView` is a :class:`~swarm.recording.writer.LiveSink`: the recorder hands it every
derived message it has just written (swarm/recording/foxglove.py computes them once, for the
file and the viewer alike), and the simulated time of each Truth, which it broadcasts as the
server's time, so Foxglove's clock is the flight's: a lockstep run plays faster than real time,
a realtime run at its speed. The server is foxglove-sdk's (subprotocol ``foxglove.sdk.v1``),
bound to 127.0.0.1 unless told otherwise, on the port asked for (0: one the kernel picks;
:attr:`LiveView.address` is the real one).

Never blocking the run: ``Channel.log`` and ``broadcast_time`` only queue (a per-client queue
of ``backlog`` messages in the SDK; when a client does not read, its oldest messages are
dropped, and a client whose control queue fills is disconnected): a slow viewer loses
messages, the recording none. Nothing is encoded for a channel no client subscribes to.
"""

from __future__ import annotations

import logging
import threading
import time
from types import TracebackType
from typing import Final

import foxglove  # the only foxglove-sdk import (pyproject.toml contract)
from foxglove.websocket import Capability, ChannelView, Client, ServerListener

from swarm.recording.foxglove import SCHEMAS

__all__ = ["DEFAULT_BACKLOG", "LIVE_HOST", "LiveView"]

_log = logging.getLogger(__name__)

LIVE_HOST: Final = "127.0.0.1"
"""Where the live server listens by default: this machine only."""
DEFAULT_BACKLOG: Final = 1024
"""Messages queued per client before the oldest are dropped (the SDK's default)."""


class _Subscriptions(ServerListener):
    """The SDK's ServerListener: counts subscriptions, wakes :meth:`LiveView.wait_for_viewer`."""

    def __init__(self) -> None:
        self.subscribed = threading.Event()
        self.count = 0

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.count += 1
        self.subscribed.set()

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        self.count = max(0, self.count - 1)


class LiveView:
    """A Foxglove WebSocket server of one run's derived channels (module docstring).

    Started on construction; :meth:`close` (idempotent; also the context manager's exit) stops
    it. Thread-safe as far as the SDK is: the recorder calls it under its own lock.
    """

    def __init__(
        self,
        *,
        host: str = LIVE_HOST,
        port: int = 0,
        name: str = "swarm",
        backlog: int = DEFAULT_BACKLOG,
    ) -> None:
        self._context = foxglove.Context()
        self._listener = _Subscriptions()
        self._channels = {
            topic: foxglove.Channel(
                topic,
                schema=foxglove.Schema(name=schema_name, encoding="jsonschema", data=schema),
                message_encoding="json",
                context=self._context,
            )
            for topic, (schema_name, schema) in SCHEMAS.items()
        }
        self._server = foxglove.start_server(
            name=name,
            host=host,
            port=port,
            capabilities=[Capability.Time],
            server_listener=self._listener,
            context=self._context,
            message_backlog_size=backlog,
        )
        self.host = host
        self.port = self._server.port
        self._closed = False
        self.sent = 0
        """Derived messages handed to the server (not what any client received)."""

    @property
    def address(self) -> str:
        """``ws://host:port`` of the running server (the real port, also when 0 was asked)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    # -- the sink ----------------------------------------------------------------------------

    def derived(self, topic: str, payload: bytes, log_time_ns: int) -> None:
        """Queue one derived message for the subscribed clients (dropped for a slow one)."""
        channel = self._channels.get(topic)
        if channel is None or self._closed:
            return
        try:
            channel.log(payload, log_time=log_time_ns)
        except Exception:  # never the run's problem
            _log.debug("live view: logging on %s failed", topic, exc_info=True)
            return
        self.sent += 1

    def time(self, log_time_ns: int) -> None:
        """Broadcast the server's time: the simulated time of the last Truth."""
        if self._closed:
            return
        try:
            self._server.broadcast_time(log_time_ns)
        except Exception:
            _log.debug("live view: broadcasting the time failed", exc_info=True)

    # -- waiting -----------------------------------------------------------------------------

    def wait_for_viewer(self, timeout_s: float, *, stop: threading.Event | None = None) -> bool:
        """Block until a client has subscribed to a channel, at most ``timeout_s``, or until
        ``stop`` is set (a signal: the process stops at once, not at the end of the wait);
        True if a client did (``--live-wait-s``: open Foxglove first, then the flight starts)."""
        if timeout_s <= 0:
            return self._listener.subscribed.is_set()
        deadline = time.monotonic() + timeout_s
        while not self._listener.subscribed.wait(0.05):
            if time.monotonic() >= deadline or (stop is not None and stop.is_set()):
                return False
        return True

    # -- closing -----------------------------------------------------------------------------

    def close(self) -> None:
        """Stop the server (its clients are disconnected). Idempotent."""
        if self._closed:
            return
        self._closed = True
        for channel in self._channels.values():
            try:
                channel.close()
            except Exception:
                _log.debug("live view: closing a channel failed", exc_info=True)
        self._server.stop()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
