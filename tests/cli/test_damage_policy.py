"""The one policy for a damaged recording (swarm/recording/reader.py; docs/architecture.md,
section "Offline analysis"): what the reader returns and reports, and what ``swarm analyze``
and ``swarm log info`` print, for each kind of damage.

The recordings are a real ``run_sim`` recording written again, uncompressed and in small chunks
(so that a chunk's bytes can be cut or changed at a known record), then damaged by hand.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from conftest import strict_json_loads
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from typer.testing import CliRunner

from cli import app
from swarm.core import config as cfg
from swarm.recording.damage import NotMcapError, damage_warnings
from swarm.recording.reader import RecordingReader, read_recording
from swarm.run.sim import run_sim

runner = CliRunner()
OP_HEADER, OP_CHUNK = 0x01, 0x06

Raw = tuple[str, str, int, bytes]
"""(topic, schema name, log time ns, payload)."""


@pytest.fixture(scope="module")
def sim_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    scenario = cfg.apply_overrides(
        cfg.load_scenario("paper-straight"), source="test", steps=30, controller="backstepping"
    )
    path = tmp_path_factory.mktemp("sim") / "sim.mcap"
    run_sim(scenario, out=path)
    return path


def rewrite(
    src: Path,
    dst: Path,
    change: Callable[[list[Raw]], list[Raw]] = lambda raw: raw,
) -> list[Raw]:
    """``src`` written again uncompressed in 8 KiB chunks, its messages through ``change``;
    returns the messages written."""
    with open(src, "rb") as f:
        reader = make_reader(f)
        attachments = [(a.name, a.media_type, a.data) for a in reader.iter_attachments()]
        metadata = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
        schemas = {}
        raw: list[Raw] = []
        for s, c, m in reader.iter_messages(log_time_order=False):
            assert s is not None
            schemas[s.name] = (s.encoding, s.data)
            raw.append((c.topic, s.name, m.log_time, m.data))
    raw = change(raw)
    with open(dst, "wb") as out:
        writer = Writer(out, chunk_size=8 * 1024, compression=CompressionType.NONE)
        writer.start(profile="swarm", library="test")
        for name, media_type, data in attachments:
            writer.add_attachment(0, 0, name, media_type, data)
        schema_ids: dict[str, int] = {}
        channel_ids: dict[str, int] = {}
        for topic, schema, log_time, data in raw:
            if schema not in schema_ids:
                encoding, sdata = schemas.get(schema, ("jsonschema", b"{}"))
                schema_ids[schema] = writer.register_schema(schema, encoding, sdata)
            if topic not in channel_ids:
                channel_ids[topic] = writer.register_channel(topic, "json", schema_ids[schema])
            writer.add_message(channel_ids[topic], log_time, data, log_time)
        for name, values in metadata:
            writer.add_metadata(name, values)
        writer.finish()  # type: ignore[no-untyped-call]  # mcap leaves it unannotated
    return raw


def top_records(data: bytes) -> list[tuple[int, int, int]]:
    """(opcode, offset, body length) of the top-level records of an intact file."""
    out, pos = [], 8
    while pos < len(data) - 8:
        opcode, length = struct.unpack_from("<BQ", data, pos)
        out.append((opcode, pos, length))
        pos += 9 + length
    return out


def chunk_records(data: bytes, offset: int) -> list[tuple[int, int, int]]:
    """(opcode, offset in the file, end in the file) of the records inside an uncompressed
    chunk."""
    body = offset + 9
    (n,) = struct.unpack_from("<I", data, body + 28)
    start = body + 32 + n + 8
    (size,) = struct.unpack_from("<Q", data, body + 32 + n)
    out, pos = [], start
    while pos < start + size:
        opcode, length = struct.unpack_from("<BQ", data, pos)
        out.append((opcode, pos, pos + 9 + length))
        pos += 9 + length
    return out


def read(path: Path) -> tuple[RecordingReader, list[tuple[str, int, Any, int]]]:
    reader = RecordingReader(path)
    return reader, list(reader.entries())


def analyze(path: Path) -> dict[str, Any]:
    result = runner.invoke(app, ["analyze", str(path), "--json"])
    assert result.exit_code == 0, result.output
    report: dict[str, Any] = strict_json_loads(result.stdout)
    return report


def info(path: Path) -> dict[str, Any]:
    result = runner.invoke(app, ["log", "info", str(path), "--json"])
    assert result.exit_code == 0, result.output
    out: dict[str, Any] = strict_json_loads(result.stdout)
    return out


def swarm_only(raw: list[Raw]) -> list[Raw]:
    """The project's messages (a recorder writes the Foxglove views itself)."""
    return [r for r in raw if r[1].startswith("swarm.")]


