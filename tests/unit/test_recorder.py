"""The MCAP recorder: everything published reaches the file; garbage is noted, never written."""

from __future__ import annotations

import io
import itertools
import json
import logging
import threading
from collections.abc import Callable
from pathlib import Path
from typing import IO

import msgspec
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from swarm.core import keys
from swarm.core.messages import (
    MESSAGE_TYPES,
    Clock,
    Command,
    Event,
    Faults,
    Impairment,
    Message,
    Navigation,
    Plan,
    ReferenceSample,
    Sensors,
    Telemetry,
    Truth,
    VisionMeasurement,
    decode,
    encode,
    json_schema,
)
from swarm.recording import foxglove
from swarm.recording.foxglove_schema import violations
from swarm.recording.writer import (
    Recorder,
    Recording,
    channel_schema,
    read_recording,
    schema_name,
)
from swarm.transport.bus import InMemoryBus, Publisher

RUN = "test-run_1"
CONFIG = json.dumps({"scenario": "line", "n": 3, "dt_s": 0.1}).encode()
META = {"seed": "42", "scenario": "line"}


FOXGLOVE_TOPICS = {  # CONFIG is not a scenario: no formation errors (swarm/recording/foxglove.py)
    foxglove.TRANSFORMS_TOPIC: "foxglove.FrameTransforms",
    foxglove.SCENE_TOPIC: "foxglove.SceneUpdate",
    foxglove.POSES_TOPIC: "foxglove.PosesInFrame",
}


def n_truth(messages: list[tuple[str, Message]]) -> int:
    return sum(isinstance(m, Truth) for _, m in messages)


def n_events(messages: list[tuple[str, Message]]) -> int:
    return sum(isinstance(m, Event) for _, m in messages)


def counter_clock(start: int = 1_000, step: int = 10) -> Callable[[], int]:
    return itertools.count(start, step).__next__


def sample_messages(run_id: str = RUN) -> list[tuple[str, Message]]:
    """Two of every message type (several agents), with per-publisher sequence numbers."""
    world, a1, a2 = (Publisher(InMemoryBus(), n) for n in ("world", "agent/1", "agent/2"))
    nav = Navigation(
        pos_m=(1.0, 2.0, 3.0),
        ground_velocity_mps=(10.0, 0.5, 0.0),
        airspeed_mps=10.2,
        chi_rad=0.05,
        gamma_rad=0.0,
    )
    ref = ReferenceSample(
        pos_m=(0.0, 0.0, 100.0),
        state=(10.0, 0.0, 0.0),
        state_rate=(0.0, 0.0, 0.0),
        input_mps2=(0.0, 0.0, 0.0),
    )
    vision = [VisionMeasurement(target=2, range_m=8.0, azimuth_rad=0.3, elevation_rad=0.01, t_s=0)]
    out: list[tuple[str, Message]] = []
    for step in range(2):
        t = 0.1 * step
        out += [
            (keys.clock(run_id), Clock(publisher="world", step=step, seq=world.next_seq(), t_s=t,
                                       state="running")),
            (keys.truth(run_id), Truth(publisher="world", step=step, seq=world.next_seq(), t_s=t,
                                       states=[(0, 0, 100, 10, 0, 0), (5, 5, 100, 10, 0, 0)],
                                       inputs_mps2=[(0, 0, 0), (0.1, 0, 0)],
                                       wind_mps=[(1, 0, 0), (1, 0, 0)],
                                       reference_pos_m=(0, 0, 100),
                                       reference_state=(10, 0, 0))),
            (keys.sensors(run_id, 1), Sensors(publisher="world", step=step, seq=world.next_seq(),
                                              agent=1, t_s=t, nav=nav, vision=vision,
                                              reference=ref)),
            (keys.sensors(run_id, 2), Sensors(publisher="world", step=step, seq=world.next_seq(),
                                              agent=2, t_s=t, nav=nav, vision=[])),
            (keys.command(run_id, 1), Command(publisher="agent/1", step=step, seq=a1.next_seq(),
                                              agent=1, u_mps2=(0.1, 0.2, 0.3))),
            (keys.plan(run_id, 1), Plan(publisher="agent/1", step=step, seq=a1.next_seq(),
                                        agent=1, inputs_mps2=[(0.1, 0.2, 0.3)] * 3)),
            (keys.telemetry(run_id, 2), Telemetry(publisher="agent/2", step=step,
                                                  seq=a2.next_seq(), agent=2, controller="dmpc",
                                                  solve_ms=1.5, cost=2.5, gains=[1.0, 2.0],
                                                  error=(0, 0, 0, 0, 0, 0), u_mps2=(0, 0, 0),
                                                  neighbours_seen=1)),
            (keys.events(run_id), Event(publisher="world", step=step, seq=world.next_seq(), t_s=t,
                                        kind="fault", detail="wind gust", source="world")),
            (keys.agent_faults(run_id, 2), Faults(publisher="agent/2", step=step,
                                                  seq=a2.next_seq(), t_s=t, impairments=[
                Impairment(link="vision", source=1, target=2, made_step=step, action="lost"),
                Impairment(link="vision", source=3, target=2, made_step=step, action="delayed",
                           delay_s=0.2)])),
        ]  # fmt: skip
    return out


