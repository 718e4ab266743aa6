"""Truth and telemetry of a run gathered from a bus, for the in-process runner's metrics."""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

from numpy.typing import ArrayLike

from swarm.core import keys
from swarm.core.messages import Command, MessageError, Telemetry, Truth, carried_telemetry, decode
from swarm.core.truth_series import TruthSeries, truth_series
from swarm.transport.bus import Bus, Subscription


@dataclass
class RunCollector:
    """Collects truth and telemetry of one run from a bus (thread-safe)."""

    n_agents: int
    truth: dict[int, Truth] = field(default_factory=dict)
    solve_ms: list[float] = field(default_factory=list)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _subs: list[Subscription] = field(default_factory=list)

    def attach(self, bus: Bus, run_id: str) -> None:
        self._subs.append(bus.subscribe(keys.truth(run_id), self._on_truth))
        self._subs.append(
            bus.subscribe(f"{keys.run_prefix(run_id)}/agent/*/telemetry", self._on_telemetry)
        )
        self._subs.append(bus.subscribe(keys.commands(run_id), self._on_command))

    def _on_truth(self, key: str, payload: bytes) -> None:
        try:
            msg = decode(payload, Truth)
        except MessageError:
            return
        with self._lock:
            self.truth[msg.step] = msg

    def _on_telemetry(self, key: str, payload: bytes) -> None:
        try:
            msg = decode(payload, Telemetry)
        except MessageError:
            return
        with self._lock:
            self.solve_ms.append(msg.solve_ms)

    def _on_command(self, key: str, payload: bytes) -> None:
        """The telemetry a command carries (docs/protocol.md, "Telemetry in the command")."""
        try:
            carried = carried_telemetry(decode(payload, Command))
        except MessageError:
            return
        if carried is not None:
            self._on_telemetry(key, carried)

    def close(self) -> None:
        for sub in self._subs:
            sub.close()
        self._subs.clear()

    def series(self, offsets_m: ArrayLike) -> TruthSeries:
        """The gathered truth as arrays, in step order (:func:`swarm.core.truth_series.
        truth_series`, the conversion every reader of truth shares)."""
        with self._lock:
            frames = [self.truth[k] for k in sorted(self.truth)]
        return truth_series(frames, n_agents=self.n_agents, offsets_m=offsets_m)
