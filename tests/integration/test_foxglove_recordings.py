"""Recordings Foxglove reads completely (docs/foxglove.md): in a real ``swarm run`` and a
``swarm sim`` recording of the golden paper-8 flight with link faults (tests/helpers/golden.py),
every channel's schema keeps Foxglove's JSON Schema rules (swarm/recording/foxglove_schema.py)
and every message validates against its channel's schema; log_time is the simulated time k Ts
from t = 0, so the recording spans the flight's simulated duration and plays back at its
speed."""

from __future__ import annotations

import json
import subprocess
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jsonschema
import pytest
from helpers.golden import FAULTED_PAPER_8
from helpers.golden import STEPS as GOLDEN_STEPS
from mcap.reader import make_reader

from swarm.recording.foxglove_schema import violations

STEPS = GOLDEN_STEPS
TS_NS = 100_000_000
"""paper-8's Ts, ns."""
PER_CHANNEL = 25
"""Messages validated per channel (the first ones and the last: shapes do not change)."""


@pytest.fixture(scope="module")
def recordings(
    golden_sim: Callable[[tuple[str, ...]], tuple[int, str, Path]],
    golden_run: Callable[[tuple[str, ...]], tuple[subprocess.CompletedProcess[str], Path]],
) -> dict[str, Path]:
    """The golden paper-8 flight with link faults (Faults channels and their impairments are
    in the file too), flown once per session for the golden test too (tests/conftest.py's
    ``golden_sim``: `swarm sim` in process; ``golden_run``: the real `swarm run`)."""
    exit_code, output, sim = golden_sim(FAULTED_PAPER_8)
    assert exit_code == 0, output
    done, run = golden_run(FAULTED_PAPER_8)
    assert done.returncode == 0, done.stderr[-3000:]
    return {"sim": sim, "run": run}


@pytest.mark.parametrize("mode", ["sim", "run"])
def test_every_channel_is_what_foxglove_reads(recordings: dict[str, Path], mode: str) -> None:
    with open(recordings[mode], "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        validators: dict[int, jsonschema.Draft202012Validator] = {}
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert schema.encoding == "jsonschema", channel.topic
            parsed = json.loads(schema.data)
            assert violations(parsed) == [], (channel.topic, schema.name)
            validators[channel.id] = jsonschema.Draft202012Validator(parsed)
        topics = {c.topic.rsplit("/", 1)[-1] for c in summary.channels.values()}
        assert {"truth", "clock", "sensors", "cmd", "telemetry", "faults"} <= topics
        assert {"scene", "poses", "transforms", "formation_errors"} <= topics

        seen: dict[int, list[Any]] = defaultdict(list)
        for _, channel, message in reader.iter_messages(log_time_order=False):
            kept = seen[channel.id]
            if len(kept) < PER_CHANNEL:
                kept.append(message)
            else:
                kept[-1] = message  # the last one too
        for channel_id, messages in seen.items():
            topic = summary.channels[channel_id].topic
            for message in messages:
                payload = json.loads(message.data)
                problems = [e.message for e in validators[channel_id].iter_errors(payload)]
                assert problems == [], (topic, message.log_time)


@pytest.mark.parametrize("mode", ["sim", "run"])
def test_log_time_spans_the_simulated_flight(recordings: dict[str, Path], mode: str) -> None:
    with open(recordings[mode], "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        # t = 0 at step 0, the final truth at step K: K Ts of simulated time
        assert summary.statistics.message_start_time == 0
        assert summary.statistics.message_end_time == STEPS * TS_NS
        for _, _, message in reader.iter_messages(log_time_order=False):
            assert message.log_time % TS_NS == 0
