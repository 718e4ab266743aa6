"""Truth and telemetry of a run gathered from a bus, for the in-process runner's metrics."""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np

from swarm.core import keys
from swarm.core.frames import FloatArray
from swarm.core.messages import MessageError, Telemetry, Truth, decode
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

    def close(self) -> None:
        for sub in self._subs:
            sub.close()
        self._subs.clear()

    def arrays(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(positions (K+1, N, 3), reference (K+1, 3), applied inputs (K, N, 3)) in step order."""
        with self._lock:
            steps = sorted(self.truth)
            frames = [self.truth[k] for k in steps]
        states = np.array([f.states for f in frames], dtype=np.float64)
        reference = np.array([f.reference_pos_m for f in frames], dtype=np.float64)
        inputs = np.array([f.inputs_mps2 for f in frames[1:]], dtype=np.float64)
        if inputs.size == 0:
            inputs = np.zeros((0, self.n_agents, 3))
        return states[:, :, :3], reference, inputs

    def states(self) -> FloatArray:
        """All true states (K+1, N, 6) in step order."""
        with self._lock:
            frames = [self.truth[k] for k in sorted(self.truth)]
        return np.array([f.states for f in frames], dtype=np.float64)
