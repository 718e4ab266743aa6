"""SIGINT and SIGTERM to ``swarm sweep`` (swarm/cli/interrupts.py): the first raises
KeyboardInterrupt, once; inside ``deferred()`` (a cluster's start) it is held to the block's
end; later signals are ignored while the command stops; the handlers before come back after.
Real signals, sent to this process by its own PID."""

from __future__ import annotations

import os
import signal
import threading

import pytest

from swarm.cli.interrupts import interrupts_raise


def test_a_signal_is_held_while_deferred_then_raised_once() -> None:
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    reached_end_of_block = False
    with interrupts_raise() as interrupts:
        with pytest.raises(KeyboardInterrupt), interrupts.deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            signal.sigtimedwait([], 0)  # a moment for the handler to run (it only notes it)
            reached_end_of_block = True
        assert reached_end_of_block
        assert interrupts.name == "SIGTERM"
        os.kill(os.getpid(), signal.SIGINT)  # stopping already: ignored, no second raise
        signal.sigtimedwait([], 0)
    assert {sig: signal.getsignal(sig) for sig in before} == before


def test_sigint_outside_a_deferred_block_raises_at_once() -> None:
    with interrupts_raise() as interrupts, pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGINT)
        signal.sigtimedwait([], 0)
        raise AssertionError("not interrupted")
    assert interrupts.received is signal.SIGINT


def test_a_block_that_fails_after_a_held_signal_reports_the_signal() -> None:
    """A cluster's start that fails once the user has asked to stop: the stop is what the
    command reports (KeyboardInterrupt, exit 130), not the start's error."""
    with interrupts_raise() as interrupts:
        with pytest.raises(KeyboardInterrupt), interrupts.deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            signal.sigtimedwait([], 0)
            raise ConnectionError("the start failed")
        assert interrupts.received is signal.SIGTERM
    with interrupts_raise() as interrupts:  # without a signal the error is the block's own
        with pytest.raises(ConnectionError), interrupts.deferred():
            raise ConnectionError("the start failed")
        assert interrupts.received is None


def test_off_the_main_thread_no_handler_is_set() -> None:
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    seen: list[object] = []

    def embedded() -> None:
        with interrupts_raise() as interrupts:
            seen.append({sig: signal.getsignal(sig) for sig in before})
            seen.append(interrupts.received)

    thread = threading.Thread(target=embedded)
    thread.start()
    thread.join()
    assert seen == [before, None]
