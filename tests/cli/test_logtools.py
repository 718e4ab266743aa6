"""Damaged recordings (issue 5, item 7): `swarm log info`, `swarm log recover` (swarm/recording/).

Recordings here are real ones (``run_sim``), re-recorded with small chunks where a test needs
several chunks, then damaged by hand: cut at chosen byte offsets, bytes flipped inside a chunk's
compressed data, a record header broken. The integration test SIGKILLs the recorder process of
a real distributed run.
"""

from __future__ import annotations

import json
import os
import signal
import struct
import threading
import zlib
from dataclasses import dataclass
from pathlib import Path

import pytest
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.reader import SeekingReader, make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import Writer
from typer.testing import CliRunner

from cli import app
from swarm.core import config as cfg
from swarm.core import keys
from swarm.recording.damage import Damage, NotMcapError
from swarm.recording.info import format_info, info_dict
from swarm.recording.reader import LoggedMessage, iter_messages
from swarm.recording.recover import RECOVERED_METADATA, recover
from swarm.recording.scan import scan
from swarm.recording.writer import Recorder, read_recording
from swarm.run.sim import run_sim

runner = CliRunner()
MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_CHUNK, OP_MESSAGE_INDEX, OP_ATTACHMENT, OP_METADATA, OP_DATA_END = (
    0x01,
    0x06,
    0x07,
    0x09,
    0x0C,
    0x0F,
)


# -- recordings and their anatomy ------------------------------------------------------------


@pytest.fixture(scope="module")
def sim_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real recording: paper-straight, 30 steps (one chunk)."""
    scenario = cfg.apply_overrides(
        cfg.load_scenario("paper-straight"), source="test", steps=30, controller="dmpc"
    )
    path = tmp_path_factory.mktemp("sim") / "sim.mcap"
    run_sim(scenario, out=path)
    return path


def _rechunk(src: Path, dst: Path, chunk_size: int) -> None:
    """Record ``src``'s messages again, with its config and metadata, in small chunks."""
    with open(src, "rb") as f:
        reader = make_reader(f)
        run = {m.name: dict(m.metadata) for m in reader.iter_metadata()}["run"]
        config = next(a.data for a in reader.iter_attachments() if a.name == "config.json")
        # Only the swarm keys: a recorder derives any other channel (Foxglove) itself.
        messages = [
            (c.topic, m.log_time, m.data)
            for _s, c, m in reader.iter_messages(log_time_order=False)
            if c.topic.startswith("swarm/")
        ]
    now = [0]
    run_id = run.pop("run_id")
    with open(dst, "wb") as out:
        recorder = Recorder(
            out,
            run_id=run_id,
            config_json=config,
            metadata=run,
            log_time_ns=lambda: now[0],
            chunk_size=chunk_size,
        )
        for topic, log_time, data in messages:
            now[0] = log_time
            recorder.on_message(topic, data)
        recorder.close()


@pytest.fixture(scope="module")
def chunked_file(sim_file: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same recording in ~12 chunks of 16 KiB (uncompressed)."""
    path = tmp_path_factory.mktemp("chunked") / "chunked.mcap"
    _rechunk(sim_file, path, chunk_size=16 * 1024)
    return path


@dataclass(frozen=True)
class Record:
    opcode: int
    offset: int
    length: int
    """Body length."""

    @property
    def end(self) -> int:
        return self.offset + 9 + self.length


def records(data: bytes) -> list[Record]:
    """The top-level records of an intact file."""
    out, pos = [], 8
    while pos < len(data) - 8:
        opcode, length = struct.unpack_from("<BQ", data, pos)
        out.append(Record(opcode, pos, length))
        pos += 9 + length
    return out


def all_messages(path: Path) -> list[LoggedMessage]:
    """Every message of an intact file, in file order, read by the mcap library."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        return [
            LoggedMessage(c.topic, s.name if s else "", m.log_time, m.data)
            for s, c, m in reader.iter_messages(log_time_order=False)
        ]


