"""The recorder's chunk policy (swarm/recording/chunk_policy.py): what is on disk, and when.

Every check reads what the output stream holds *before* the recorder is closed - what a
SIGKILL at that moment would leave - with the mcap library's own linear reader.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import json
from pathlib import Path
from typing import IO, Any

import pytest
from mcap.exceptions import McapError
from mcap.records import Attachment, Header, Metadata
from mcap.records import Message as McapMessage
from mcap.stream_reader import StreamReader

from swarm.core import keys
from swarm.core.messages import Clock, Event, encode
from swarm.recording.chunk_policy import DEFAULT_CHUNK_LIMITS, ChunkAge, ChunkLimits
from swarm.recording.writer import CONFIG_ATTACHMENT, RUN_METADATA, Recorder

RUN = "chunk-run"
CONFIG = json.dumps({"scenario": "line"}).encode()


class FakeWall:
    """A wall clock that moves only when told to, seconds."""

    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


def on_disk(data: bytes) -> list[Any]:
    """The records a reader gets from ``data``, a stream cut wherever the writer stopped."""
    records: list[Any] = []
    # The cut ends the read: everything before it is what a recover would keep.
    with contextlib.suppress(McapError, EOFError, ValueError):
        records.extend(StreamReader(io.BytesIO(data)).records)
    return records


def steps_on_disk(data: bytes) -> int:
    return sum(isinstance(r, McapMessage) for r in on_disk(data))


def clock(step: int, t_s: float) -> bytes:
    return encode(Clock(publisher="world", step=step, seq=step, t_s=t_s, state="running"))


def recorder(output: IO[bytes], wall: FakeWall, **kwargs: Any) -> Recorder:
    return Recorder(
        output,
        run_id=RUN,
        config_json=CONFIG,
        metadata={"seed": "1"},
        log_time_ns=itertools.count(1_000, 10).__next__,
        wall_clock_s=wall,
        **kwargs,
    )


# -- ChunkAge alone ---------------------------------------------------------------------------


def test_an_empty_chunk_is_never_due() -> None:
    wall = FakeWall()
    age = ChunkAge(ChunkLimits(max_age_wall_s=0.5, max_age_sim_s=0.5), wall)
    wall.now_s += 10.0
    assert age.empty and not age.due()


def test_wall_age_counts_from_the_first_message() -> None:
    wall = FakeWall()
    age = ChunkAge(ChunkLimits(max_age_wall_s=0.5, max_age_sim_s=0.5), wall)
    wall.now_s += 3.0  # time before the first message does not count
    assert not age.added()
    wall.now_s += 0.25
    assert not age.added() and not age.due()
    wall.now_s += 0.25
    assert age.due() and age.added()
    age.closed()
    assert age.empty and not age.due()
    assert not age.added()  # a new chunk starts its own clock


def test_sim_age_counts_between_the_chunks_clocks() -> None:
    wall = FakeWall()
    age = ChunkAge(ChunkLimits(max_age_wall_s=100.0, max_age_sim_s=0.5), wall)
    assert not age.added()  # a message without a clock: no simulated time yet
    assert not age.added(sim_t_s=7.0)
    assert not age.added(sim_t_s=7.25)
    assert not age.added()
    assert age.added(sim_t_s=7.5)
    age.closed()
    assert not age.added(sim_t_s=7.75)  # measured from the new chunk's first clock


@pytest.mark.parametrize("bad", [0.0, -1.0, float("inf"), float("nan")])
def test_limits_must_be_finite_and_positive(bad: float) -> None:
    with pytest.raises(ValueError, match="max_age_wall_s"):
        ChunkLimits(max_age_wall_s=bad)
    with pytest.raises(ValueError, match="max_age_sim_s"):
        ChunkLimits(max_age_sim_s=bad)


# -- the recorder on an in-memory stream ------------------------------------------------------


@pytest.mark.parametrize("buffering", [-1, 0])
def test_header_config_and_run_metadata_are_on_disk_at_once(tmp_path: Path, buffering: int) -> None:
    path = tmp_path / "up.mcap"
    with open(path, "wb", buffering=buffering) as f:
        rec = recorder(f, FakeWall())
        records = on_disk(path.read_bytes())  # the recorder is up, nothing recorded, not closed
        assert isinstance(records[0], Header) and records[0].profile == "swarm"
        attachments = [r for r in records if isinstance(r, Attachment)]
        assert [(a.name, a.data) for a in attachments] == [(CONFIG_ATTACHMENT, CONFIG)]
        metadata = [r for r in records if isinstance(r, Metadata)]
        assert [(m.name, m.metadata["run_id"]) for m in metadata] == [(RUN_METADATA, RUN)]
        rec.close()


def test_a_chunk_goes_to_disk_when_it_is_half_a_second_old_on_the_wall() -> None:
    out, wall = io.BytesIO(), FakeWall()
    rec = recorder(out, wall, chunk_limits=ChunkLimits(max_age_wall_s=0.5, max_age_sim_s=1e9))
    key = keys.clock(RUN)
    for step in range(4):  # wall age 0.0 .. 0.375 s (exact binary fractions): the chunk stays open
        rec.on_message(key, clock(step, 0.0))
        wall.now_s += 0.125
    assert steps_on_disk(out.getvalue()) == 0
    rec.on_message(key, clock(4, 0.0))  # wall age 0.5 s
    assert steps_on_disk(out.getvalue()) == 5
    assert rec.chunks_closed_by_age == 1
    rec.on_message(key, clock(5, 0.0))
    assert steps_on_disk(out.getvalue()) == 5  # a new chunk, open
    rec.close()
    assert steps_on_disk(out.getvalue()) == 6


def test_a_chunk_goes_to_disk_when_it_spans_half_a_second_of_flight() -> None:
    out, wall = io.BytesIO(), FakeWall()  # the wall clock never moves: only flight time counts
    rec = recorder(out, wall, chunk_limits=ChunkLimits(max_age_wall_s=1e9, max_age_sim_s=0.5))
    key = keys.clock(RUN)
    for step in range(4):  # 0.0 .. 0.375 s of flight
        rec.on_message(key, clock(step, step * 0.125))
        event = Event(publisher="agent/1", step=step, seq=step, t_s=0.0, kind="x", detail="y")
        rec.on_message(keys.events(RUN), encode(event))
    assert steps_on_disk(out.getvalue()) == 0
    rec.on_message(key, clock(4, 0.5))
    assert steps_on_disk(out.getvalue()) == 13  # 5 clocks, 4 events and their 4 log lines
    rec.close()


def test_an_idle_chunk_goes_to_disk_on_the_periodic_check() -> None:
    out, wall = io.BytesIO(), FakeWall()
    rec = recorder(out, wall, chunk_limits=ChunkLimits(max_age_wall_s=0.5, max_age_sim_s=0.5))
    assert not rec.flush_if_due()  # nothing to write
    rec.on_message(keys.clock(RUN), clock(0, 0.0))
    wall.now_s += 0.375
    assert not rec.flush_if_due() and steps_on_disk(out.getvalue()) == 0
    wall.now_s += 0.125
    assert rec.flush_if_due() and steps_on_disk(out.getvalue()) == 1
    assert not rec.flush_if_due()  # the chunk is written: nothing more is due
    rec.close()
    assert not rec.flush_if_due()  # closed: a no-op


def test_age_chunks_leave_a_complete_file_with_every_message() -> None:
    out, wall = io.BytesIO(), FakeWall()
    rec = recorder(out, wall, chunk_limits=DEFAULT_CHUNK_LIMITS)
    key = keys.clock(RUN)
    for step in range(50):
        rec.on_message(key, clock(step, step * 0.125))
        wall.now_s += 0.0625
    rec.close()
    assert rec.chunks_closed_by_age == 10  # closed by flight time, every 0.5 s: 5 steps each
    records = on_disk(out.getvalue())
    steps = [json.loads(r.data)["step"] for r in records if isinstance(r, McapMessage)]
    assert steps == list(range(50))


def test_without_limits_chunks_close_by_size_only() -> None:
    out, wall = io.BytesIO(), FakeWall()  # swarm sim: no chunk_limits
    rec = recorder(out, wall)
    key = keys.clock(RUN)
    for step in range(50):
        rec.on_message(key, clock(step, step * 0.125))
        wall.now_s += 0.0625
    assert not rec.flush_if_due()
    assert steps_on_disk(out.getvalue()) == 0 and rec.chunks_closed_by_age == 0
    rec.close()
    assert steps_on_disk(out.getvalue()) == 50
