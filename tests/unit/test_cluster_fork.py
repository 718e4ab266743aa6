"""The LocalCluster's at-fork hook (swarm/run/cluster.py) resets the signals of its forked
workers only while a LocalCluster of this process is up: an at-fork hook cannot be removed,
and it also runs for every later ``subprocess.Popen`` with a ``preexec_fn`` (the launcher's
children), whose SIGINT must stay the default."""

from __future__ import annotations

import signal
from collections.abc import Iterator

import pytest

from swarm.run import cluster as cl


@pytest.fixture
def handlers() -> Iterator[None]:
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    yield
    for sig, handler in before.items():
        signal.signal(sig, handler)


def _mine(_signum: int, _frame: object) -> None:
    """A handler of the test's own."""


def test_the_hook_acts_only_while_a_cluster_forks_workers(
    handlers: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    signal.signal(signal.SIGINT, _mine)
    signal.signal(signal.SIGTERM, _mine)
    monkeypatch.setattr(cl, "_forking_workers", False)
    cl._reset_worker_signals()
    assert signal.getsignal(signal.SIGINT) is _mine and signal.getsignal(signal.SIGTERM) is _mine
    monkeypatch.setattr(cl, "_forking_workers", True)
    cl._reset_worker_signals()
    assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


def test_the_cluster_stops_forking_workers_when_its_executor_ends(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def cannot_start(_workers: int) -> None:
        assert cl._forking_workers  # the hook is on while the cluster starts
        raise RuntimeError("no cluster today")

    monkeypatch.setattr(cl, "_local_cluster", cannot_start)
    with (
        pytest.raises(RuntimeError, match="no cluster today"),
        cl.dask_executor(cl.parse_cluster("local:2")),
    ):
        raise AssertionError("started")
    assert not cl._forking_workers