def chunk_messages(path: Path) -> dict[int, list[LoggedMessage]]:
    """Messages of each chunk of an intact file, by the chunk's offset."""
    with open(path, "rb") as f:
        reader = SeekingReader(f)
        summary = reader.get_summary()
        assert summary is not None
        out: dict[int, list[LoggedMessage]] = {}
        for ci in summary.chunk_indexes:
            f.seek(ci.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(f))
            msgs = []
            for r in breakup_chunk(chunk):
                if isinstance(r, Message):
                    channel = summary.channels[r.channel_id]
                    schema = summary.schemas[channel.schema_id].name
                    msgs.append(LoggedMessage(channel.topic, schema, r.log_time, r.data))
            out[ci.chunk_start_offset] = msgs
        return out


def read_back(path: Path) -> tuple[list[LoggedMessage], list[Damage]]:
    damage: list[Damage] = []
    return list(iter_messages(path, on_damage=damage.append)), damage


def assert_complete_and_indexed(path: Path, messages: int) -> None:
    """Readable by mcap's SeekingReader with a summary, statistics and chunk indexes."""
    with open(path, "rb") as f:
        reader = SeekingReader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == messages
        assert len(summary.chunk_indexes) == summary.statistics.chunk_count
        assert sum(1 for _ in reader.iter_messages()) == messages
        assert any(m.name == RECOVERED_METADATA for m in reader.iter_metadata())
    result = scan(path)
    assert result.method == "summary" and result.indexed and not result.damaged


def write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


# -- complete files --------------------------------------------------------------------------


def test_a_complete_recording_is_described_from_its_summary(sim_file: Path) -> None:
    result = scan(sim_file)
    assert result.method == "summary" and result.indexed and result.verified
    assert result.damage == [] and not result.truncated
    assert result.profile == "swarm"
    assert result.library is not None and "recorder" in result.library
    messages = all_messages(sim_file)
    swarm = [m for m in messages if m.schema.startswith("swarm.")]
    assert result.message_count == len(messages) and len(swarm) == 422
    by_topic: dict[str, int] = {}
    for m in messages:
        by_topic[m.topic] = by_topic.get(m.topic, 0) + 1
    assert result.counts_by_topic == by_topic
    assert result.first_log_time == messages[0].log_time == 0
    assert result.last_log_time == 3_000_000_000
    assert result.duration_s == pytest.approx(3.0)
    assert result.clock is not None
    assert (result.clock.first_step, result.clock.last_step) == (0, 30)
    assert (result.clock.messages, result.clock.last_state) == (31, "done")
    assert result.finalised
    run_end = result.metadata_named("run_end")
    assert run_end is not None
    assert (run_end["status"], run_end["recorded"], run_end["rejected"]) == ("ok", "422", "0")
    config = result.config()
    assert config is not None and config["name"] == "paper-straight"
    # The linear scan (no trust in the summary) finds the same.
    linear = scan(sim_file, linear=True)
    assert linear.method == "linear" and linear.indexed and linear.damage == []
    assert linear.counts == result.counts
    assert linear.clock == result.clock
    assert (linear.first_log_time, linear.last_log_time) == (0, 3_000_000_000)
    assert [m.values for m in linear.metadata] == [m.values for m in result.metadata]
    assert linear.config_json == result.config_json


def test_iter_messages_yields_every_message_in_file_order(chunked_file: Path) -> None:
    got, damage = read_back(chunked_file)
    assert damage == []
    assert got == all_messages(chunked_file)
    chunks = chunk_messages(chunked_file)
    assert len(chunks) >= 8  # the fixture has several chunks
    assert scan(chunked_file).chunk_count == len(chunks)


