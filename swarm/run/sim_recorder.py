"""``swarm sim``'s recorder in a child process of its own, fed in batches (docs/decisions.md,
"A large swarm sim records in a second process").

The single-process runner spends about a quarter of each step recording at N = 1000 (decoding
every message, the Foxglove views of the truth, mcap's writer, all Python). On a machine with
a second core that work can run beside the steps: :class:`RecorderProcess` subscribes to the
run's keys on the in-memory bus, appends each publication with the simulated time at its
receipt to a batch, and :meth:`RecorderProcess.flush` sends the batch (once a step) down a
socket to a child that replays it, in order, into the same
:class:`~swarm.recording.writer.Recorder` the in-process runner uses - so the file holds the
same records, the wall-clock fields (solve times, the clock's wall time, the creation time)
aside (tests/integration/test_sim_recorder.py).

A slow child holds the parent back (a send waits for it) rather than letting batches pile up.
The child runs in a process group of its own, so a terminal's Ctrl-C reaches the parent only:
the parent decides how the recording ends and says so in :meth:`RecorderProcess.close` (a
send is never cut in two by Ctrl-C: SIGINT is held while it writes). If the parent dies, the
child reads what is left on the socket and finishes the file (its death signal, SIGTERM, makes
the socket non-blocking rather than stopping it). A child that fails is noticed at the
parent's next send or at close, and reported (:class:`RecorderProcessError`); its traceback is
in the parent's stderr.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from types import TracebackType

from swarm.core import keys
from swarm.recording.writer import Recorder, ending
from swarm.transport.bus import Bus, Subscription

_log = logging.getLogger(__name__)

BATCH_MESSAGES = 8192
"""A batch goes out when it holds this many messages, or at the step's end if sooner."""
JOIN_S = 60.0
"""How long close() waits for the child to finish the file after the last batch."""

Batch = list[tuple[str, bytes, int]]
"""(key, payload, publish time in ns) in bus order."""


class RecorderProcessError(RuntimeError):
    """The recorder's child process ended before it was told to (or could not finish)."""


@dataclass(frozen=True)
class RecorderCounts:
    """What the child's recorder counted (the :class:`~swarm.recording.writer.Recorder`
    attributes of the same names)."""

    recorded: int
    carried: int


