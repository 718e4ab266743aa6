"""The one log record of distributed's ``sync`` race that the sweep drops
(swarm/run/cluster.py, ``SyncCancelRace``): that NameError from that function, nothing else."""

from __future__ import annotations

import logging
import sys
from types import TracebackType

from swarm.run.cluster import SyncCancelRace

ExcInfo = tuple[type[BaseException], BaseException, TracebackType]


def _raised_in(module: str, source: str) -> ExcInfo:
    """The exc_info of calling ``cancel()`` defined by ``source`` in a module named ``module``."""
    namespace: dict[str, object] = {"__name__": module}
    exec(compile(source, f"<{module}>", "exec"), namespace)  # the test's own code
    try:
        namespace["cancel"]()  # type: ignore[operator]
    except NameError:
        info = sys.exc_info()
        assert info[0] is not None and info[1] is not None and info[2] is not None
        return info  # type: ignore[return-value]
    raise AssertionError("cancel() did not raise")


# distributed.utils.sync's shape: a free variable read before it was ever assigned
RACE = """
def _sync():
    future: object
    def cancel():
        if future is not None:
            pass
    return cancel
cancel = _sync()
"""


def _record(exc_info: ExcInfo) -> logging.LogRecord:
    return logging.LogRecord(
        "tornado.application", logging.ERROR, __file__, 1, "Exception in callback", (), exc_info
    )


def test_the_race_in_distributed_sync_is_dropped() -> None:
    race = _raised_in("distributed.utils", RACE)
    assert "cannot access free variable 'future'" in str(race[1])
    assert SyncCancelRace().filter(_record(race)) is False


def test_the_same_error_elsewhere_and_other_records_are_kept() -> None:
    elsewhere = _raised_in("swarm.run.sweep", RACE)
    assert SyncCancelRace().filter(_record(elsewhere)) is True
    other = _raised_in("distributed.utils", "def cancel():\n    return undefined_name\n")
    assert SyncCancelRace().filter(_record(other)) is True
    plain = logging.LogRecord("tornado.application", logging.ERROR, __file__, 1, "x", (), None)
    assert SyncCancelRace().filter(plain) is True