def record(output: IO[bytes], messages: list[tuple[str, Message]], **kwargs: object) -> Recorder:
    bus = InMemoryBus()
    rec = Recorder(
        output, run_id=RUN, config_json=CONFIG, metadata=META, log_time_ns=counter_clock(),
        **kwargs,  # type: ignore[arg-type]
    )  # fmt: skip
    rec.attach(bus)
    for key, message in messages:
        bus.publish(key, encode(message))
    rec.close()
    return rec


def test_sample_covers_every_type() -> None:
    assert {type(m) for _, m in sample_messages()} == set(MESSAGE_TYPES)


def test_record_and_read_back_with_mcap() -> None:
    out = io.BytesIO()
    sent = sample_messages()
    rec = record(out, sent)
    assert rec.recorded == len(sent)
    assert rec.rejected == 0
    assert rec.counts == {k: sum(1 for k2, _ in sent if k2 == k) for k, _ in sent}
    # one per derived channel per Truth, a log line per Event
    derived = len(FOXGLOVE_TOPICS) * n_truth(sent) + n_events(sent)
    assert rec.derived == derived
    assert rec.derived_counts == {
        **dict.fromkeys(FOXGLOVE_TOPICS, n_truth(sent)),
        foxglove.LOG_TOPIC: n_events(sent),
    }

    out.seek(0)
    reader = make_reader(out)
    header = reader.get_header()
    assert header.profile == "swarm"
    assert header.library.startswith("uav-swarm-sil/")

    summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == len(sent) + derived
    distinct_keys = {k for k, _ in sent}
    assert summary.statistics.channel_count == len(distinct_keys) + len(FOXGLOVE_TOPICS) + 1
    assert summary.statistics.schema_count == len(MESSAGE_TYPES) + len(FOXGLOVE_TOPICS) + 1
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}

    all_channels = {c.topic: c for c in summary.channels.values()}
    channels = {t: c for t, c in all_channels.items() if not t.startswith("/foxglove/")}
    assert set(channels) == distinct_keys
    assert set(all_channels) - set(channels) == {*FOXGLOVE_TOPICS, foxglove.LOG_TOPIC}
    for topic, name in {**FOXGLOVE_TOPICS, foxglove.LOG_TOPIC: "foxglove.Log"}.items():
        channel = all_channels[topic]
        assert channel.message_encoding == "json"
        source = keys.events(RUN) if topic == foxglove.LOG_TOPIC else keys.truth(RUN)
        assert channel.metadata == {"derived_from": source}
        schema = summary.schemas[channel.schema_id]
        assert (schema.name, schema.encoding) == (name, "jsonschema")
        assert schema.data == foxglove.SCHEMAS[topic][1]
    for key, channel in channels.items():
        message_type = keys.message_type_for(key)
        assert message_type is not None
        assert channel.message_encoding == "json"
        assert channel.metadata == {"message_type": message_type.__name__}
        schema = summary.schemas[channel.schema_id]
        assert schema.name == schema_name(message_type) == f"swarm.{message_type.__name__}"
        assert schema.encoding == "jsonschema"
        assert schema.data == channel_schema(message_type)
        assert violations(json.loads(schema.data)) == []  # Foxglove's reader takes it

    everything = list(reader.iter_messages(log_time_order=False))
    got = [(s, c, m) for s, c, m in everything if c.topic in distinct_keys]
    assert len(got) == len(sent)
    # The derived messages follow their Truth, with its log time.
    for n, (_, channel, mcap_message) in enumerate(everything):
        if channel.topic == keys.truth(RUN):
            following = everything[n + 1 : n + 1 + len(FOXGLOVE_TOPICS)]
            assert [c.topic for _, c, _ in following] == list(FOXGLOVE_TOPICS)
            assert {m.log_time for _, _, m in following} == {mcap_message.log_time}
    log_times = []
    for (mcap_schema, channel, mcap_message), (key, message) in zip(got, sent, strict=True):
        assert channel.topic == key
        assert mcap_schema is not None and mcap_schema.name == schema_name(type(message))
        assert decode(mcap_message.data, type(message)) == message
        assert mcap_message.sequence == message.seq
        assert mcap_message.publish_time == mcap_message.log_time
        log_times.append(mcap_message.log_time)
    assert log_times == sorted(log_times) and len(set(log_times)) == len(log_times)

    attachments = list(reader.iter_attachments())
    assert [(a.name, a.media_type, a.data) for a in attachments] == [
        ("config.json", "application/json", CONFIG)
    ]
    metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert metadata["run"] == {**META, "run_id": RUN}
    assert metadata["run_end"]["status"] == "ok"
    assert metadata["run_end"]["recorded"] == str(len(sent))
    assert metadata["run_end"]["rejected"] == "0"
    assert metadata["run_end"]["derived"] == str(derived)
    assert "derive_failures" not in metadata["run_end"]