def test_info_of_a_complete_recording(sim_file: Path) -> None:
    result = runner.invoke(app, ["log", "info", str(sim_file)])
    assert result.exit_code == 0, result.output
    text = result.stdout
    whole = scan(sim_file)
    assert "complete and indexed" in text
    assert "swarm/sim/world/clock" in text and "swarm.Clock" in text
    assert f"{whole.message_count} in {len(whole.channels)} channels" in text
    assert "0 .. 30 of 30 configured" in text
    assert "paper-straight: 4 agents, 30 steps (Ts 0.1 s), controller dmpc, seed 0" in text
    assert "run_end     status=ok" in text
    assert "damage      none" in text
    as_json = runner.invoke(app, ["log", "info", str(sim_file), "--json"])
    assert as_json.exit_code == 0, as_json.output
    info = json.loads(as_json.stdout)
    assert info["complete"] is True and info["read"] == "summary"
    assert info["messages"] == whole.message_count and info["damage"] == []
    assert info["steps"]["first"] == 0 and info["steps"]["last"] == 30
    assert info["config"] == json.loads(scan(sim_file).config_json or b"")
    assert info["config_summary"]["faults"] == "none"
    for flag, read in (("--linear", "linear"), ("--quick", "summary")):
        other = json.loads(
            runner.invoke(app, ["log", "info", str(sim_file), "--json", flag]).stdout
        )
        assert other["read"] == read and other["messages"] == info["messages"]
    assert (
        json.loads(runner.invoke(app, ["log", "info", str(sim_file), "--json", "--quick"]).stdout)[
            "verified"
        ]
        is False
    )
    clock = next(c for c in info["channels"] if c["topic"].endswith("world/clock"))
    assert clock == {
        "id": clock["id"],
        "topic": "swarm/sim/world/clock",
        "schema": "swarm.Clock",
        "encoding": "json",
        "messages": 31,
    }


# -- truncation ------------------------------------------------------------------------------


