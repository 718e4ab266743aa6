"""Admission (docs/admission.md): one forged message neither takes over nor locks out."""

from __future__ import annotations

import io
import logging

import msgspec
import pytest
from conftest import scenario

from agents.node import AgentNode
from swarm.core import config as cfg
from swarm.core import keys
from swarm.core.admission import LastPayloads, RejectionBook, publisher_may_send
from swarm.core.messages import (
    Command,
    Event,
    MessageError,
    Plan,
    Sensors,
    decode,
    encode,
    undecodable_reason,
)
from swarm.recording.reader import read_recording
from swarm.recording.writer import Recorder
from swarm.transport.bus import InMemoryBus
from world.node import WorldNode
from world.simulation import WorldModel

RUN = "adm"


def straight() -> cfg.Scenario:
    return scenario("paper-straight", steps=60, controller="backstepping")


@pytest.mark.parametrize(
    ("key", "publisher", "ok"),
    [
        ("swarm/adm/world/truth", "world", True),
        ("swarm/adm/world/truth", "agent/1", False),
        ("swarm/adm/agent/2/sensors", "world", True),
        ("swarm/adm/agent/2/sensors", "agent/2", False),
        ("swarm/adm/agent/2/cmd", "agent/2", True),
        ("swarm/adm/agent/2/cmd", "agent/2~3", True),
        ("swarm/adm/agent/2/cmd", "agent/3", False),
        ("swarm/adm/agent/2/cmd", "agent/2x", False),
        ("swarm/adm/agent/2/faults", "agent/2", True),
        ("swarm/adm/world/faults", "agent/2", False),
        ("swarm/adm/events", "launcher", True),
        ("swarm/adm/events", "agent/4~1", True),
        ("swarm/adm/events", "observer", False),
        ("swarm/adm/agent/2/nonsense", "agent/2", False),
    ],
)
def test_who_may_publish_on_a_key(key: str, publisher: str, ok: bool) -> None:
    assert publisher_may_send(key, publisher) is ok


def test_a_step_or_seq_beyond_2_to_the_53_is_not_a_message() -> None:
    cmd = encode(Command(publisher="agent/1", step=1, seq=0, agent=1, u_mps2=(0.0, 0.0, 0.0)))
    with pytest.raises(MessageError):
        decode(cmd.replace(b'"step":1', b'"step":1180591620717411303424'), Command)


def test_a_rejection_book_names_a_bounded_number_of_keys() -> None:
    book = RejectionBook(max_keys=2)
    for key in ("a", "b", "c", "d", "a"):
        book.note(key, "stale")
    assert book.counts == {("a", "stale"): 2, ("b", "stale"): 1, ("(other keys)", "stale"): 2}


def _command(step: int, seq: int, u: float = 0.5, publisher: str = "agent/2") -> bytes:
    return encode(Command(publisher=publisher, step=step, seq=seq, agent=2, u_mps2=(u, 0.0, 0.0)))


def _events(bus: InMemoryBus) -> list[Event]:
    seen: list[Event] = []
    bus.subscribe(keys.events(RUN), lambda _k, p: seen.append(decode(p, Event)))
    return seen


def test_the_world_is_not_locked_out_or_hijacked_by_one_command() -> None:
    bus = InMemoryBus()
    events = _events(bus)
    world = WorldNode(bus, run_id=RUN, scenario=straight(), late_commands=False)
    key = keys.command(RUN, 2)
    world.publish_step()  # step 0
    bus.publish(key, _command(0, 10**12))  # a huge seq: applied (it is step 0's command) ...
    world.advance()
    world.publish_step()
    bus.publish(key, _command(1, 1, u=0.25))  # ... and the real sender is not locked out
    assert 2 in world._answered
    bus.publish(key, _command(10**12, 2))  # far future: rejected, not adopted
    bus.publish(key, _command(1, 3, u=1.7e308))  # huge: rejected, not clipped
    bus.publish(key, _command(1, 4, u=0.25))  # the same again: a duplicate
    bus.publish(key, _command(1, 5, u=0.75))  # a different one for a step answered: conflict
    bus.publish(key, _command(1, 6, publisher="agent/3"))
    world.advance()
    assert world.model.u_applied[1][0] == pytest.approx(0.25)
    reasons = {(e.source, e.reason) for e in events if e.kind == "rejected_message"}
    assert reasons == {
        (key, "far_future"),
        (key, "out_of_bounds"),
        (key, "duplicate"),
        (key, "conflict"),
        (key, "impostor"),
    }
    assert [e.source for e in events if e.kind == "message_conflict"] == [key]