def _check_recording(recording: Recording, sent: list[tuple[str, Message]]) -> None:
    assert recording.config_json == CONFIG
    assert recording.metadata["run"]["run_id"] == RUN
    assert recording.metadata["run_end"]["status"] == "ok"
    assert [(k, m) for k, _, m in recording.messages] == sent
    assert recording.channels == {k: schema_name(type(m)) for k, m in sent}
    assert recording.other_channels == {**FOXGLOVE_TOPICS, foxglove.LOG_TOPIC: "foxglove.Log"}
    assert recording.other_counts == {
        **dict.fromkeys(FOXGLOVE_TOPICS, n_truth(sent)),
        foxglove.LOG_TOPIC: n_events(sent),
    }


def test_read_recording_from_stream_file_and_path(tmp_path: Path) -> None:
    sent = sample_messages()
    out = io.BytesIO()
    record(out, sent)
    out.seek(0)
    _check_recording(read_recording(out), sent)

    path = tmp_path / "run.mcap"
    with open(path, "wb") as f:
        record(f, sent)
    _check_recording(read_recording(path), sent)
    _check_recording(read_recording(str(path)), sent)
    with open(path, "rb") as f:
        assert make_reader(f).get_summary() is not None


def test_unbuffered_file_is_finalised(tmp_path: Path) -> None:
    path = tmp_path / "raw.mcap"
    sent = sample_messages()
    with open(path, "wb", buffering=0) as f:
        assert isinstance(f, io.RawIOBase)
        record(f, sent)
        assert not f.closed  # the recorder never closes its output
    _check_recording(read_recording(path), sent)


def test_small_chunks() -> None:
    out = io.BytesIO()
    sent = sample_messages() * 3
    record(out, sent, chunk_size=512)
    out.seek(0)
    summary = make_reader(out).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.chunk_count > 3
    out.seek(0)
    assert [(k, m) for k, _, m in read_recording(out).messages] == sent


def test_empty_recording() -> None:
    out = io.BytesIO()
    rec = record(out, [])
    assert (rec.recorded, rec.rejected, rec.counts) == (0, 0, {})
    out.seek(0)
    recording = read_recording(out)
    assert recording.messages == [] and recording.channels == {}
    assert recording.other_channels == {} and recording.other_counts == {}
    assert recording.config_json == CONFIG
    assert recording.metadata["run_end"]["recorded"] == "0"


def test_log_time_is_read_at_receipt() -> None:
    times = iter([5, 100, 250, 400, 401])  # start (attachment+metadata), 3 messages, ...
    out = io.BytesIO()
    rec = Recorder(out, run_id=RUN, config_json=b"{}", metadata={}, log_time_ns=times.__next__)
    for key, message in sample_messages()[:3]:
        rec.on_message(key, encode(message))
    rec.close()
    out.seek(0)
    assert [t for _, t, _ in read_recording(out).messages] == [100, 250, 400]