def test_an_intact_rewrite_is_read_whole(sim_file: Path, tmp_path: Path) -> None:
    path = tmp_path / "whole.mcap"
    raw = rewrite(sim_file, path, swarm_only)
    reader, entries = read(path)
    assert [(k, t) for k, t, _m, _n in entries] == [(r[0], r[2]) for r in raw]
    assert reader.damage == [] and reader.other_channels == {}
    assert len(read_recording(path).messages) == len(raw)
    assert analyze(path)["warnings"] == []
    assert info(path)["damage"] == []


def test_truncated_inside_a_chunk(sim_file: Path, tmp_path: Path) -> None:
    whole = tmp_path / "whole.mcap"
    raw = rewrite(sim_file, whole, swarm_only)
    data = whole.read_bytes()
    chunks = [r for r in top_records(data) if r[0] == OP_CHUNK]
    _opcode, chunk_at, _length = chunks[len(chunks) // 2]
    inner = chunk_records(data, chunk_at)
    messages = [r for r in inner if r[0] == 0x05]
    cut = (messages[3][1] + messages[3][2]) // 2  # inside its 4th message record
    before = sum(
        1 for r in chunks if r[1] < chunk_at for m in chunk_records(data, r[1]) if m[0] == 0x05
    )
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[:cut])

    reader, entries = read(path)
    # Returned: every message before the chunk, and its 3 whole message records.
    assert [(k, t) for k, t, _m, _n in entries] == [(r[0], r[2]) for r in raw[: before + 3]]
    [damage] = reader.damage
    assert (damage.kind, damage.record, damage.offset) == ("truncated", "Chunk", chunk_at)
    assert damage.partial is not None and damage.partial.recovered_messages == 3
    assert damage.partial.lost_messages_estimate > 0
    [warning] = damage_warnings(reader.damage)
    assert f"file truncated at byte {chunk_at} inside a chunk record" in warning
    assert "3 messages recovered from it" in warning
    with pytest.raises(ValueError, match="damaged recording"):
        read_recording(path)

    report = analyze(path)
    assert report["messages"]["recorded"] == len(entries)
    [sentence] = report["warnings"]
    assert sentence.startswith("recording ends at step") and warning in sentence
    assert report["damage"]["partial_chunk"]["recovered_messages"] == 3
    got = info(path)
    assert got["messages"] == len(entries) and got["complete"] is False
    assert [(d["kind"], d["offset"]) for d in got["damage"]] == [("truncated", chunk_at)]
    assert got["damage"][0]["partial_chunk"]["recovered_messages"] == 3


def test_a_chunk_failing_its_crc(sim_file: Path, tmp_path: Path) -> None:
    whole = tmp_path / "whole.mcap"
    raw = rewrite(sim_file, whole, swarm_only)
    data = bytearray(whole.read_bytes())
    chunks = [r for r in top_records(bytes(data)) if r[0] == OP_CHUNK]
    chunk_at = chunks[2][1]
    inner = [m for m in chunk_records(bytes(data), chunk_at) if m[0] == 0x05]
    data[inner[0][2] - 2] ^= 0x01  # a byte of the first message's payload: only the CRC tells
    path = tmp_path / "crc.mcap"
    path.write_bytes(bytes(data))

    reader, entries = read(path)
    first = sum(
        1 for r in chunks if r[1] < chunk_at for m in chunk_records(bytes(data), r[1]) if m[0] == 5
    )
    kept = raw[:first] + raw[first + len(inner) :]
    assert [(k, t) for k, t, _m, _n in entries] == [(r[0], r[2]) for r in kept]
    [damage] = reader.damage
    assert (damage.kind, damage.record, damage.offset) == ("crc_mismatch", "Chunk", chunk_at)
    assert damage.messages_lost == len(inner)
    [warning] = damage_warnings(reader.damage)
    assert warning.startswith(f"chunk at byte {chunk_at} skipped (crc_mismatch")
    assert warning.endswith(f"its {len(inner)} messages lost")

    report = analyze(path)
    assert report["warnings"] == [warning]
    assert report["damage"]["corrupt_chunks"][0]["messages"] == len(inner)
    assert report["messages"]["recorded"] == len(kept)
    got = info(path)
    assert [(d["kind"], d["messages_lost"]) for d in got["damage"]] == [
        ("crc_mismatch", len(inner))
    ]
    assert got["messages"] == len(kept)