class RecorderProcess:
    """A :class:`~swarm.recording.writer.Recorder` writing ``out`` in a child process.

    ``publish_time_ns`` is read at each message's receipt (``swarm sim``: the simulated time,
    as the in-process recorder's ``log_time_ns``). Use as a context manager, like the
    Recorder: an exception closes the recording as :func:`~swarm.recording.writer.ending`
    says (``interrupted`` for Ctrl-C, else ``failed``).
    """

    def __init__(
        self,
        out: Path,
        *,
        run_id: str,
        config_json: bytes,
        metadata: Mapping[str, str],
        publish_time_ns: Callable[[], int],
        sim_step_ns: int | None,
    ) -> None:
        self.run_id = keys.check_run_id(run_id)
        self._publish_time_ns = publish_time_ns
        self._batch: Batch = []
        self._subscriptions: list[Subscription] = []
        self._closed = False
        self.counts: RecorderCounts | None = None
        """Set by :meth:`close` once the child has finished the file."""
        self._out = out
        out.open("wb").close()  # an unwritable path fails here, as the in-process recorder's
        # A fresh interpreter running this module (not multiprocessing's spawn, which would
        # import the caller's __main__ again: a script without a main guard would run twice).
        ours, theirs = socket.socketpair()
        # Its imports resolve as this process's do (as multiprocessing passes sys.path on).
        path = os.pathsep.join(entry for entry in sys.path if entry)
        self._process = subprocess.Popen(
            [sys.executable, "-m", __name__, str(theirs.fileno())],
            pass_fds=(theirs.fileno(),),
            stdin=subprocess.DEVNULL,
            env={**os.environ, "PYTHONPATH": path},
            process_group=0,  # a terminal's Ctrl-C is the parent's to handle
        )
        theirs.close()
        self._conn = Connection(ours.detach())
        self._send(
            (
                "start",
                str(out),
                run_id,
                bytes(config_json),
                dict(metadata),
                sim_step_ns,
                os.getpid(),
            )
        )

    @property
    def pid(self) -> int:
        """The child's process id."""
        return self._process.pid

    @property
    def recorded(self) -> int:
        """Valid messages written (known once closed)."""
        return self._finished().recorded

    @property
    def carried(self) -> int:
        """Telemetry messages that came inside a command (known once closed)."""
        return self._finished().carried

    def _finished(self) -> RecorderCounts:
        if self.counts is None:
            raise RuntimeError("the recorder process has not finished the file")
        return self.counts

    def attach(self, bus: Bus) -> None:
        """Subscribe to every key of the run (``swarm/<run>/**``) on ``bus``."""
        self._subscriptions.append(bus.subscribe(keys.all_keys(self.run_id), self.on_message))

    def on_message(self, key: str, payload: bytes) -> None:
        self._batch.append((key, payload, self._publish_time_ns()))
        if len(self._batch) >= BATCH_MESSAGES:
            self.flush()

    def flush(self) -> None:
        """Send what has been received since the last flush."""
        if not self._batch:
            return
        batch, self._batch = self._batch, []
        self._send(("batch", batch))

    def _send(self, item: tuple[object, ...]) -> None:
        """Send one item whole: Ctrl-C (SIGINT) is held while it is written and raised after,
        so the child never waits for the rest of a message cut in two."""
        main = threading.current_thread() is threading.main_thread()
        if main:
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            self._conn.send(item)
        except OSError as exc:  # BrokenPipeError, ConnectionResetError
            raise self._ended("before the run did") from exc
        finally:
            if main:
                signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})

    def _ended(self, when: str) -> RecorderProcessError:
        """The error for a child that ended ``when``: how it ended, and whether it left a
        file for ``swarm log recover``."""
        try:
            code: int | None = self._process.wait(5.0)
        except subprocess.TimeoutExpired:
            code = None
        if code is None:
            how = "still running"
        elif code < 0:
            how = f"killed by {signal.Signals(-code).name}"
        else:
            how = f"exit code {code}: its error is logged above"
        try:
            written = self._out.stat().st_size > 0
        except OSError:
            written = False
        hint = f"; `swarm log recover {self._out}` reads what it wrote" if written else ""
        return RecorderProcessError(f"the recorder process ended ({how}) {when}{hint}")

    def close(self, *, status: str = "ok", error: str | None = None) -> RecorderCounts:
        """Send the rest, have the child finish the file with ``status`` and wait for it;
        idempotent (the first call's counts)."""
        if self._closed:
            if self.counts is None:
                raise RecorderProcessError("the recorder process did not finish the file")
            return self.counts
        self._closed = True
        for sub in self._subscriptions:
            sub.close()
        try:
            self.flush()
            self._send(("close", status, error))
            if not self._conn.poll(JOIN_S):
                raise RecorderProcessError(f"the recorder process did not finish in {JOIN_S:.0f} s")
            recorded, carried = self._conn.recv()
        except (EOFError, OSError) as exc:
            raise self._ended("before finishing the file") from exc
        finally:
            self._conn.close()
            try:
                self._process.wait(5.0)
            except subprocess.TimeoutExpired:  # it has answered or failed: nothing to lose
                self._process.kill()
                self._process.wait()
        self.counts = RecorderCounts(recorded=recorded, carried=carried)
        return self.counts

    def __enter__(self) -> RecorderProcess:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc is None:
            self.close(status="ok")
            return
        status, error = ending(exc)
        try:
            self.close(status=status, error=error)
        except RecorderProcessError:
            _log.exception("the recording could not be finished")


def _serve(conn: Connection) -> None:
    """The child: a ("start", ...) message, then replay each batch into a Recorder of the
    file it names; finish at ("close", status, error), or, when the parent has gone, once
    what it had sent is read."""
    from swarm.run.parent_death import die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent says how the recording ends

    def parent_gone(_signum: int = 0, _frame: object = None) -> None:
        # Read on without waiting: what the parent sent is still on the socket, then a
        # would-block (or a message cut short) ends the loop below.
        os.set_blocking(conn.fileno(), False)

    signal.signal(signal.SIGTERM, parent_gone)  # its death signal (or a kill by PID)
    _, out, run_id, config_json, metadata, sim_step_ns, parent_pid = conn.recv()
    die_with_parent()
    if os.getppid() != parent_pid:  # it died before the death signal was asked for
        parent_gone()
    receipt = [0]
    with open(out, "wb") as stream:
        recorder = Recorder(
            stream,
            run_id=run_id,
            config_json=config_json,
            metadata=metadata,
            log_time_ns=lambda: receipt[0],  # the publish time the parent read at receipt
            sim_step_ns=sim_step_ns,
        )
        status, error = "failed", "the recorder's parent went away"
        try:
            while True:
                try:
                    item = conn.recv()
                except (EOFError, OSError):  # the parent went: finish what was received
                    break
                if item[0] == "close":
                    _, status, error = item
                    break
                for key, payload, publish_ns in item[1]:
                    receipt[0] = publish_ns
                    recorder.on_message(key, payload)
        except BaseException as exc:
            status, error = "failed", f"{type(exc).__name__}: {exc}"
            raise
        finally:
            signal.signal(signal.SIGTERM, signal.SIG_IGN)  # nothing cuts the finish short
            recorder.close(status=status, error=error)
    with contextlib.suppress(OSError):  # a parent that went needs no counts
        conn.send((recorder.recorded, recorder.carried))


if __name__ == "__main__":
    _serve(Connection(int(sys.argv[1])))