# -- rejection -------------------------------------------------------------------------------

CLOCK7 = Clock(publisher="world", step=7, seq=0, t_s=0.7, state="running")
GARBAGE = [
    (keys.sensors(RUN, 1), b"not json"),
    (keys.command(RUN, 1), encode(CLOCK7)),  # a valid message of the wrong type
    (keys.clock(RUN), encode(CLOCK7).replace(b"0.7", b"1e999")),  # non-finite
    (keys.clock(RUN), b""),
    (keys.alive(RUN, 1), b"{}"),  # our run, not a message key
    (f"{keys.run_prefix(RUN)}/bogus/key", encode(CLOCK7)),
    (keys.clock("other-run"), encode(CLOCK7)),  # a valid message of another run
]


RUN_KEYS = keys.run_prefix(RUN) + "/"


def test_garbage_is_rejected_and_noted(caplog: pytest.LogCaptureFixture) -> None:
    out = io.BytesIO()
    bus = InMemoryBus()
    rec = Recorder(out, run_id=RUN, config_json=CONFIG, metadata=META, log_time_ns=counter_clock())
    rec.attach(bus)
    with caplog.at_level(logging.WARNING, logger="swarm.recording.writer"):
        bus.publish(keys.clock(RUN), encode(CLOCK7))
        for key, payload in GARBAGE:
            if not key.startswith(keys.run_prefix(RUN) + "/"):
                rec.on_message(key, payload)  # the run's subscription would not deliver it
            else:
                bus.publish(key, payload)
        bus.publish(keys.command(RUN, 1), encode(sample_messages()[4][1]))
    rec.close()

    assert rec.rejected == len(GARBAGE)
    assert rec.recorded == 2
    assert rec.counts == {keys.clock(RUN): 1, keys.command(RUN, 1): 1}
    warnings = [r for r in caplog.records if r.name == "swarm.recording.writer"]
    assert len(warnings) == len(GARBAGE)
    assert all(r.levelno == logging.WARNING for r in warnings)

    out.seek(0)
    recording = read_recording(out)
    assert len(recording.messages) == rec.recorded + rec.rejected
    events = [m for k, _, m in recording.messages if k == keys.events(RUN)]
    # The first rejection of each key and reason is an event at once; the rest are counted
    # and go out as one event with the running count at close (docs/admission.md).
    firsts: dict[tuple[str, str], tuple[str, bytes]] = {}
    for key, payload in GARBAGE:
        reason = (
            "undecodable"
            if keys.message_type_for(key) and key.startswith(RUN_KEYS)
            else ("foreign_key")
        )
        firsts.setdefault((key, reason), (key, payload))
    assert len(events) == len(firsts) + 1
    for seq, (event, (key, payload)) in enumerate(zip(events, firsts.values(), strict=False)):
        assert isinstance(event, Event)
        assert event.publisher == "recorder"
        assert event.kind == "rejected_message"
        assert event.source == key and event.count == 1
        assert key in event.detail and f"{len(payload)}-byte" in event.detail
        assert event.seq == seq
        assert (event.step, event.t_s) == (7, 0.7)  # the latest clock seen
    assert [(e.source, e.reason, e.count) for e in events[len(firsts) :]] == [  # type: ignore[attr-defined]
        (keys.clock(RUN), "undecodable", 2)
    ]
    assert set(recording.channels) == {keys.clock(RUN), keys.command(RUN, 1), keys.events(RUN)}
    assert recording.metadata["run_end"]["rejected"] == str(len(GARBAGE))
    assert recording.metadata["run_end"]["recorded"] == "2"


def test_rejection_logging_is_rate_limited(caplog: pytest.LogCaptureFixture) -> None:
    rec = Recorder(io.BytesIO(), run_id=RUN, config_json=b"", metadata={}, log_time_ns=lambda: 0)
    with caplog.at_level(logging.WARNING, logger="swarm.recording.writer"):
        for _ in range(250):
            rec.on_message(keys.clock(RUN), b"x")
    rec.close()
    assert rec.rejected == 250
    assert 10 <= len([r for r in caplog.records if r.name == "swarm.recording.writer"]) <= 13


