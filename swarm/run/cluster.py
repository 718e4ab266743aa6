"""Sweeps on a Dask cluster: ``swarm sweep --cluster ADDRESS`` (docs/sweeps.md).

``ADDRESS`` is a running scheduler (``tcp://host:port``, ``tls://...``) or ``local:K``: a
LocalCluster of K worker processes on 127.0.0.1 (one thread each, no dashboard, every port
kernel-picked), started here and closed on the way out, also on Ctrl-C or an error.

One run is one Dask task (:func:`run_on_worker`): the whole run executes in one worker process
(a sweep run is an in-process lockstep simulation, :func:`swarm.run.sim.run_sim`), writing its
recording and record into the sweep's directory, which every worker must see under the same
absolute path (a shared filesystem). The record comes back to the client, which draws the
progress bar and writes ``summary.csv`` / ``summary.json`` and the plots exactly as for
``--jobs`` (:func:`swarm.run.sweep.run_sweep`). A worker lost mid-sweep loses its running runs;
the scheduler runs them again on another worker, and a run is recorded once: each attempt
records under its own partial name and renames it (:func:`swarm.run.sweep.partial_path`), and
an attempt that finds the run's record already written (its first attempt finished just before
the worker died) returns that record (docs/sweeps.md, "A lost worker"; docs/decisions.md,
"Sweeps on Dask").

Dask is an extra (``pip install 'uav-swarm-sil[cluster]'``) and is imported only when a cluster
is used, by this module alone.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import importlib.util
import logging
import os
import re
import signal
import threading
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING

from swarm.run.sweep import (
    Record,
    RunSpec,
    execute_run,
    failed_record,
    load_record,
    stop_runs_in_this_process,
)

if TYPE_CHECKING:
    from distributed import Client, LocalCluster

_log = logging.getLogger(__name__)
INSTALL_HINT = "pip install 'uav-swarm-sil[cluster]'"
LOCAL_PREFIX = "local:"
CONNECT_TIMEOUT_S = 30.0
"""How long the client tries to reach a scheduler before giving up."""
LOCAL_WORKER_CONFIG: dict[str, object] = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.worker.multiprocessing-method": "fork",
}
"""Dask settings of ``local:K`` (its scheduler and workers): no statistical profiler (a thread
sampling the run's stack every 10 ms, for a dashboard that is off), and the event loop's
health tick, the system monitor and the memory monitor at 1 s, 5 s, 1 s instead of 20 ms,
500 ms, 100 ms. Each wake-up of a worker's event loop takes the GIL from the thread that runs
the simulation; on a loaded machine (the OS preempting the holder) that costs the run time.
docs/sweeps.md recommends the same for workers of one's own.

The workers are forked from the client, which has imported Dask and the run's code
(:data:`WORKER_MODULES`) before: a worker starts with nothing left to import, where a spawned
one imports the CLI, Dask and the simulation again, each of K at once (seconds of CPU on a
small machine; docs/sweeps.md, "On a LocalCluster"; docs/decisions.md, "Forked LocalCluster
workers")."""
WORKER_MODULES: tuple[str, ...] = ("swarm.run.sim",)
"""What a run imports, imported by the client before it forks the workers."""
_SCHEME = re.compile(r"^[a-z][a-z0-9+.-]*://\S+$")


class ClusterError(Exception):
    """A ``--cluster`` that cannot be used: malformed, Dask missing (bad input: exit 2)."""


class ClusterUnreachableError(Exception):
    """The scheduler named by ``--cluster`` did not answer (exit 1)."""


@dataclass(frozen=True)
class ClusterAddress:
    """A parsed ``--cluster``: a scheduler's address, or a LocalCluster of ``local_workers``."""

    scheduler: str | None = None
    local_workers: int | None = None

    def __str__(self) -> str:
        return self.scheduler or f"{LOCAL_PREFIX}{self.local_workers}"


def parse_cluster(text: str) -> ClusterAddress:
    """``local:K`` (K >= 1) or ``scheme://host:port``; ClusterError naming the forms else."""
    value = text.strip()
    if value.startswith(LOCAL_PREFIX):
        count = value.removeprefix(LOCAL_PREFIX)
        if not count.isdigit() or int(count) < 1:
            raise ClusterError(
                f"--cluster {text!r}: local:K needs a number of workers K >= 1 (local:2)"
            )
        return ClusterAddress(local_workers=int(count))
    if not _SCHEME.match(value):
        raise ClusterError(
            f"--cluster {text!r}: expected a scheduler address (tcp://host:port) or local:K"
        )
    return ClusterAddress(scheduler=value)


def require_dask() -> None:
    """ClusterError with the install command when ``distributed`` is not installed."""
    if importlib.util.find_spec("distributed") is None:
        raise ClusterError(f"--cluster needs Dask, which is not installed: {INSTALL_HINT}")


def run_on_worker(spec: RunSpec) -> Record:
    """The task of one run, on a worker: the record a finished earlier attempt wrote, else
    :func:`~swarm.run.sweep.execute_run` (which writes it)."""
    stored = load_record(spec)
    return stored if stored is not None else execute_run(spec)


def absolute(spec: RunSpec) -> RunSpec:
    """``spec`` with its files named from the root (the workers' working directories differ
    from the client's; the shared filesystem has the same absolute paths everywhere)."""
    return dataclasses.replace(spec, mcap=spec.mcap.absolute(), record=spec.record.absolute())


class SyncCancelRace(logging.Filter):
    """Drops one log record of a known race in distributed's ``sync`` (seen with 2026.11): a
    Ctrl-C (or the sweep's SIGTERM, raised as one) that lands before ``sync`` has made its
    future makes its ``cancel`` callback raise NameError ("cannot access free variable
    'future'"), which tornado logs as an error with a traceback. The interrupt itself goes on
    as it should; only that record, from that function, is dropped."""

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        if not isinstance(exc, NameError) or "'future'" not in str(exc):
            return True
        tb = exc.__traceback__
        while tb is not None and tb.tb_next is not None:
            tb = tb.tb_next
        frame = tb.tb_frame if tb is not None else None
        return not (
            frame is not None
            and frame.f_code.co_name == "cancel"
            and frame.f_globals.get("__name__") == "distributed.utils"
        )


_SYNC_CANCEL_RACE = SyncCancelRace()


class DaskExecutor:
    """A :class:`~swarm.run.sweep.RunExecutor` on a connected Dask client (and the LocalCluster
    started for it, if any, which it closes)."""

    def __init__(self, client: Client, cluster: LocalCluster | None = None) -> None:
        self.client = client
        self.cluster = cluster
        logging.getLogger("tornado.application").addFilter(_SYNC_CANCEL_RACE)
        self._closer: threading.Thread | None = None
        self._log_level = logging.getLogger("distributed").level
        """Dask's log level before, restored once closed (:func:`_quiet_distributed`)."""

    def close_in_background(self) -> None:
        """Start closing the client and the LocalCluster (its workers take seconds to stop) in
        a thread, so the caller writes the summary and plots meanwhile; leaving
        :func:`dask_executor` waits for it."""
        if self._closer is None:
            self._closer = threading.Thread(target=self._close, name="dask-close")
            self._closer.start()

    def finish(self) -> None:
        """Close now, or wait for :meth:`close_in_background` to have closed."""
        self.close_in_background()
        assert self._closer is not None
        self._closer.join()

    def _close(self) -> None:
        if self.cluster is not None:
            self._on_workers(_quiet_distributed)
            _quiet_distributed()
        try:
            self.client.close()
        finally:
            try:
                if self.cluster is not None:
                    self.cluster.close()
            finally:
                logging.getLogger("distributed").setLevel(self._log_level)
                logging.getLogger("tornado.application").removeFilter(_SYNC_CANCEL_RACE)

    def run_all(
        self, pending: Sequence[RunSpec], on_record: Callable[[Record], None] | None
    ) -> dict[str, Record]:
        """Submit every run (a key unique to this sweep, so two sweeps on one scheduler never
        share a task), then take the records as they come; a run whose task failed for want
        of a worker (KilledWorker after the scheduler's allowed failures) is recorded as
        failed, as a dead pool process is with ``--jobs``. Ctrl-C cancels what is queued."""
        from distributed import as_completed

        token = uuid.uuid4().hex[:12]
        specs = [absolute(spec) for spec in pending]
        futures = {
            self.client.submit(
                run_on_worker, spec, key=f"swarm-sweep-{spec.name}-{token}", pure=False
            ): spec
            for spec in specs
        }
        results: dict[str, Record] = {}
        try:
            for future in as_completed(futures):
                spec = futures[future]
                try:
                    record: Record = future.result()
                except Exception as exc:  # KilledWorker, a worker without the package, ...
                    record = failed_record(spec, exc)
                results[spec.name] = record
                if on_record is not None:
                    on_record(record)
        except BaseException:
            if self.cluster is not None:
                _quiet_distributed()
            self.client.cancel(list(futures))
            if self.cluster is not None:
                self._stop_running_runs()
            raise
        return results

    def _stop_running_runs(self) -> None:
        """The LocalCluster's workers stop their runs within one control period
        (:func:`_stop_worker`), so that they are idle when the cluster closes. A scheduler of
        one's own is left alone: its running runs finish (docs/sweeps.md, "Ctrl-C and
        SIGTERM")."""
        self._on_workers(_stop_worker)

    def _on_workers(self, function: Callable[[], None]) -> None:
        try:
            self.client.run(function)
        except Exception:  # a worker already gone: the cluster's close stops the rest
            _log.debug("could not run %s on the workers", function.__name__, exc_info=True)


def _quiet_distributed() -> None:
    """Dask's own logs off in this process (a LocalCluster's client, scheduler and nannies, or
    one of its workers) for its close: all they would say is about the close (a worker's
    heartbeat that met the scheduler's retirement of it, a result being fetched when its task
    was cancelled), printed as errors with tracebacks."""
    logging.getLogger("distributed").setLevel(logging.CRITICAL + 1)


def _stop_worker() -> None:
    """On a worker, when the sweep is interrupted: its runs stop within one control period
    (:func:`~swarm.run.sweep.stop_runs_in_this_process`), its logs are off for the close."""
    stop_runs_in_this_process()
    _quiet_distributed()


def _reset_worker_signals() -> None:
    """In a worker just forked from the client: SIGINT ignored (a terminal's Ctrl-C reaches
    the whole process group; the client stops the workers in order, as the ``--jobs`` pool's
    workers ignore it, swarm/run/sweep.py) and SIGTERM back to its default (the nanny's and
    anyone's stop), whatever handlers the client has (the CLI's, swarm/cli/interrupts.py).

    Only while a LocalCluster of this process is up (:data:`_forking_workers`): an at-fork
    hook cannot be removed, and it also runs for every ``subprocess.Popen`` with a
    ``preexec_fn`` (the launcher's children, whose SIGINT must stay the default)."""
    if not _forking_workers:
        return
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


_fork_hook_registered = False
_forking_workers = False
"""True while :func:`dask_executor` holds a LocalCluster: the forks are its workers."""


def _prepare_fork() -> None:
    """Import :data:`WORKER_MODULES` and register :func:`_reset_worker_signals` to run in every
    child this process forks (once per process; only the LocalCluster's workers are forked
    here, the ``--jobs`` pool spawns)."""
    global _fork_hook_registered, _forking_workers
    _forking_workers = True  # until dask_executor's end
    for name in WORKER_MODULES:
        importlib.import_module(name)
    if not _fork_hook_registered:
        os.register_at_fork(after_in_child=_reset_worker_signals)
        _fork_hook_registered = True


def _local_cluster(workers: int) -> LocalCluster:
    """``local:K``: K worker processes of one thread on 127.0.0.1, every port kernel-picked."""
    from distributed import LocalCluster

    return LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        scheduler_port=0,
        dashboard_address=None,  # no dashboard; the scheduler's HTTP routes (health,
        # metrics) on a port the kernel picks, not Dask's default 8787
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
        silence_logs=logging.ERROR,
    )


@contextmanager
def dask_executor(address: ClusterAddress) -> Iterator[DaskExecutor]:
    """Connect to ``address`` (starting the LocalCluster of ``local:K``), yield the executor,
    and close the client and any cluster started here on the way out, whatever the way."""
    require_dask()
    import dask
    from distributed import Client

    global _forking_workers
    try:
        cluster: LocalCluster | None = None
        with contextlib.ExitStack() as settings:
            try:
                if address.local_workers is not None:
                    # For the cluster's life: a worker the nanny restarts is forked too.
                    settings.enter_context(dask.config.set(LOCAL_WORKER_CONFIG))
                    _prepare_fork()
                    cluster = _local_cluster(address.local_workers)
                    client = Client(cluster)
                else:
                    try:
                        client = Client(address.scheduler, timeout=CONNECT_TIMEOUT_S)
                    except (OSError, TimeoutError) as exc:
                        raise ClusterUnreachableError(
                            f"--cluster {address}: no Dask scheduler answered within "
                            f"{CONNECT_TIMEOUT_S:.0f} s ({type(exc).__name__}: {exc})"
                        ) from None
            except BaseException:
                if cluster is not None:
                    cluster.close()
                raise
            executor = DaskExecutor(client, cluster)
            try:
                yield executor
            finally:
                executor.finish()
    finally:
        _forking_workers = False  # later forks are not this cluster's workers