def test_a_late_real_command_after_a_forged_one_is_a_conflict() -> None:
    """Lockstep: a forgery for the step completes the barrier first; the real command then
    arrives for a step the world has left, and is still told from a merely late one."""
    bus = InMemoryBus()
    events = _events(bus)
    world = WorldNode(bus, run_id=RUN, scenario=straight(), late_commands=False)
    key = keys.command(RUN, 2)
    world.publish_step()
    bus.publish(key, _command(0, 0, u=3.0))  # the forgery
    world.advance()
    bus.publish(key, _command(0, 0, u=0.5))  # the real one, late
    assert [e.reason for e in events if e.kind == "rejected_message"] == ["conflict"]


def _bundle(scenario_steps: int, step: int) -> bytes:
    s = straight()
    bundle = WorldModel(s).sensor_bundles()[1]
    return encode(msgspec.structs.replace(bundle, step=step, t_s=step * s.time.ts_s))


def test_an_agent_is_not_poisoned_by_one_far_future_bundle() -> None:
    s = straight()
    bus = InMemoryBus()
    events = _events(bus)
    node = AgentNode(bus, run_id=RUN, scenario=s, agent=2)
    key = keys.sensors(RUN, 2)
    bus.publish(key, _bundle(s.time.steps, 10**12))
    bus.publish(key, _bundle(s.time.steps, 0))
    forged = decode(_bundle(s.time.steps, 1), Sensors)
    bus.publish(key, encode(msgspec.structs.replace(forged, publisher="agent/1")))
    bus.publish(key, _bundle(s.time.steps, 1))
    node.spin_once()
    assert node.processed == 2 and node._last_step == 1
    reasons = [e.reason for e in events if e.kind == "rejected_message"]
    assert reasons == ["far_future", "impostor"]


def test_a_clock_moved_by_a_forged_first_bundle_comes_back_within_three_bundles() -> None:
    s = straight()
    bus = InMemoryBus()
    node = AgentNode(bus, run_id=RUN, scenario=s, agent=2, incarnation=1)  # any first step
    key = keys.sensors(RUN, 2)
    bus.publish(key, _bundle(s.time.steps, 40))  # the forgery is first
    for step in (5, 6, 7, 8):
        bus.publish(key, _bundle(s.time.steps, step))
    node.spin_once()
    assert node.processed == 3 and node._last_step == 8  # 40, then 7 (adopted) and 8


def test_the_world_applies_a_command_whatever_telemetry_it_carries() -> None:
    """The world does not read a command's telemetry (docs/protocol.md, "Telemetry in the
    command"): a command carrying well-formed JSON that is no Telemetry at all is applied,
    the same as one carrying none; the recorder rejects such telemetry alone."""
    bus = InMemoryBus()
    events = _events(bus)
    world = WorldNode(bus, run_id=RUN, scenario=straight(), late_commands=False)
    key = keys.command(RUN, 2)
    world.publish_step()
    plain = Command(publisher="agent/2", step=0, seq=0, agent=2, u_mps2=(0.25, 0.0, 0.0))
    carrying = msgspec.structs.replace(plain, telemetry=msgspec.Raw(b'{"not": ["telemetry"]}'))
    bus.publish(key, encode(carrying))
    assert 2 in world._answered
    world.advance()
    assert world.model.u_applied[1][0] == pytest.approx(0.25)
    assert not [e for e in events if e.kind == "rejected_message"]