# -- lifecycle -------------------------------------------------------------------------------


def test_context_manager_failure_still_finalises(tmp_path: Path) -> None:
    path = tmp_path / "failed.mcap"
    sent = sample_messages()[:5]
    bus = InMemoryBus()
    with (
        open(path, "wb") as f,
        pytest.raises(RuntimeError, match="boom"),
        Recorder(
            f, run_id=RUN, config_json=CONFIG, metadata=META, log_time_ns=counter_clock()
        ) as rec,
    ):
        rec.attach(bus)
        for key, message in sent:
            bus.publish(key, encode(message))
        raise RuntimeError("boom")
    assert rec.closed
    rec.close()  # idempotent
    recording = read_recording(path)
    assert recording.metadata["run_end"]["status"] == "failed"
    assert "RuntimeError: boom" in recording.metadata["run_end"]["error"]
    assert [(k, m) for k, _, m in recording.messages] == sent
    with open(path, "rb") as g:
        summary = make_reader(g).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == len(sent) + len(FOXGLOVE_TOPICS) * n_truth(sent)


def test_context_manager_ok() -> None:
    out = io.BytesIO()
    with Recorder(out, run_id=RUN, config_json=CONFIG, metadata=META, log_time_ns=lambda: 1):
        pass
    out.seek(0)
    assert read_recording(out).metadata["run_end"]["status"] == "ok"


def test_close_twice_and_write_after_close(caplog: pytest.LogCaptureFixture) -> None:
    out = io.BytesIO()
    bus = InMemoryBus()
    rec = Recorder(out, run_id=RUN, config_json=CONFIG, metadata=META, log_time_ns=lambda: 1)
    rec.attach(bus)
    rec.close(status="interrupted")
    finished = out.getvalue()
    rec.close()
    bus.publish(keys.clock(RUN), encode(CLOCK7))  # unsubscribed: never reaches the recorder
    assert rec.ignored_after_close == 0
    with caplog.at_level(logging.WARNING, logger="swarm.recording.writer"):
        rec.on_message(keys.clock(RUN), encode(CLOCK7))
        rec.on_message(keys.clock(RUN), encode(CLOCK7))
    assert rec.ignored_after_close == 2
    assert len([r for r in caplog.records if "closed" in r.getMessage()]) == 1
    assert out.getvalue() == finished
    assert rec.recorded == 0
    with pytest.raises(RuntimeError):
        rec.attach(bus)
    out.seek(0)
    assert read_recording(out).metadata["run_end"]["status"] == "interrupted"


def test_invalid_run_id() -> None:
    with pytest.raises(ValueError):
        Recorder(io.BytesIO(), run_id="a/b", config_json=b"", metadata={}, log_time_ns=lambda: 0)