def cut_points(data: bytes) -> dict[str, int]:
    """Byte offsets to cut an intact file at, by what they are."""
    recs = records(data)
    header = next(r for r in recs if r.opcode == OP_HEADER)
    attachment = next(r for r in recs if r.opcode == OP_ATTACHMENT)
    chunks = [r for r in recs if r.opcode == OP_CHUNK]
    mid = chunks[len(chunks) // 2]
    after_mid = next(r for r in recs if r.offset >= mid.end and r.opcode != OP_MESSAGE_INDEX)
    index = next(r for r in recs if r.opcode == OP_MESSAGE_INDEX and r.offset > mid.offset)
    data_end = next(r for r in recs if r.opcode == OP_DATA_END)
    return {
        "magic only": 8,
        "inside the header": header.offset + 5,
        "right after the header": header.end,
        "inside the config attachment": attachment.offset + attachment.length // 2,
        "inside a chunk": mid.offset + mid.length // 2,
        "inside a chunk header": mid.offset + 20,
        "inside a message index": index.offset + 12,
        "between records": after_mid.offset,
        "right after DataEnd": data_end.end,
        "inside the summary": data_end.end + 40,
        "one byte short": len(data) - 1,
    }


@pytest.mark.parametrize("which", ["sim_file", "chunked_file"])
def test_a_truncated_recording_is_read_as_far_as_it_goes(
    which: str, request: pytest.FixtureRequest, tmp_path: Path
) -> None:
    original: Path = request.getfixturevalue(which)
    data = original.read_bytes()
    everything = all_messages(original)
    chunks = chunk_messages(original)
    ends = {r.offset: r.end for r in records(data)}
    attachment_end = next(r for r in records(data) if r.opcode == OP_ATTACHMENT).end
    config_json = scan(original).config_json
    for name, cut in cut_points(data).items():
        path = write(tmp_path / f"cut-{cut}.mcap", data[:cut])
        result = scan(path)
        assert result.truncated, name
        assert result.method == "linear", name
        assert any("linear scan" in note for note in result.notes), name
        got, damage = read_back(path)
        assert [d.kind for d in damage] == [d.kind for d in result.damage], name
        # Only whole messages: those of the chunks wholly before the cut, then the first ones
        # of the chunk the cut falls in that its compressed prefix still yields.
        complete_chunks = [
            m for offset, msgs in chunks.items() for m in msgs if ends[offset] <= cut
        ]
        assert got == everything[: len(got)], name
        assert got[: len(complete_chunks)] == complete_chunks, name
        cut_chunk = [d for d in damage if d.record == "Chunk" and d.kind == "truncated"]
        salvaged = len(got) - len(complete_chunks)
        if cut_chunk and cut_chunk[0].partial is not None:
            assert cut_chunk[0].partial.recovered_messages == salvaged, name
            assert got[len(complete_chunks) :] == chunks[cut_chunk[0].offset][:salvaged], name
        else:
            assert salvaged == 0, name
        assert result.message_count == len(got), name
        format_info(result)  # does not crash
        info_dict(result)
        out = tmp_path / f"recovered-{cut}.mcap"
        recovered = recover(path, out)
        assert recovered.messages == len(got), name
        assert_complete_and_indexed(out, len(got))
        rec = read_recording(out)
        assert len(rec.messages) == sum(1 for m in got if m.schema.startswith("swarm."))
        if cut > attachment_end:
            assert rec.config_json == config_json, name
        assert scan(out).counts_by_topic == result.counts_by_topic, name


def test_a_recording_cut_inside_a_chunk_says_which(chunked_file: Path, tmp_path: Path) -> None:
    data = chunked_file.read_bytes()
    chunk = [r for r in records(data) if r.opcode == OP_CHUNK][3]
    path = write(tmp_path / "cut.mcap", data[: chunk.offset + 100])
    result = scan(path)
    [damage] = result.damage
    assert damage.kind == "truncated" and damage.record == "Chunk"
    assert damage.offset == chunk.offset
    start, end = struct.unpack_from("<QQ", data, chunk.offset + 9)
    assert (damage.message_start_time, damage.message_end_time) == (start, end)
    assert damage.messages_lost is None and damage.loss_unknown
    assert result.losses_unknown
    assert not result.finalised
    assert result.clock is not None and result.clock.last_state == "running"
    assert result.config() is not None
    text = format_info(result)
    assert "DAMAGED (truncated)" in text
    assert "run_end     missing: the recording was not finalised" in text
    assert f"truncated at offset {chunk.offset} (Chunk)" in text


def test_info_of_a_truncated_recording(sim_file: Path, tmp_path: Path) -> None:
    data = sim_file.read_bytes()
    chunk = next(r for r in records(data) if r.opcode == OP_CHUNK)
    path = write(tmp_path / "cut.mcap", data[: chunk.end + 30])  # into the message indexes
    result = runner.invoke(app, ["log", "info", str(path)])
    assert result.exit_code == 0, result.output
    text = result.stdout
    assert "DAMAGED (truncated)" in text
    assert "linear scan of every record (no footer: the writer never finished" in text
    whole = scan(sim_file)
    assert f"{whole.message_count} in {len(whole.channels)} channels" in text
    # The recorder writes run_end just before finishing its last chunk: it is there.
    assert "run_end     status=ok" in text
    assert "0 .. 30 of 30 configured" in text
    info = json.loads(runner.invoke(app, ["log", "info", str(path), "--json"]).stdout)
    assert info["complete"] is False and info["read"] == "linear"
    assert [d["kind"] for d in info["damage"]] == ["truncated"]


# -- corruption ------------------------------------------------------------------------------


def flip_in_compressed_data(data: bytes, chunk: Record) -> bytes:
    """Flip one byte of a chunk's compressed data such that zstd still decodes it (so that only
    the CRC can tell)."""
    body = chunk.offset + 9
    (n,) = struct.unpack_from("<I", data, body + 28)
    start = body + 32 + n + 8
    size = struct.unpack_from("<Q", data, body + 32 + n)[0]
    uncompressed = struct.unpack_from("<Q", data, body + 16)[0]
    decompressor = zstandard.ZstdDecompressor()
    intact = decompressor.decompress(data[start : start + size], max_output_size=uncompressed)
    for at in range(start + size // 2, start + size - 1):
        damaged = bytearray(data)
        damaged[at] ^= 0x20
        blob = bytes(damaged[start : start + size])
        try:
            out = decompressor.decompress(blob, max_output_size=uncompressed)
        except zstandard.ZstdError:
            continue
        if len(out) == uncompressed and out != intact:
            return bytes(damaged)
    raise AssertionError("no byte flip that zstd still decodes")


def test_a_corrupted_chunk_is_reported_and_never_returned(
    chunked_file: Path, tmp_path: Path
) -> None:
    data = chunked_file.read_bytes()
    chunk = [r for r in records(data) if r.opcode == OP_CHUNK][4]
    lost = chunk_messages(chunked_file)[chunk.offset]
    everything = all_messages(chunked_file)
    intact = [m for m in everything if m not in lost]
    assert lost and len(intact) == len(everything) - len(lost)
    path = write(tmp_path / "flipped.mcap", flip_in_compressed_data(data, chunk))

    for result in (scan(path), scan(path, linear=True)):
        [damage] = result.damage
        assert damage.kind == "crc_mismatch" and damage.record == "Chunk"
        assert damage.offset == chunk.offset
        assert damage.messages_lost == len(lost)
        expected: dict[str, int] = {}
        for m in lost:
            expected[m.topic] = expected.get(m.topic, 0) + 1
        assert damage.lost_by_topic == expected
        assert damage.message_start_time == lost[0].log_time
        assert damage.message_end_time == lost[-1].log_time
        assert result.message_count == len(intact)
        assert "crc_mismatch at offset" in format_info(result)
    assert scan(path).method == "summary"  # the summary is intact: still used
    assert not scan(path, verify=False).damaged  # without verification the summary is believed

    got, damage_seen = read_back(path)
    assert got == intact
    assert [d.kind for d in damage_seen] == ["crc_mismatch"]

    out = recover(path, tmp_path / "recovered.mcap")
    assert out.messages == len(intact) and out.messages_lost == len(lost)
    assert_complete_and_indexed(out.output, len(intact))
    assert [LoggedMessage(*m) for m in iter_messages(out.output)] == intact
    with open(out.output, "rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert meta[RECOVERED_METADATA]["messages_lost"] == str(len(lost))
    assert meta[RECOVERED_METADATA]["crc_mismatches"] == "1"
    assert "crc_mismatch" in meta[RECOVERED_METADATA]["detail"]
    assert meta["run_end"]["status"] == "ok"  # the original's metadata copied
    swarm = [m for m in intact if m.schema.startswith("swarm.")]
    assert len(read_recording(out.output).messages) == len(swarm)


def test_a_corrupted_chunk_in_a_truncated_file(chunked_file: Path, tmp_path: Path) -> None:
    data = chunked_file.read_bytes()
    chunks = [r for r in records(data) if r.opcode == OP_CHUNK]
    flipped = flip_in_compressed_data(data, chunks[2])
    path = write(tmp_path / "both.mcap", flipped[: chunks[6].offset + 50])
    per_chunk = chunk_messages(chunked_file)
    expected = [m for c in chunks[:6] if c is not chunks[2] for m in per_chunk[c.offset]]
    result = scan(path)
    assert [d.kind for d in result.damage] == ["crc_mismatch", "truncated"]
    assert result.damage[0].messages_lost == len(per_chunk[chunks[2].offset])
    got, _ = read_back(path)
    assert got == expected and result.message_count == len(expected)
    out = recover(path, tmp_path / "out.mcap")
    assert_complete_and_indexed(out.output, len(expected))


def test_a_corrupted_chunk_length_costs_nothing(chunked_file: Path, tmp_path: Path) -> None:
    """A chunk whose length field is corrupted is read by its content (its CRC checks out)."""
    data = bytearray(chunked_file.read_bytes())
    chunks = [r for r in records(bytes(data)) if r.opcode == OP_CHUNK]
    victim = chunks[3]
    data[victim.offset + 1 + 6] ^= 0x40  # the length now runs far past the end of the file
    path = write(tmp_path / "length.mcap", bytes(data[: chunks[-1].end]))  # no summary
    result = scan(path)
    assert [d.kind for d in result.damage] == ["unreadable", "truncated"], result.damage
    assert result.damage[0].offset == victim.offset and result.damage[0].messages_lost == 0
    assert read_back(path)[0] == all_messages(chunked_file)[: result.message_count]
    assert result.message_count == sum(len(v) for v in chunk_messages(chunked_file).values())


def test_a_broken_record_header_is_stepped_over(chunked_file: Path, tmp_path: Path) -> None:
    """A chunk whose header is garbage: the walk resynchronises on the next intact record."""
    data = bytearray(chunked_file.read_bytes())
    chunks = [r for r in records(bytes(data)) if r.opcode == OP_CHUNK]
    victim = chunks[3]
    data[victim.offset : victim.offset + 60] = b"\xaa" * 60
    cut = bytes(data[: chunks[-1].end])  # and no summary: a linear read
    path = write(tmp_path / "header.mcap", cut)
    per_chunk = chunk_messages(chunked_file)
    expected = [m for c in chunks if c is not victim for m in per_chunk[c.offset]]
    result = scan(path)
    kinds = [d.kind for d in result.damage]
    assert kinds == ["unreadable", "truncated"], result.damage
    assert result.damage[0].offset == victim.offset
    assert result.damage[0].loss_unknown
    got, _ = read_back(path)
    assert got == expected
    # With the summary intact, the same file is described from it, the chunk reported.
    whole = write(tmp_path / "header-whole.mcap", bytes(data))
    indexed = scan(whole)
    assert indexed.method == "summary"
    [damage] = indexed.damage
    assert damage.kind == "unreadable" and damage.offset == victim.offset
    assert damage.messages_lost == len(per_chunk[victim.offset])
    assert read_back(whole)[0] == expected


def test_a_lost_channel_record_without_summary(chunked_file: Path, tmp_path: Path) -> None:
    """Channels are declared inside the chunk of their first message: when that chunk is lost
    and no summary names them, their later messages are reported, not returned nameless."""
    data = chunked_file.read_bytes()
    chunks = [r for r in records(data) if r.opcode == OP_CHUNK]
    first = chunks[0]
    flipped = flip_in_compressed_data(data, first)
    path = write(tmp_path / "orphans.mcap", flipped[: chunks[-1].end])
    result = scan(path)
    kinds = [d.kind for d in result.damage]
    assert kinds[0] == "crc_mismatch" and "unreadable" in kinds and kinds[-1] == "truncated"
    orphaned = sum(d.messages_lost or 0 for d in result.damage if d.record == "Message")
    per_chunk = chunk_messages(chunked_file)
    later = sum(len(per_chunk[c.offset]) for c in chunks[1:])
    assert result.message_count + orphaned == later
    out = recover(path, tmp_path / "out.mcap")
    assert_complete_and_indexed(out.output, result.message_count)
    # With the summary, the same messages are all attributed.
    whole = write(tmp_path / "orphans-whole.mcap", flipped)
    assert read_back(whole)[0] == [m for c in chunks[1:] for m in per_chunk[c.offset]]


def test_a_corrupted_summary_is_not_used(sim_file: Path, tmp_path: Path) -> None:
    data = bytearray(sim_file.read_bytes())
    stats = next(r for r in records(bytes(data)) if r.opcode == 0x0B)  # Statistics
    data[stats.offset + 9 + 2] ^= 0x01  # the message count
    path = write(tmp_path / "summary.mcap", bytes(data))
    result = scan(path)
    assert result.method == "linear" and not result.indexed
    [damage] = result.damage
    assert (damage.kind, damage.record, damage.messages_lost) == ("crc_mismatch", "Summary", 0)
    assert not result.losses_unknown
    assert read_back(path)[0] == all_messages(sim_file)
    out = recover(path, tmp_path / "out.mcap")
    assert_complete_and_indexed(out.output, len(all_messages(sim_file)))


def test_a_corrupted_attachment_is_reported(sim_file: Path, tmp_path: Path) -> None:
    data = bytearray(sim_file.read_bytes())
    attachment = next(r for r in records(bytes(data)) if r.opcode == OP_ATTACHMENT)
    data[attachment.offset + 200] ^= 0x01  # inside config.json
    path = write(tmp_path / "attachment.mcap", bytes(data))
    for result in (scan(path), scan(path, linear=True)):
        [damage] = result.damage
        assert damage.kind == "crc_mismatch" and damage.record == "Attachment"
        assert result.config_json is None
        assert result.message_count == scan(sim_file).message_count
        assert "config      missing" in format_info(result)
    out = recover(path, tmp_path / "out.mcap")
    assert out.attachments == 0 and out.messages == scan(sim_file).message_count


# -- recover: files and the command ----------------------------------------------------------


def test_recover_refuses_to_overwrite_its_input(sim_file: Path, tmp_path: Path) -> None:
    path = write(tmp_path / "in.mcap", sim_file.read_bytes()[:30000])
    before = path.read_bytes()
    with pytest.raises(ValueError, match="refusing to overwrite"):
        recover(path, path)
    link = tmp_path / "link.mcap"
    link.symlink_to(path)
    with pytest.raises(ValueError, match="refusing to overwrite"):
        recover(path, link)
    result = runner.invoke(app, ["log", "recover", str(path), str(tmp_path / "." / "in.mcap")])
    assert result.exit_code == 2
    assert "refusing to overwrite" in result.output
    assert path.read_bytes() == before


def test_a_file_that_is_not_mcap(tmp_path: Path) -> None:
    for name, content in (("empty", b""), ("text", b"hello, this is not a recording\n")):
        path = write(tmp_path / f"{name}.mcap", content)
        with pytest.raises(NotMcapError):
            scan(path)
        with pytest.raises(NotMcapError):
            iter_messages(path)
        for args in (["info", str(path)], ["recover", str(path), str(tmp_path / "out.mcap")]):
            result = runner.invoke(app, ["log", *args])
            assert result.exit_code == 2, result.output
            assert "not an MCAP file" in result.output
    assert not (tmp_path / "out.mcap").exists()
    missing = runner.invoke(app, ["log", "info", str(tmp_path / "nope.mcap")])
    assert missing.exit_code == 2


def test_the_recover_command(chunked_file: Path, tmp_path: Path) -> None:
    data = chunked_file.read_bytes()
    chunks = [r for r in records(data) if r.opcode == OP_CHUNK]
    path = write(tmp_path / "cut.mcap", data[: chunks[5].offset + 300])
    out = tmp_path / "sub" / "fixed.mcap"
    result = runner.invoke(app, ["log", "recover", str(path), str(out)])
    assert result.exit_code == 0, result.output
    expected = sum(len(v) for k, v in chunk_messages(chunked_file).items() if k < chunks[5].offset)
    assert f"{expected:,} messages" in result.stdout
    assert "truncated at offset" in result.stdout
    assert "run_end     missing" in result.stdout
    assert "complete and indexed" in result.stdout
    assert_complete_and_indexed(out, expected)
    info = runner.invoke(app, ["log", "info", str(out)])
    assert "complete and indexed" in info.stdout and "recovered   from" in info.stdout
    as_json = runner.invoke(app, ["log", "recover", str(path), str(out), "--json"])
    assert as_json.exit_code == 0, as_json.output
    report = json.loads(as_json.stdout)
    assert report["messages"] == expected and report["losses_unknown"] is True


def _foxglove_file(path: Path) -> None:
    """A recording with a channel of a schema that is not ours."""
    with open(path, "wb") as f:
        writer = Writer(f, chunk_size=2048)
        writer.start(profile="swarm", library="test")
        pose = writer.register_schema(
            name="foxglove.PoseInFrame",
            encoding=SchemaEncoding.JSONSchema,
            data=b'{"type": "object"}',
        )
        channel = writer.register_channel(
            topic="/foxglove/uav1/pose", message_encoding=MessageEncoding.JSON, schema_id=pose
        )
        raw = writer.register_channel(topic="/raw", message_encoding="", schema_id=0)
        for i in range(200):
            payload = json.dumps({"timestamp": i, "frame_id": "world", "x": i * 0.5}).encode()
            writer.add_message(channel, log_time=i * 100, data=payload, publish_time=i * 100)
            writer.add_message(raw, log_time=i * 100 + 1, data=bytes([i]), publish_time=0)
        writer.finish()  # type: ignore[no-untyped-call]


def test_unknown_schemas_are_listed_and_copied(tmp_path: Path) -> None:
    whole = tmp_path / "fox.mcap"
    _foxglove_file(whole)
    info = info_dict(scan(whole))
    assert info["schemas"] == ["foxglove.PoseInFrame"]
    assert {c["topic"]: (c["schema"], c["messages"]) for c in info["channels"]} == {
        "/foxglove/uav1/pose": ("foxglove.PoseInFrame", 200),
        "/raw": ("", 200),
    }
    data = whole.read_bytes()
    chunks = [r for r in records(data) if r.opcode == OP_CHUNK]
    path = write(tmp_path / "fox-cut.mcap", data[: chunks[-2].end])
    got, _ = read_back(path)
    out = recover(path, tmp_path / "fox-out.mcap")
    assert_complete_and_indexed(out.output, len(got))
    with open(out.output, "rb") as f:
        summary = SeekingReader(f).get_summary()
        assert summary is not None
        [schema] = summary.schemas.values()
        assert (schema.name, schema.encoding, schema.data) == (
            "foxglove.PoseInFrame",
            "jsonschema",
            b'{"type": "object"}',
        )
    assert list(iter_messages(out.output)) == got
    assert "foxglove.PoseInFrame" in format_info(scan(path))


def test_damage_crc_of_attachments_is_the_libraries(sim_file: Path) -> None:
    """The attachment CRC checked here is the one the mcap writer computes."""
    data = sim_file.read_bytes()
    a = next(r for r in records(data) if r.opcode == OP_ATTACHMENT)
    body = data[a.offset + 9 : a.end]
    assert struct.unpack("<I", body[-4:])[0] == zlib.crc32(body[:-4])


# -- the recorder killed mid-run (real processes) --------------------------------------------


@pytest.mark.integration
def test_a_recording_whose_recorder_was_sigkilled_is_recovered(tmp_path: Path) -> None:
    scenario = cfg.apply_overrides(
        cfg.load_scenario("paper-straight"), source="test", steps=3000, controller="backstepping"
    )
    from swarm.run.launcher import Child, RunOptions, run_distributed

    spawned: list[Child] = []
    killed = threading.Event()
    kill_step: list[int] = []

    def progress(step: int, _total: int) -> None:
        # ~6 KiB per step: by step 600 several 1 MiB chunks are on disk.
        if step >= 600 and not killed.is_set():
            killed.set()
            kill_step.append(step)
            recorder = next(c for c in spawned if c.role == "recorder")
            os.kill(recorder.pid, signal.SIGKILL)  # that PID only, never by name

    out = tmp_path / "killed.mcap"
    result = run_distributed(
        scenario,
        out=out,
        options=RunOptions(run_id=f"killrec{os.getpid()}", startup_timeout_s=120),
        progress=progress,
        on_spawned=spawned.extend,
    )
    assert killed.is_set(), "the run ended before the kill"
    assert result.exit_code != 0  # the run reports the dead recorder
    recorder = next(c for c in spawned if c.role == "recorder")
    assert recorder.process.returncode == -signal.SIGKILL
    assert all(c.process.poll() is not None for c in spawned)

    partial = scan(out)
    assert partial.truncated and partial.method == "linear" and not partial.finalised
    assert partial.config() is not None  # the attachment was written at the start
    assert partial.clock is not None and partial.clock.last_state == "running"
    assert 0 < partial.clock.last_step <= kill_step[0] + 50

    fixed = tmp_path / "recovered.mcap"
    cli = runner.invoke(app, ["log", "recover", str(out), str(fixed)])
    assert cli.exit_code == 0, cli.output
    assert_complete_and_indexed(fixed, partial.message_count)
    rec = read_recording(fixed)
    assert rec.config_json == cfg.to_json(scenario)
    assert "run_end" not in rec.metadata and RECOVERED_METADATA in rec.metadata
    run_id = rec.metadata["run"]["run_id"]
    clock_steps = [m.step for k, _t, m in rec.messages if k == keys.clock(run_id)]
    assert clock_steps[0] == 0 and clock_steps == sorted(clock_steps)
    assert len(clock_steps) >= 100 and clock_steps[-1] == partial.clock.last_step
    assert rec.metadata[RECOVERED_METADATA]["truncated"] == "yes"
