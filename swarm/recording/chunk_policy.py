"""When the recorder closes its open MCAP chunk: by size, by wall-clock age, by simulated age.

The mcap writer holds the open chunk in memory and writes it only when it outgrows its size
limit; a recorder killed with SIGKILL loses it. This policy bounds what such a kill can cost
(docs/architecture.md, "Roles and the bus", the recorder; docs/decisions.md, "The recorder
closes its chunk when it is 0.5 s old, and flushes it"): the open chunk is closed, and the file
flushed to the kernel, as soon as

- ``max_age_wall_s`` of wall clock have passed since the chunk's first message (the bound of a
  lockstep run, whose simulated time runs at whatever pace the swarm reaches), or
- ``max_age_sim_s`` of simulated time (the world's ``Clock.t_s``, docs/architecture.md, "Time")
  lie between the chunk's first clock and its newest one (the bound of a realtime run at any
  ``--speed``: at speed 2 a second of flight takes half a second of wall clock).

The size limit stays the mcap writer's own (``chunk_size``). The policy is pure bookkeeping on
an injected clock, so that it can be tested without waiting.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

__all__ = ["DEFAULT_CHUNK_LIMITS", "ChunkAge", "ChunkLimits"]


@dataclass(frozen=True)
class ChunkLimits:
    """How old the open chunk may grow before the recorder closes and flushes it."""

    max_age_wall_s: float = 0.5
    """Wall clock since the chunk's first message."""
    max_age_sim_s: float = 0.5
    """Simulated time between the chunk's first and newest clock."""

    def __post_init__(self) -> None:
        for name in ("max_age_wall_s", "max_age_sim_s"):
            value = getattr(self, name)
            if not value > 0.0 or value == float("inf"):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


DEFAULT_CHUNK_LIMITS: Final = ChunkLimits()
"""0.5 s and 0.5 s: a kill costs the open chunk, or the one being written, plus one step
(docs/decisions.md)."""


class ChunkAge:
    """The age of the open chunk, in wall clock and in simulated time.

    The recorder calls :meth:`added` after writing each message (with the message's simulated
    time when it carries the world's clock) and closes the chunk when it returns True, then calls
    :meth:`closed`; :meth:`due` asks the same question between messages (an idle recorder
    still gets its last messages to disk within ``max_age_wall_s``).
    """

    def __init__(self, limits: ChunkLimits, wall_clock_s: Callable[[], float]) -> None:
        self.limits = limits
        self._wall_clock_s = wall_clock_s
        self._first_wall_s: float | None = None
        """Wall clock at the open chunk's first message; None while the chunk is empty."""
        self._first_sim_s: float | None = None
        """Simulated time of the open chunk's first clock; None before its first clock."""
        self._last_sim_s: float | None = None

    @property
    def empty(self) -> bool:
        """No message was added since the chunk was last closed."""
        return self._first_wall_s is None

    def added(self, sim_t_s: float | None = None) -> bool:
        """Note one message written into the open chunk; True if the chunk is due to close."""
        if self._first_wall_s is None:
            self._first_wall_s = self._wall_clock_s()
        if sim_t_s is not None:
            if self._first_sim_s is None:
                self._first_sim_s = sim_t_s
            self._last_sim_s = sim_t_s
        return self.due()

    def due(self) -> bool:
        """Whether the open chunk holds a message and has reached one of its age limits."""
        if self._first_wall_s is None:
            return False
        if self._wall_clock_s() - self._first_wall_s >= self.limits.max_age_wall_s:
            return True
        if self._first_sim_s is None or self._last_sim_s is None:
            return False
        return self._last_sim_s - self._first_sim_s >= self.limits.max_age_sim_s

    def closed(self) -> None:
        """The open chunk was written: the next message starts a new one."""
        self._first_wall_s = None
        self._first_sim_s = None
        self._last_sim_s = None