def test_garbage_after_the_header(sim_file: Path, tmp_path: Path) -> None:
    whole = tmp_path / "whole.mcap"
    raw = rewrite(sim_file, whole, swarm_only)
    data = whole.read_bytes()
    header_end = next(o + 9 + n for op, o, n in top_records(data) if op == OP_HEADER)
    garbage = b"\xfe" * 300
    path = tmp_path / "garbage.mcap"
    path.write_bytes(data[:header_end] + garbage + data[header_end:])

    reader, entries = read(path)
    # Every message and the configuration are still there: the walk resynchronises.
    assert [(k, t) for k, t, _m, _n in entries] == [(r[0], r[2]) for r in raw]
    assert reader.config_json is not None
    kinds = [(d.kind, d.offset, d.length) for d in reader.damage]
    assert kinds[0] == ("unreadable", header_end, len(garbage))
    # The footer's summary offset no longer points at the summary: it is not used (and no
    # data is lost by that).
    assert [(d.kind, d.record, d.messages_lost) for d in reader.damage[1:]] == [
        ("crc_mismatch", "Summary", 0)
    ]

    report = analyze(path)
    assert report["messages"]["recorded"] == len(raw)
    assert report["warnings"] == damage_warnings(reader.damage)
    assert report["last_step"] == 30
    got = info(path)
    assert got["messages"] == len(raw) and got["read"] == "linear"
    assert [d["kind"] for d in got["damage"]] == ["unreadable", "crc_mismatch"]


def test_a_foreign_channel_is_counted_not_damage(sim_file: Path, tmp_path: Path) -> None:
    path = tmp_path / "foreign.mcap"

    def add_foreign(raw: list[Raw]) -> list[Raw]:
        ours = swarm_only(raw)
        return ours + [("/elsewhere", "other.Thing", 10**9 + i, b"not json") for i in range(7)]

    raw = rewrite(sim_file, path, add_foreign)
    reader, entries = read(path)
    assert len(entries) == len(raw) - 7
    assert all(not k.startswith("/") for k, _t, _m, _n in entries)
    assert reader.damage == [] and reader.other_channels == {"/elsewhere": 7}
    assert read_recording(path).other_counts == {"/elsewhere": 7}

    report = analyze(path)
    assert report["warnings"] == [] and report["other_channels"] == {"/elsewhere": 7}
    got = info(path)
    assert got["damage"] == [] and got["complete"] is True
    [foreign] = [c for c in got["channels"] if c["topic"] == "/elsewhere"]
    assert (foreign["schema"], foreign["messages"]) == ("other.Thing", 7)


def test_a_message_that_does_not_decode(sim_file: Path, tmp_path: Path) -> None:
    path = tmp_path / "bad.mcap"
    bad_at: list[int] = []

    def break_one_clock(raw: list[Raw]) -> list[Raw]:
        ours = swarm_only(raw)
        i = next(k for k, r in enumerate(ours) if r[1] == "swarm.Clock" and k > 10)
        bad_at.append(i)
        topic, schema, log_time, _data = ours[i]
        ours[i] = (topic, schema, log_time, b'{"step": "seven"}')
        return ours

    raw = rewrite(sim_file, path, break_one_clock)
    reader, entries = read(path)
    kept = raw[: bad_at[0]] + raw[bad_at[0] + 1 :]
    assert [(k, t) for k, t, _m, _n in entries] == [(r[0], r[2]) for r in kept]
    [damage] = reader.damage
    clock_topic = raw[bad_at[0]][0]
    assert damage.kind == "undecodable" and damage.lost_by_topic == {clock_topic: 1}
    assert "does not decode against its schema swarm.Clock" in damage.detail
    [warning] = damage_warnings(reader.damage)
    assert warning.startswith(f"1 message(s) on {clock_topic}: does not decode")
    with pytest.raises(ValueError, match="does not decode"):
        read_recording(path)

    report = analyze(path)
    assert report["warnings"] == [warning]
    assert report["messages"]["undecodable"] == 1 and report["damage"]["undecodable"] == 1
    got = info(path)
    assert [(d["kind"], d["messages_lost"]) for d in got["damage"]] == [("undecodable", 1)]
    linear = json.loads(runner.invoke(app, ["log", "info", str(path), "--json", "--linear"]).stdout)
    assert [d["kind"] for d in linear["damage"]] == ["undecodable"]


def test_not_an_mcap_file_raises(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x00" * 64)
    with pytest.raises(NotMcapError):
        RecordingReader(junk).entries()
    for args in (["analyze", str(junk)], ["log", "info", str(junk)]):
        result = runner.invoke(app, args)
        assert result.exit_code == 2 and "not an MCAP file" in result.output