def test_an_undecodable_payload_is_reported_with_msgspecs_reason(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """The receivers make a rejection's text only when they report it (docs/admission.md,
    "Floods"): the world's, an agent's (its bundle and a neighbour's plan) and the recorder's
    first undecodable payload of a key is reported with ``decode``'s own error text, in the
    event and in the log line."""
    s = scenario("paper-straight", steps=60, controller="dmpc")
    s = msgspec.structs.replace(
        s, controller=msgspec.structs.replace(s.controller, communication=True)
    )  # plans on the wire (docs/faults.md)
    bus = InMemoryBus()
    events = _events(bus)
    world = WorldNode(bus, run_id=RUN, scenario=s, late_commands=False)
    node = AgentNode(bus, run_id=RUN, scenario=s, agent=2)
    assert world.rejected == 0
    neighbour = sorted(node.logic.targets)[0]
    out = io.BytesIO()
    recorder = Recorder(out, run_id=RUN, config_json=b"{}", metadata={}, log_time_ns=lambda: 0)
    garbage = b"\x00\xff not a message"
    sent = {
        keys.command(RUN, 2): Command,
        keys.sensors(RUN, 2): Sensors,
        keys.plan(RUN, neighbour): Plan,
    }
    with caplog.at_level(logging.WARNING):
        for key in sent:
            bus.publish(key, garbage)
            recorder.on_message(key, garbage)
        node.spin_once()
    recorder.close()
    assert (world.rejected, node.rejected, recorder.rejected) == (1, 2, 3)
    expected = {key: undecodable_reason(garbage, kind) for key, kind in sent.items()}
    assert all(text.startswith("invalid ") for text in expected.values())
    rejected = [e for e in events if e.kind == "rejected_message"]
    by_source = {(e.publisher, e.source): e for e in rejected}
    assert by_source[("world", keys.command(RUN, 2))].detail == expected[keys.command(RUN, 2)]
    for key in (keys.sensors(RUN, 2), keys.plan(RUN, neighbour)):
        assert by_source[("agent/2", key)].detail == expected[key]
    assert all(e.reason == "undecodable" and e.count == 1 for e in rejected)
    logged = " ".join(r.getMessage() for r in caplog.records)
    for text in expected.values():
        assert text in logged
    assert "functools.partial" not in logged
    out.seek(0)
    recorded = [m for k, _, m in read_recording(out).messages if k == keys.events(RUN)]
    for key, text in expected.items():
        assert any(isinstance(e, Event) and e.source == key and text in e.detail for e in recorded)


def test_the_last_payloads_table_is_bounded_and_keeps_the_keys_met_first() -> None:
    """A flood of made-up keys neither grows the repeat check's table past its bounds nor
    pushes the run's own keys out; a payload that does not fit is not kept, and the one it
    replaced is no longer taken for the last (docs/admission.md, "Floods")."""
    table = LastPayloads(max_keys=3, max_bytes=100)
    assert not table.repeat("own", b"a" * 10)
    assert table.repeat("own", b"a" * 10)
    for i in range(1000):
        assert not table.repeat(f"made-up/{i}", bytes([i % 256]) * 10)
    assert len(table) == 3 and table.bytes_kept == 30
    assert table.repeat("own", b"a" * 10)  # still kept
    assert not table.repeat("made-up/999", b"x")  # never kept: checked, not remembered
    assert not table.repeat("made-up/999", b"x")
    assert not table.repeat("own", b"b" * 95)  # does not fit: not kept, the old one dropped
    assert not table.repeat("own", b"a" * 10)
    assert table.repeat("own", b"a" * 10)
    assert table.bytes_kept <= 100


def test_the_world_remembers_no_more_keys_than_it_has_agents_and_a_margin() -> None:
    """The world's command subscription matches any ``agent/*/cmd``: made-up agent keys are
    rejected and its repeat check stays within its agents' keys and a margin."""
    bus = InMemoryBus()
    world = WorldNode(bus, run_id=RUN, scenario=straight(), late_commands=False)
    for i in range(5000):
        bus.publish(f"swarm/{RUN}/agent/x{i}/cmd", b"\x00" + i.to_bytes(4, "big"))
    assert world.rejected == 5000
    assert len(world._last_payload) <= world.n_agents + 64
    key = keys.command(RUN, 2)
    world.publish_step()
    bus.publish(key, _command(0, 0))
    bus.publish(key, _command(0, 0))  # the same bytes again: a duplicate, before decoding
    assert world.rejected == 5001
