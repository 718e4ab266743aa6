"""SIGINT and SIGTERM to a command that stops through ``KeyboardInterrupt`` (``swarm sweep``).

Both signals take the path Ctrl-C takes: the first one raises ``KeyboardInterrupt`` in the main
thread, where the command cancels its queued runs, stops every process it started and exits 130,
as ``swarm run`` does for either signal (README, "Run a swarm"; docs/sweeps.md, "Ctrl-C and
SIGTERM"). Later signals are ignored while it stops, so a second Ctrl-C cannot cut the stop
short and leave a cluster's workers behind. Inside :meth:`Interrupts.deferred` (a cluster's
start, which must not be cut in the middle) a signal is held and raised when the block ends.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from types import FrameType

INTERRUPT_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM)
INTERRUPTED_EXIT_CODE = 130
"""The CLI's code for an interrupted command, whichever of the two signals."""


@dataclass
class Interrupts:
    """The state of :func:`interrupts_raise`: the first signal received, if any."""

    received: signal.Signals | None = None
    _deferring: int = 0

    def on_signal(self, signum: int, _frame: FrameType | None) -> None:
        if self.received is not None:
            return  # already stopping
        self.received = signal.Signals(signum)
        if self._deferring == 0:
            raise KeyboardInterrupt

    @contextmanager
    def deferred(self) -> Iterator[None]:
        """Hold a signal that comes inside the block; raise it (KeyboardInterrupt) at its end,
        also when the block failed after it came (the user asked to stop: that is what the
        command reports, exit 130, not the failure of a start it was waiting for)."""
        self._deferring += 1
        try:
            yield
        except Exception:
            if self._deferring > 1 or self.received is None:
                raise
        finally:
            self._deferring -= 1
        if self._deferring == 0 and self.received is not None:
            raise KeyboardInterrupt

    @property
    def name(self) -> str:
        """The signal's name (``SIGTERM``), or ``SIGINT`` for a KeyboardInterrupt of its own."""
        return (self.received or signal.SIGINT).name


@contextmanager
def interrupts_raise() -> Iterator[Interrupts]:
    """SIGINT and SIGTERM raise KeyboardInterrupt (once) for the block; the previous handlers
    after it. Only the main thread may set a handler: called from another thread (the command
    embedded in a program), the handlers are left as they are and the state stays empty."""
    state = Interrupts()
    if threading.current_thread() is not threading.main_thread():
        yield state
        return
    previous = {sig: signal.signal(sig, state.on_signal) for sig in INTERRUPT_SIGNALS}
    try:
        yield state
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
