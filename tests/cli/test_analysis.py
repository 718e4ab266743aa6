"""Offline analysis of recordings (swarm/results/analysis.py, ``swarm analyze``, ``swarm compare``).

Every recording here is a real file in tmp_path written by ``swarm sim``, ``run_distributed``
or a
:class:`~swarm.recording.writer.Recorder` fed with a real run's messages (to lose, repeat or cut
some of them on purpose); every expected number is recomputed independently from
:func:`swarm.recording.writer.read_recording`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import pytest
from conftest import PAPER_8_V1, count_sequences, report_json, strict_json_loads
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.records import Message as McapMessage
from mcap.stream_reader import breakup_chunk
from typer.testing import CliRunner

from cli import app
from swarm.core import config as cfg
from swarm.core.messages import (
    Command,
    Event,
    Faults,
    Message,
    Plan,
    Sensors,
    Telemetry,
    Truth,
    encode,
)
from swarm.core.metrics import compute_metrics, formation_errors, settling_time
from swarm.recording.writer import Recorder, read_recording
from swarm.results.analysis import analyze_recording
from swarm.results.compare import compare_recordings, recording_labels
from swarm.results.constraints import SEPARATION_THRESHOLD_M

runner = CliRunner()


def _sim(tmp_path: Path, *args: str, name: str = "run.mcap") -> tuple[Path, dict[str, Any]]:
    out = tmp_path / name
    result = runner.invoke(app, ["sim", *args, "--out", str(out), "--force", "--json"])
    assert result.exit_code == 0, result.output
    summary: dict[str, Any] = strict_json_loads(result.stdout)
    return out, summary


def _analyze_json(path: Path) -> dict[str, Any]:
    result = runner.invoke(app, ["analyze", str(path), "--json"])
    assert result.exit_code == 0, result.output
    report: dict[str, Any] = strict_json_loads(result.stdout)
    return report


def _truth(path: Path) -> list[Truth]:
    frames = [m for _k, _t, m in read_recording(path).messages if isinstance(m, Truth)]
    return sorted(frames, key=lambda m: m.step)


def _scenario(path: Path) -> cfg.Scenario:
    data = read_recording(path).config_json
    assert data is not None
    return cfg.from_json(data, source=str(path))


def _rerecord(
    source: Path,
    target: Path,
    *,
    chunk_size: int = 1 << 20,
    config_json: bytes | None = None,
    copies: Callable[[int, str, Message], int] = lambda _i, _k, _m: 1,
    extra: dict[int, list[tuple[str, Message]]] | None = None,
    finish: bool = True,
) -> None:
    """Write ``source``'s messages into a new recording through a real Recorder: each message
    ``copies(index, key, message)`` times, with its original log time; after message i, the
    ``extra[i]`` ones."""
    rec = read_recording(source)
    now = [0]
    with open(target, "wb") as stream:
        recorder = Recorder(
            stream,
            run_id="sim",
            config_json=config_json if config_json is not None else (rec.config_json or b"{}"),
            metadata={"mode": "sim"},
            log_time_ns=lambda: now[0],
            chunk_size=chunk_size,
        )
        for index, (key, log_ns, message) in enumerate(rec.messages):
            now[0] = log_ns
            for _ in range(copies(index, key, message)):
                recorder.on_message(key, encode(message))
            for extra_key, extra_message in (extra or {}).get(index, []):
                recorder.on_message(extra_key, encode(extra_message))
        if finish:
            recorder.close()
        else:  # as if killed: what the writer flushed so far, no run_end, no summary
            stream.flush()


# -- the run summary, recomputed -------------------------------------------------------------


@pytest.mark.parametrize(
    ("scenario", "controller"),
    [
        ("paper-straight", "dmpc"),
        ("paper-straight", "backstepping"),
        ("paper-turn", "qp"),
        ("paper-8", "dmpc"),
    ],
)
def test_analyze_equals_the_summary_swarm_sim_printed(
    tmp_path: Path, scenario: str, controller: str
) -> None:
    path, summary = _sim(tmp_path, scenario, "-c", controller, "--steps", "30")
    report = _analyze_json(path)
    assert report["metrics"] == summary["metrics"]
    for key in ("scenario", "controller", "agents", "steps", "seed", "dt"):
        assert report[key] == summary[key], key
    assert report["messages"]["published"] == summary["messages"]["published"]
    assert report["messages"]["recorded"] == summary["messages"]["recorded"]
    assert (report["messages"]["lost"], report["messages"]["duplicated"]) == (0, 0)
    assert report["status"] == "ok" and report["complete"] and report["warnings"] == []
    assert report["mode"] == "sim" and report["final_state"] == "done"


@pytest.mark.integration
def test_analyze_equals_the_summary_of_a_distributed_run(tmp_path: Path) -> None:
    from swarm.run.launcher import RunOptions, run_distributed

    s = cfg.apply_overrides(
        cfg.load_scenario("paper-straight"), source="paper-straight", steps=20, controller="dmpc"
    )
    result = run_distributed(
        s, out=tmp_path / "run.mcap", options=RunOptions(startup_timeout_s=120)
    )
    assert result.exit_code == 0, result.summary.exit
    summary = result.summary
    report = analyze_recording(tmp_path / "run.mcap").report
    assert report.metrics is not None and report.metrics == summary.metrics
    assert report.messages.published == summary.messages.published
    assert report.messages.recorded == summary.messages.recorded
    assert report.messages.lost == summary.messages.lost == 0
    assert report.messages.duplicated == summary.messages.duplicated == 0
    assert (report.steps, report.complete, report.status) == (
        summary.steps,
        summary.complete,
        summary.status,
    )
    assert (report.degraded, report.lost_agents) == (summary.degraded, summary.lost_agents)
    assert report.events.counts == summary.events
    assert report.timing.steps_per_s == summary.steps_per_s
    assert report.mode == "distributed" and report.warnings == summary.warnings == []


# -- per agent, links, constraints, events ---------------------------------------------------


def test_per_agent_metrics_and_solve_times(tmp_path: Path) -> None:
    path, _ = _sim(tmp_path, "paper-8", "-c", "backstepping", "--steps", "40")
    report = report_json(path)
    s = _scenario(path)
    truth = _truth(path)
    positions = np.array([m.states for m in truth])[:, :, :3]
    reference = np.array([m.reference_pos_m for m in truth])
    inputs = np.array([m.inputs_mps2 for m in truth[1:]])
    err = formation_errors(positions, reference, np.asarray(s.formation.offsets_m))
    telemetry = [m for _k, _t, m in read_recording(path).messages if isinstance(m, Telemetry)]
    rows = report["per_agent"]
    assert [r["uav"] for r in rows] == list(range(1, 9))
    for i, row in enumerate(rows):
        e = err[:, i]
        assert row["error_rms_m"] == pytest.approx(math.sqrt(float(np.mean(e**2))), rel=1e-12)
        assert row["error_final_m"] == e[-1] and row["error_max_m"] == e.max()
        assert row["settling_time_s"] == settling_time(e[:, None], s.time.ts_s)
        u = inputs[:, i]
        assert row["control_effort"] == pytest.approx(float((u**2).sum() * 0.1), rel=1e-12)
        assert row["control_tv"] == pytest.approx(float(np.abs(np.diff(u, axis=0)).sum()))
        solve = [m.solve_ms for m in telemetry if m.agent == i + 1]
        assert row["solve_ms"]["n"] == len(solve) == 40
        assert row["solve_ms"]["p50"] == float(np.percentile(solve, 50))
        assert row["solve_ms"]["p99"] == float(np.percentile(solve, 99))
        assert row["solve_ms"]["max"] == max(solve)
    # The leader's row is its tracking error: the summary's leader RMS.
    assert rows[0]["error_rms_m"] == pytest.approx(report["metrics"]["leader_tracking_rms_m"])


def test_link_accounting_equals_the_fault_records(tmp_path: Path) -> None:
    path, _ = _sim(
        tmp_path,
        "paper-8",
        "-c",
        "backstepping",
        "--steps",
        "40",
        "--dropout",
        "0.3",
        "--latency",
        "0.2",
        "--jitter",
        "0.05",
        "--fault",
        "command.loss_p=0.2",
    )
    rec = read_recording(path)
    sent: dict[tuple[str, int, int], int] = {}
    actions: dict[tuple[str, int, int], list[Any]] = {}
    for _k, _t, m in rec.messages:
        if isinstance(m, Sensors):
            for v in m.vision:
                sent[("vision", v.target, m.agent)] = sent.get(("vision", v.target, m.agent), 0) + 1
        elif isinstance(m, Command):
            sent[("command", m.agent, m.agent)] = sent.get(("command", m.agent, m.agent), 0) + 1
        elif isinstance(m, Faults):
            for imp in m.impairments:
                actions.setdefault((imp.link, imp.source, imp.target), []).append(imp)
    links = report_json(path)["links"]
    by_link = {(r["kind"], r["source"], r["target"]): r for r in links["by_link"]}
    assert set(by_link) == set(sent)
    for link, row in by_link.items():
        imps = actions.get(link, [])
        lost = sum(i.action == "lost" for i in imps)
        delays = [i.delay_s for i in imps if i.action == "delayed"]
        assert row["sent"] == sent[link]
        assert (row["lost"], row["dropped"], row["delayed"]) == (lost, lost, len(delays))
        if delays:
            assert row["delay_s"]["p50"] == float(np.percentile(delays, 50))
            assert row["delay_s"]["p90"] == float(np.percentile(delays, 90))
            assert row["delay_s"]["max"] == max(delays)
    kinds = {r["kind"]: r for r in links["by_kind"]}
    # 7 vision edges x 40 bundles; 8 commands x 40 steps; losses at about the configured rates.
    assert kinds["vision"]["sent"] == 280 and kinds["command"]["sent"] == 320
    assert 0.15 < kinds["vision"]["lost"] / 280 < 0.45
    assert 0.08 < kinds["command"]["lost"] / 320 < 0.35
    assert kinds["command"]["delayed"] == 0 and kinds["vision"]["delayed"] > 100
    delay = kinds["vision"]["delay_s"]  # 0.2 s +- 0.05 s uniform
    assert 0.15 <= delay["p50"] <= delay["p90"] <= delay["max"] <= 0.25


def test_plan_links_count_every_subscriber(tmp_path: Path) -> None:
    from swarm.run.sim import run_sim

    base = cfg.apply_overrides(
        cfg.load_scenario("paper-straight"), source="test", steps=20, controller="dmpc"
    )
    s = cfg.set_fields(
        base,
        {
            "controller.communication": True,
            "faults.plan.loss_p": 0.5,
            "faults.plan.latency_s": 0.1,
        },
        source="test",
    )
    run_sim(s, out=tmp_path / "comm.mcap")
    report = report_json(tmp_path / "comm.mcap")
    plans: dict[int, int] = {}
    for _k, _t, m in read_recording(tmp_path / "comm.mcap").messages:
        if isinstance(m, Plan):
            plans[m.agent] = plans.get(m.agent, 0) + 1
    rows = [r for r in report["links"]["by_link"] if r["kind"] == "plan"]
    edges = {(int(o), int(t)) for o, t in s.formation.sensing}
    assert {(r["target"], r["source"]) for r in rows} == edges
    for row in rows:
        assert row["sent"] == plans[row["source"]] == 20
        # Every delivered plan is late; the last one may still be waiting in its receiver's
        # queue when the run ends (not decided by the link yet).
        assert row["sent"] - 1 <= row["lost"] + row["delayed"] <= row["sent"]
    plan_kind = next(r for r in report["links"]["by_kind"] if r["kind"] == "plan")
    assert 0.3 < plan_kind["lost"] / plan_kind["sent"] < 0.7
    assert plan_kind["delay_s"]["p50"] == plan_kind["delay_s"]["max"] == 0.1


def test_constraint_violations_against_the_scenario_limits(tmp_path: Path) -> None:
    # The frozen 3 m/s paper-8: v_max = 4 below is then still above the reference speed.
    path, _ = _sim(tmp_path, PAPER_8_V1, "-c", "backstepping", "--steps", "40")
    # The same messages under tighter limits than the run had: every one is then violated
    # somewhere, and the counts can be checked against the arrays.
    s = _scenario(path)
    tight = msgspec.structs.replace(
        s,
        vehicle=msgspec.structs.replace(
            s.vehicle,
            v_max_mps=4.0,
            gamma_max_rad=0.01,
            a_max_mps2=(1.0, 1.0, 1.0),
            da_max_mps2=(0.5, 0.5, 0.5),
        ),
    )
    tight_path = tmp_path / "tight.mcap"
    _rerecord(path, tight_path, config_json=cfg.to_json(tight))
    c = report_json(tight_path)["constraints"]
    truth = _truth(path)
    states = np.array([m.states for m in truth])
    inputs = np.array([m.inputs_mps2 for m in truth])
    commands = np.full(inputs.shape, np.nan)
    for _k, _t, m in read_recording(path).messages:
        if isinstance(m, Command):
            commands[m.step, m.agent - 1] = m.u_mps2
    assert c["speed_high"]["count"] == int((states[:, :, 3] > 4.0 + 1e-9).sum()) > 0
    assert c["speed_high"]["worst"] == states[:, :, 3].max()
    assert c["speed_low"]["count"] == 0
    assert c["gamma"]["count"] == int((np.abs(states[:, :, 5]) > 0.01 + 1e-9).sum()) > 0
    assert c["gamma"]["worst"] == np.abs(states[:, :, 5]).max()
    applied = np.abs(inputs[1:])
    assert c["input_applied"]["count"] == int((applied > 1.0 + 1e-9).sum()) > 0
    assert c["input_applied"]["worst"] == applied.max()
    k, i, axis = np.unravel_index(int(np.argmax(applied)), applied.shape)
    worst = (c["input_applied"]["worst_step"], c["input_applied"]["worst_uav"])
    assert worst == (k + 1, i + 1)
    assert c["input_applied"]["worst_axis"] == "xyz"[axis]
    rate = np.abs(np.diff(inputs, axis=0))
    assert c["rate_applied"]["count"] == int((rate > 0.5 + 1e-9).sum()) > 0
    with np.errstate(invalid="ignore"):
        asked = np.abs(commands) > 1.0 + 1e-9
        jumps = np.abs(commands - inputs) > 0.5 + 1e-9
    assert c["input_commanded"]["count"] == int(asked.sum()) > 0
    assert c["rate_commanded"]["count"] == int(jumps.sum()) > 0
    # Separation: every pair closer than 1 m at every step, by brute force.
    p = states[:, :, :3]
    d = np.linalg.norm(p[:, :, None, :] - p[:, None, :, :], axis=-1)
    upper = np.triu(np.ones(d.shape[1:], dtype=bool), k=1)
    close = (d < SEPARATION_THRESHOLD_M) & upper
    assert c["separation"]["count"] == int(close.sum())
    assert c["separation"]["steps"] == int(close.any(axis=(1, 2)).sum())
    assert c["separation"]["worst"] == pytest.approx(float(d[:, upper].min()), abs=1e-12)
    # Under the run's own limits nothing applied is beyond them (the world saturates).
    own = report_json(path)["constraints"]
    for name in ("input_applied", "rate_applied", "speed_low", "speed_high", "gamma"):
        assert own[name]["count"] == 0, name


def test_events_timeline_in_file_order(tmp_path: Path) -> None:
    path, _ = _sim(tmp_path, "paper-straight", "--steps", "30", "--kill", "3@1", "--restart", "3@2")
    report = report_json(path)
    events = [m for _k, _t, m in read_recording(path).messages if isinstance(m, Event)]
    timeline = report["events"]["timeline"]
    assert [(e["step"], e["kind"], e["detail"], e["source"], e["publisher"]) for e in timeline] == [
        (e.step, e.kind, e.detail, e.source, e.publisher) for e in events
    ]
    assert [e["kind"] for e in timeline] == ["fault_kill", "fault_restart"]
    assert report["events"]["counts"] == {"fault_kill": 1, "fault_restart": 1}
    publishers = {p["publisher"] for p in report["messages"]["by_publisher"]}
    assert {"agent/3", "agent/3~1", "world"} <= publishers
    assert report["degraded"] is False


def test_an_agent_lost_marks_the_run_degraded(tmp_path: Path) -> None:
    path, _ = _sim(tmp_path, "paper-straight", "-c", "backstepping", "--steps", "20")
    lost = Event(
        publisher="world",
        step=7,
        seq=0,
        t_s=0.7,
        kind="agent_lost",
        detail="agent 2 left the run",
        source="swarm/sim/agent/2/alive",
    )
    degraded = tmp_path / "degraded.mcap"
    _rerecord(path, degraded, extra={100: [("swarm/sim/events", lost)]})
    report = report_json(degraded)
    assert report["degraded"] is True and report["lost_agents"] == [2]
    assert report["events"]["counts"] == {"agent_lost": 1}
    (event,) = report["events"]["timeline"]
    assert (event["step"], event["t_s"], event["publisher"]) == (7, 0.7, "world")


def test_lost_and_duplicated_messages_per_publisher_and_kind(tmp_path: Path) -> None:
    path, _ = _sim(tmp_path, "paper-straight", "-c", "backstepping", "--steps", "30")
    rec = read_recording(path)

    def copies(index: int, key: str, message: Message) -> int:
        if key.endswith("agent/2/sensors") and message.step in (3, 4, 9):
            return 0  # three bundles lost: each between two sensors of the world
        if key.endswith("agent/1/telemetry") and message.step == 5:
            return 0  # between a command and a command: not attributable
        return 1

    # Truths 7 and 12 duplicated, each copy arriving after the next truth: a late duplicate (the
    # recorder itself refuses a byte-identical repeat of the last payload on a key).
    truths = {
        m.step: (i, k, t, m) for i, (k, t, m) in enumerate(rec.messages) if isinstance(m, Truth)
    }
    extra = {truths[s + 1][0]: [(truths[s][1], truths[s][3])] for s in (7, 12)}
    damaged = tmp_path / "damaged.mcap"
    _rerecord(path, damaged, copies=copies, extra=extra)
    report = report_json(damaged)
    kept = [(k, t, m) for i, (k, t, m) in enumerate(rec.messages) for _ in range(copies(i, k, m))]
    kept += [(k, 0, m) for added in extra.values() for k, m in added]
    published, lost, duplicated = count_sequences(kept)
    msgs = report["messages"]
    assert (msgs["published"], msgs["lost"], msgs["duplicated"]) == (published, 4, 2)
    assert lost == 4 and duplicated == 2
    pubs = {p["publisher"]: p for p in msgs["by_publisher"]}
    assert (pubs["world"]["lost"], pubs["world"]["duplicated"]) == (3, 2)
    assert (pubs["agent/1"]["lost"], pubs["agent/1"]["duplicated"]) == (1, 0)
    kinds = {k["kind"]: k for k in msgs["by_kind"]}
    assert kinds["sensors"]["lost"] == 3
    assert kinds["truth"]["duplicated"] == 2
    assert msgs["lost_unattributed"] == 1
    # A duplicated truth does not count twice in the metrics.
    assert report["metrics"]["formation_rms_m"] == report_json(path)["metrics"]["formation_rms_m"]


# -- damaged recordings ----------------------------------------------------------------------


def _chunks(path: Path) -> list[Any]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)


def _multi_chunk(tmp_path: Path, steps: int = 60) -> Path:
    path, _ = _sim(tmp_path, "paper-straight", "-c", "backstepping", "--steps", str(steps))
    chunked = tmp_path / "chunked.mcap"
    _rerecord(path, chunked, chunk_size=16 * 1024)
    assert len(_chunks(chunked)) >= 4
    return chunked


def test_truncated_inside_a_chunk_is_analysed_as_far_as_it_goes(tmp_path: Path) -> None:
    # One 1 MiB chunk, zstd blocks of 128 KiB: a cut one leaves whole blocks to read.
    path, _ = _sim(tmp_path, "paper-8", "-c", "backstepping", "--steps", "60")
    middle = _chunks(path)[0]
    assert middle.uncompressed_size > 512 * 1024
    cut = middle.chunk_start_offset + int(middle.chunk_length * 0.6)
    data = path.read_bytes()
    short = tmp_path / "short.mcap"
    short.write_bytes(data[:cut])

    result = runner.invoke(app, ["analyze", str(short), "--json"])
    assert result.exit_code == 0, result.output
    report = strict_json_loads(result.stdout)
    steps = report["last_step"]
    assert 0 < steps < 60 and report["steps"] == steps
    (warning,) = report["warnings"]
    assert warning.startswith(f"recording ends at step {steps} of 60: no final clock, no run_end")
    assert f"file truncated at byte {middle.chunk_start_offset} inside a chunk record" in warning
    part = report["damage"]["partial_chunk"]
    assert part["recovered_messages"] > 0 and part["lost_messages_estimate"] > 0
    assert f"{part['recovered_messages']} messages recovered from it" in warning
    assert "warning: recording ends at step" in result.stderr
    assert not report["complete"] and report["status"] == "unfinished"
    # What was read is the beginning of the run: its metrics are those of the first frames.
    full = _truth(path)[: steps + 1]
    s = _scenario(path)
    expected = compute_metrics(
        positions_m=np.array([m.states for m in full])[:, :, :3],
        reference_m=np.array([m.reference_pos_m for m in full]),
        inputs_mps2=np.array([m.inputs_mps2 for m in full[1:]]),
        offsets_m=np.asarray(s.formation.offsets_m),
        ts_s=s.time.ts_s,
        solve_ms=[],
    )
    for key in ("formation_rms_m", "iae_m_s", "control_tv", "min_separation_m"):
        assert report["metrics"][key] == getattr(expected, key), key
    # More bytes, more messages: the recovered part of the chunk is used.
    whole_chunks = tmp_path / "whole.mcap"
    whole_chunks.write_bytes(data[: middle.chunk_start_offset])
    assert report_json(whole_chunks)["messages"]["recorded"] < report["messages"]["recorded"]
    # The table output carries the warning too.
    text = runner.invoke(app, ["analyze", str(short)])
    assert text.exit_code == 0 and "recording ends at step" in text.stdout


def test_recorder_killed_between_chunks(tmp_path: Path) -> None:
    path, _ = _sim(tmp_path, "paper-straight", "-c", "backstepping", "--steps", "60")
    killed = tmp_path / "killed.mcap"
    _rerecord(path, killed, chunk_size=16 * 1024, finish=False)
    report = report_json(killed)
    assert report["warnings"], report
    (warning,) = report["warnings"]
    assert "no final clock, no run_end metadata" in warning
    assert report["last_step"] < 60
    # Exactly at a record boundary after a chunk and its message indexes.
    chunked = _multi_chunk(tmp_path)
    chunks = _chunks(chunked)
    second = chunks[1]
    end = second.chunk_start_offset + second.chunk_length + second.message_index_length
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(chunked.read_bytes()[:end])
    report = report_json(cut)
    assert f"file ends at byte {end}, between two records" in report["warnings"][0]
    assert report["damage"]["partial_chunk"] is None


def test_a_corrupt_chunk_is_reported_and_skipped(tmp_path: Path) -> None:
    chunked = _multi_chunk(tmp_path)
    chunks = _chunks(chunked)
    bad = chunks[1]
    data = bytearray(chunked.read_bytes())
    with open(chunked, "rb") as f:
        f.seek(bad.chunk_start_offset + 9)
        chunk = Chunk.read(ReadDataStream(f))
    in_chunk = sum(isinstance(r, McapMessage) for r in breakup_chunk(chunk))
    at = bad.chunk_start_offset + bad.chunk_length // 2
    data[at] ^= 0xFF
    data[at + 1] ^= 0x55
    corrupt = tmp_path / "corrupt.mcap"
    corrupt.write_bytes(bytes(data))
    report = report_json(corrupt)
    full = report_json(chunked)
    (warning,) = report["warnings"]
    assert warning.startswith(f"chunk at byte {bad.chunk_start_offset} skipped")
    (skipped,) = report["damage"]["corrupt_chunks"]
    assert skipped["messages"] == in_chunk
    assert f"its {in_chunk} messages lost" in warning
    # Nothing of it is returned, everything after it is.
    assert report["messages"]["recorded"] < full["messages"]["recorded"]
    assert report["last_step"] == full["last_step"] == 60


def test_not_a_recording_exits_2(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    result = runner.invoke(app, ["analyze", str(junk)])
    assert result.exit_code == 2 and "not an MCAP file" in result.stderr
    result = runner.invoke(app, ["analyze", str(tmp_path / "missing.mcap")])
    assert result.exit_code == 2 and "cannot read" in result.stderr


def test_analyze_prints_tables(tmp_path: Path) -> None:
    path, _ = _sim(tmp_path, "paper-straight", "--steps", "20", "--kill", "2@1")
    result = runner.invoke(app, ["analyze", str(path)])
    assert result.exit_code == 0, result.output
    for title in ("per agent", "messages per publisher", "links", "constraint", "events (1)"):
        assert title in result.stdout, title
    assert "fault_kill" in result.stdout


# -- compare ---------------------------------------------------------------------------------


def test_compare_side_by_side_with_an_overlay_plot(tmp_path: Path) -> None:
    a, sa = _sim(tmp_path, "paper-straight", "-c", "backstepping", "--steps", "40", name="a.mcap")
    b, sb = _sim(tmp_path, "paper-straight", "-c", "dmpc", "--steps", "40", name="b.mcap")
    result = runner.invoke(app, ["compare", str(a), str(b), "--json", "-o", str(tmp_path / "c")])
    assert result.exit_code == 0, result.output
    report = strict_json_loads(result.stdout)
    labels = [r["label"] for r in report["recordings"]]
    assert labels == ["paper-straight/backstepping/seed0", "paper-straight/dmpc/seed0"]
    assert report["recordings"][0]["metrics"] == sa["metrics"]
    assert report["recordings"][1]["metrics"] == sb["metrics"]
    plot = Path(report["plot"])
    assert plot == tmp_path / "c" / "compare.png"
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and plot.stat().st_size > 20_000
    table = runner.invoke(app, ["compare", str(a), str(b)], env={"COLUMNS": "160"})
    assert table.exit_code == 0
    assert "backstepping/" in table.stdout and "dmpc/" in table.stdout
    assert f"{sa['metrics']['formation_rms_m']:.3f}" in table.stdout
    # The same run twice: labels still tell them apart.
    analyses, _ = compare_recordings([a, a])
    assert len(set(recording_labels(analyses))) == 2
    assert runner.invoke(app, ["compare", str(a)]).exit_code == 2


def test_a_controllers_named_values_are_summarised_per_agent(tmp_path: Path) -> None:
    """``Decision.telemetry`` (examples/formation_pd.py: position_error_m) in ``swarm analyze``:
    per UAV and name, the periods, mean, extremes and last value of what was recorded."""
    out = tmp_path / "pd.mcap"
    plugin = str(Path(__file__).parents[2] / "examples" / "formation_pd.py") + ":PLUGIN"
    done = CliRunner().invoke(app, ["sim", "-c", plugin, "--steps", "12", "--out", str(out)])
    assert done.exit_code == 0, done.output
    recorded: dict[int, list[float]] = {}
    for _k, _t, m in read_recording(out).messages:
        if isinstance(m, Telemetry):
            recorded.setdefault(m.agent, []).append(m.values["position_error_m"])
    rows = report_json(out)["controller_values"]
    assert [(r["uav"], r["name"]) for r in rows] == [(i, "position_error_m") for i in (1, 2, 3, 4)]
    for r in rows:
        mine = recorded[r["uav"]]
        assert (r["n"], r["last"], r["min"], r["max"]) == (12, mine[-1], min(mine), max(mine))
        assert r["mean"] == pytest.approx(float(np.mean(mine)), rel=1e-12)
    shown = CliRunner().invoke(app, ["analyze", str(out)], terminal_width=200)
    assert "controller values" in shown.output and "position_error_m" in shown.output