def test_concurrent_writers() -> None:
    out = io.BytesIO()
    rec = Recorder(out, run_id=RUN, config_json=CONFIG, metadata={}, log_time_ns=counter_clock())
    n_threads, n = 4, 200
    barrier = threading.Barrier(n_threads)

    def worker(agent: int) -> None:
        barrier.wait()
        for seq in range(n):
            cmd = Command(
                publisher=f"agent/{agent}", step=seq, seq=seq, agent=agent, u_mps2=(0, 0, 0)
            )
            rec.on_message(keys.command(RUN, agent), encode(cmd))

    threads = [threading.Thread(target=worker, args=(a,)) for a in range(1, n_threads + 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    rec.close()
    assert rec.recorded == n_threads * n
    out.seek(0)
    recording = read_recording(out)
    assert len(recording.messages) == n_threads * n
    for agent in range(1, n_threads + 1):
        mine = [m.seq for k, _, m in recording.messages if k == keys.command(RUN, agent)]
        assert mine == list(range(n))
    assert [t for _, t, _ in recording.messages] == sorted(t for _, t, _ in recording.messages)


# -- property: nothing valid is ever dropped -------------------------------------------------

SAMPLES = sample_messages()


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    items=st.lists(
        st.one_of(
            st.sampled_from(SAMPLES).map(lambda km: (km[0], encode(km[1]), True)),
            st.tuples(st.sampled_from([k for k, _ in SAMPLES]), st.binary(max_size=40)).map(
                lambda kp: (kp[0], kp[1], False)
            ),
        ),
        max_size=30,
    )
)
def test_every_valid_message_is_recorded(items: list[tuple[str, bytes, bool]]) -> None:
    """Every valid message verbatim, except a byte-for-byte repeat of the last payload on its
    key: a duplicate, counted among the rejections and not written again (docs/admission.md)."""
    out = io.BytesIO()
    rec = Recorder(out, run_id=RUN, config_json=CONFIG, metadata={}, log_time_ns=counter_clock())
    for key, payload, _ in items:
        rec.on_message(key, payload)
    rec.close()
    last: dict[str, bytes] = {}
    fresh = []
    for key, payload, ok in items:
        fresh.append(ok and last.get(key) != payload)
        last[key] = payload
    valid = [(k, p) for (k, p, _ok), new in zip(items, fresh, strict=True) if new]
    assert rec.recorded == len(valid)
    assert rec.rejected == len(items) - len(valid)
    out.seek(0)
    raw = [
        (c.topic, m.data)
        for _, c, m in make_reader(out).iter_messages(log_time_order=False)
        if not c.topic.startswith(foxglove.TOPIC_PREFIX)
    ]
    out.seek(0)
    decoded = [m for _, _, m in read_recording(out).messages]
    is_note = [isinstance(m, Event) and m.publisher == "recorder" for m in decoded]
    assert len(raw) == len(decoded) == len(valid) + sum(is_note)
    assert [kp for kp, note in zip(raw, is_note, strict=True) if not note] == valid  # verbatim
    # Each key and reason's newest note carries its running count (docs/admission.md).
    newest = {(m.source, m.reason): m.count for m in decoded if isinstance(m, Event)}
    assert sum(newest.values()) == rec.rejected


# -- derived channels and foreign channels ---------------------------------------------------


def test_a_failing_derivation_costs_no_swarm_message(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    def broken(self: foxglove.FoxgloveDeriver, truth: Truth, log_time_ns: int) -> list[object]:
        raise RuntimeError("no views today")

    monkeypatch.setattr(foxglove.FoxgloveDeriver, "derive", broken)
    out = io.BytesIO()
    sent = sample_messages()
    with caplog.at_level(logging.ERROR, logger="swarm.recording.writer"):
        rec = record(out, sent)
    # the events' log lines are derived by derive_event, which still works
    assert (rec.recorded, rec.derived, rec.derive_failures) == (
        len(sent),
        n_events(sent),
        n_truth(sent),
    )
    assert len([r for r in caplog.records if "no views today" in r.getMessage() + str(r.exc_info)])
    out.seek(0)
    recording = read_recording(out)
    assert [(k, m) for k, _, m in recording.messages] == sent
    assert recording.other_channels == {foxglove.LOG_TOPIC: "foxglove.Log"}
    assert recording.metadata["run_end"]["derive_failures"] == str(n_truth(sent))


def _foreign_file(schema_name_: str | None, topic: str) -> io.BytesIO:
    """A file with one of our Clock messages and one message on a foreign channel."""
    from mcap.writer import Writer

    out = io.BytesIO()
    writer = Writer(out)
    writer.start()
    clock_schema = writer.register_schema(
        name=schema_name(Clock), encoding="jsonschema", data=json_schema(Clock)
    )
    clock_channel = writer.register_channel(
        topic=keys.clock(RUN), message_encoding="json", schema_id=clock_schema
    )
    foreign_schema = (
        0
        if schema_name_ is None
        else writer.register_schema(name=schema_name_, encoding="jsonschema", data=b"{}")
    )
    foreign = writer.register_channel(
        topic=topic, message_encoding="json", schema_id=foreign_schema
    )
    writer.add_message(clock_channel, log_time=1, data=encode(CLOCK7), publish_time=1)
    writer.add_message(foreign, log_time=2, data=b'{"anything": 1}', publish_time=2)
    writer.add_message(foreign, log_time=3, data=b"not even json", publish_time=3)
    writer.finish()  # type: ignore[no-untyped-call]
    out.seek(0)
    return out


@pytest.mark.parametrize("name", ["other.Thing", "foxglove.Log", None])
def test_foreign_channels_are_skipped_and_listed(name: str | None) -> None:
    recording = read_recording(_foreign_file(name, "/elsewhere"))
    assert [(k, m) for k, _, m in recording.messages] == [(keys.clock(RUN), CLOCK7)]
    assert recording.channels == {keys.clock(RUN): "swarm.Clock"}
    assert recording.other_channels == {"/elsewhere": name or ""}
    assert recording.other_counts == {"/elsewhere": 2}


def test_unknown_swarm_schema_or_schemaless_swarm_topic_is_an_error() -> None:
    with pytest.raises(ValueError, match=r"unknown schema 'swarm\.Bogus'"):
        read_recording(_foreign_file("swarm.Bogus", "/elsewhere"))
    with pytest.raises(ValueError, match="has no schema"):
        read_recording(_foreign_file(None, keys.command(RUN, 1)))


def test_a_message_from_a_publisher_that_cannot_send_it_is_recorded_marked() -> None:
    """A truth from an agent's name: recorded on a channel of its own, marked ``impostor``
    (docs/admission.md); the analysis sets it aside."""
    out = io.BytesIO()
    rec = Recorder(out, run_id=RUN, config_json=CONFIG, metadata=META, log_time_ns=counter_clock())
    rec.on_message(keys.clock(RUN), encode(CLOCK7))
    forged = msgspec.structs.replace(CLOCK7, publisher="agent/1", state="failed")
    rec.on_message(keys.clock(RUN), encode(forged))
    rec.close()
    assert (rec.recorded, rec.impostors) == (2, 1)
    out.seek(0)
    raw = list(make_reader(out).iter_messages())
    marks = [channel.metadata.get("impostor") for _schema, channel, _message in raw]
    assert marks == [None, "true"]
    out.seek(0)
    assert read_recording(out).metadata["run_end"]["impostors"] == "1"


def test_log_time_is_simulated_time_with_sim_step_ns() -> None:
    """Given sim_step_ns, log_time is k Ts of each message's step (writer.py, "Time"), whatever
    the order of arrival; publish_time is the injected clock of receipt."""
    ts_ns = 100_000_000
    out = io.BytesIO()
    sent = sample_messages()
    wall = counter_clock(start=10**18, step=7)
    rec = Recorder(
        out, run_id=RUN, config_json=CONFIG, metadata={}, log_time_ns=wall, sim_step_ns=ts_ns
    )
    for key, message in reversed(sent):  # late messages keep their step's time
        rec.on_message(key, encode(message))
    rec.close()
    out.seek(0)
    reader = make_reader(out)
    for _, channel, m in reader.iter_messages(log_time_order=False):
        if channel.topic.startswith(foxglove.TOPIC_PREFIX):
            assert m.publish_time == m.log_time
            continue
        message = decode(m.data, keys.message_type_for(channel.topic))  # type: ignore[arg-type]
        assert m.log_time == message.step * ts_ns
        assert m.publish_time >= 10**18  # the wall clock of receipt
    (attachment,) = reader.iter_attachments()
    assert attachment.log_time == 0  # before any clock: t = 0
    with pytest.raises(ValueError, match="sim_step_ns"):
        Recorder(io.BytesIO(), run_id=RUN, config_json=CONFIG, metadata={},
                 log_time_ns=wall, sim_step_ns=0)  # fmt: skip


class _Sink:
    def __init__(self) -> None:
        self.messages: list[tuple[str, bytes, int]] = []
        self.times: list[int] = []

    def derived(self, topic: str, payload: bytes, log_time_ns: int) -> None:
        self.messages.append((topic, payload, log_time_ns))

    def time(self, log_time_ns: int) -> None:
        self.times.append(log_time_ns)


def test_the_live_sink_gets_what_is_written() -> None:
    sink = _Sink()
    out = io.BytesIO()
    sent = sample_messages()
    record(out, sent, live=sink)
    out.seek(0)
    written = [
        (c.topic, m.data, m.log_time)
        for _, c, m in make_reader(out).iter_messages(log_time_order=False)
        if c.topic.startswith(foxglove.TOPIC_PREFIX)
    ]
    assert sink.messages == written and len(written) > 0
    truth_times = [t for topic, _, t in written if topic == foxglove.SCENE_TOPIC]
    assert sink.times == truth_times and len(truth_times) == n_truth(sent)


# -- telemetry carried in a command (docs/protocol.md, "Telemetry in the command") -----------


def _carrying(telemetry: bytes, agent: int = 1) -> tuple[Command, bytes]:
    """Agent ``agent``'s command of step 3 alone, and its payload carrying ``telemetry``."""
    command = Command(
        publisher=f"agent/{agent}", step=3, seq=8, agent=agent, u_mps2=(0.5, 0.0, 0.0)
    )
    return command, encode(msgspec.structs.replace(command, telemetry=msgspec.Raw(telemetry)))


def _telemetry(**changes: object) -> Telemetry:
    t = Telemetry(publisher="agent/1", step=3, seq=9, agent=1, controller="dmpc", solve_ms=0.2,
                  cost=1.5, gains=[1.0, 2.0], error=(0, 0, 0, 0, 0, 0), u_mps2=(0.5, 0, 0),
                  neighbours_seen=1)  # fmt: skip
    return msgspec.structs.replace(t, **changes)


def _written(out: io.BytesIO) -> list[tuple[str, bytes]]:
    out.seek(0)
    return [(c.topic, m.data) for _s, c, m in make_reader(out).iter_messages()]


def test_a_carried_telemetry_is_recorded_as_if_it_had_come_on_its_own_key() -> None:
    """The command without its telemetry, byte for byte the one that never had it, on the
    command key; the telemetry, byte for byte as carried, on the telemetry key, after it."""
    telemetry = encode(_telemetry())
    command, payload = _carrying(telemetry)
    out = io.BytesIO()
    rec = Recorder(out, run_id=RUN, config_json=CONFIG, metadata=META, log_time_ns=counter_clock())
    rec.on_message(keys.command(RUN, 1), payload)
    rec.close()
    assert (rec.recorded, rec.carried, rec.rejected) == (2, 1, 0)
    assert _written(out) == [
        (keys.command(RUN, 1), encode(command)),
        (keys.telemetry(RUN, 1), telemetry),
    ]


@pytest.mark.parametrize(
    ("telemetry", "reason"),
    [
        (encode(_telemetry(agent=2)), "mismatch"),
        (encode(_telemetry(step=4)), "mismatch"),
        (encode(_telemetry(publisher="agent/2")), "mismatch"),
        (encode(_telemetry(seq=8)), "mismatch"),  # its command's own seq
        (b'{"publisher": "agent/1"}', "undecodable"),
        (b"[1, 2]", "undecodable"),
    ],
)
def test_a_carried_telemetry_that_is_not_its_commands_is_rejected_alone(
    telemetry: bytes, reason: str
) -> None:
    command, payload = _carrying(telemetry)
    out = io.BytesIO()
    rec = Recorder(out, run_id=RUN, config_json=CONFIG, metadata=META, log_time_ns=counter_clock())
    rec.on_message(keys.command(RUN, 1), payload)
    rec.close()
    assert (rec.recorded, rec.rejected) == (1, 1)
    written = _written(out)
    assert written[0] == (keys.command(RUN, 1), encode(command))
    assert [topic for topic, _ in written] == [
        keys.command(RUN, 1),
        keys.events(RUN),
        "/foxglove/log",
    ]
    assert json.loads(written[1][1])["reason"] == reason
    assert json.loads(written[1][1])["source"] == keys.telemetry(RUN, 1)


def test_a_null_telemetry_is_no_telemetry_and_is_not_kept_in_the_command() -> None:
    command, payload = _carrying(b"null")
    out = io.BytesIO()
    rec = Recorder(out, run_id=RUN, config_json=CONFIG, metadata=META, log_time_ns=counter_clock())
    rec.on_message(keys.command(RUN, 1), payload)
    rec.close()
    assert (rec.recorded, rec.carried, rec.rejected) == (1, 0, 0)
    assert _written(out) == [(keys.command(RUN, 1), encode(command))]


def test_an_empty_raw_telemetry_encodes_as_none() -> None:
    """A command given an empty Raw (not NO_TELEMETRY itself) still encodes as valid JSON."""
    command, _ = _carrying(b"{}")
    rebuilt = msgspec.structs.replace(command, telemetry=msgspec.Raw(b""))
    assert encode(rebuilt) == encode(command)
    assert decode(encode(rebuilt), Command) == command
