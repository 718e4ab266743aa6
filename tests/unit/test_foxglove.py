"""The recorder's Foxglove channels: every message valid against Foxglove's official schemas.

The official JSON Schemas come from the npm package ``@foxglove/schemas`` (pinned below),
installed at test time into the pytest cache and reused across runs; they are never copied into
the repository. npm (and the node it ships with) must be there: without it the tests FAIL.
"""

from __future__ import annotations

import itertools
import json
import os
import re
import shutil
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jsonschema
import msgspec
import numpy as np
import pytest
from conftest import count_sequences
from mcap.reader import make_reader

from swarm.core import config as cfg
from swarm.core.frames import direction, velocity_to_inertial
from swarm.core.messages import Event, Truth, decode
from swarm.core.metrics import formation_errors
from swarm.faults.topology import sensing_at
from swarm.recording import foxglove
from swarm.recording.writer import read_recording
from swarm.run.sim import run_sim

FOXGLOVE_SCHEMAS_VERSION = "2.1.0"
"""``@foxglove/schemas`` on npm (latest when pinned); its JSON Schemas are exported by
``@foxglove/schemas/jsonschema`` (a JS module, not .json files), read here through node."""

_DUMP_SCRIPT = """
const schemas = require(process.argv[1]);
const out = {};
for (const value of Object.values(schemas)) {
  if (value && typeof value.title === "string") out[value.title] = value;
}
process.stdout.write(JSON.stringify(out));
"""

Json = dict[str, Any]


# -- the official schemas --------------------------------------------------------------------


def install_official_schemas(cache: Path, version: str = FOXGLOVE_SCHEMAS_VERSION) -> Json:
    """The official JSON Schemas by title (``foxglove.SceneUpdate``, ...), via npm into
    ``cache`` (reused when already there)."""
    dump = cache / f"foxglove-schemas-{version}.json"
    if dump.exists():
        schemas: Json = json.loads(dump.read_text())
        return schemas
    npm, node = shutil.which("npm"), shutil.which("node")
    if npm is None or node is None:
        pytest.fail(
            "npm and node are needed to fetch the official Foxglove schemas "
            f"(@foxglove/schemas@{version}); install Node.js with npm (CI has it)",
            pytrace=False,
        )
    package = cache / "node_modules" / "@foxglove" / "schemas"
    manifest = package / "package.json"
    if not manifest.exists() or json.loads(manifest.read_text())["version"] != version:
        flags = ["--no-save", "--no-package-lock", "--ignore-scripts", "--no-audit", "--no-fund"]
        cmd = [npm, "install", *flags, "--prefix", str(cache), f"@foxglove/schemas@{version}"]
        try:
            done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{' '.join(cmd)} timed out", pytrace=False)
        if done.returncode != 0:
            pytest.fail(f"{' '.join(cmd)} failed:\n{done.stderr[-3000:]}", pytrace=False)
    assert json.loads(manifest.read_text())["version"] == version
    done = subprocess.run(
        [node, "-e", _DUMP_SCRIPT, str(package / "jsonschema")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    if done.returncode != 0:
        pytest.fail(f"reading the schemas with node failed:\n{done.stderr[-3000:]}", pytrace=False)
    schemas = json.loads(done.stdout)
    for name in ("foxglove.SceneUpdate", "foxglove.PosesInFrame", "foxglove.FrameTransforms"):
        assert name in schemas, f"{name} missing from @foxglove/schemas@{version}"
    partial = dump.with_name(f"{dump.name}.{os.getpid()}.tmp")
    partial.write_text(json.dumps(schemas))
    partial.replace(dump)
    return schemas


@pytest.fixture(scope="session")
def official(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Json:
    cache = getattr(request.config, "cache", None)  # None with -p no:cacheprovider
    directory = (
        Path(cache.mkdir("foxglove-schemas"))
        if cache is not None
        else tmp_path_factory.mktemp("foxglove-schemas")
    )
    return install_official_schemas(directory)


def test_missing_npm_fails_clearly(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.raises(pytest.fail.Exception, match="npm and node are needed"):
        install_official_schemas(tmp_path)


# -- recordings ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Derived:
    topic: str
    schema_name: str
    schema: Json
    log_time: int
    sequence: int
    payload: Json


@dataclass(frozen=True)
class Run:
    scenario: cfg.Scenario
    path: Path
    summary: dict[str, Any]
    truths: list[tuple[int, Truth]]
    """(log time, Truth), in file order."""
    events: list[tuple[int, Event]]
    """(log time, Event), in file order."""
    derived: list[Derived]
    """Every /foxglove/* message, in file order."""

    def on(self, topic: str) -> list[Derived]:
        return [d for d in self.derived if d.topic == topic]


def _scenarios() -> dict[str, cfg.Scenario]:
    straight = cfg.load_scenario("paper-straight")
    return {
        "paper-straight": cfg.apply_overrides(straight, source="test", steps=20),
        "generated-16": cfg.apply_overrides(
            straight, source="test", steps=20, agents=16, controller="backstepping"
        ),
        "topology-change": cfg.apply_overrides(
            straight,
            source="test",
            steps=20,
            controller="backstepping",
            fields={"faults.topology": [{"at_s": 1.0, "sensing": [[2, 1], [3, 1], [4, 1]]}]},
        ),
        "link-faults": cfg.apply_overrides(
            straight,
            source="test",
            steps=20,
            controller="backstepping",
            fields={
                "faults.link_down": [
                    {"kind": "vision", "source": 1, "target": 2, "start_s": 0.5, "end_s": 1.0}
                ]
            },
        ),
    }


SCENARIOS = _scenarios()


def _record(scenario: cfg.Scenario, path: Path) -> Run:
    result = run_sim(scenario, out=path)
    truths: list[tuple[int, Truth]] = []
    events: list[tuple[int, Event]] = []
    derived: list[Derived] = []
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            assert schema is not None
            if channel.topic.endswith("/world/truth"):
                truths.append((message.log_time, decode(message.data, Truth)))
            elif channel.topic.endswith("/events"):
                events.append((message.log_time, decode(message.data, Event)))
            elif channel.topic.startswith(foxglove.TOPIC_PREFIX):
                assert channel.message_encoding == "json"
                assert schema.encoding == "jsonschema"
                derived.append(
                    Derived(
                        topic=channel.topic,
                        schema_name=schema.name,
                        schema=json.loads(schema.data),
                        log_time=message.log_time,
                        sequence=message.sequence,
                        payload=json.loads(message.data),
                    )
                )
    return Run(scenario, path, result.summary, truths, events, derived)


@pytest.fixture(scope="module", params=list(SCENARIOS))
def run(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Run:
    name: str = request.param
    return _record(SCENARIOS[name], tmp_path_factory.mktemp("fox") / f"{name}.mcap")


def _validator(schema: Json) -> jsonschema.Draft202012Validator:
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def _problems(validator: jsonschema.Draft202012Validator, payload: Json) -> list[str]:
    return [
        f"{'/'.join(map(str, e.absolute_path)) or '<root>'}: {e.message}"
        for e in validator.iter_errors(payload)
    ]


# -- validity --------------------------------------------------------------------------------


def _expected_channels(run: Run) -> dict[str, str]:
    """The derived channels of a run: every Truth's, and the log when it had events."""
    used = [*foxglove.TRUTH_TOPICS, *([foxglove.LOG_TOPIC] if run.events else [])]
    return {topic: foxglove.SCHEMAS[topic][0] for topic in used}


def test_the_channels_and_their_schemas(run: Run) -> None:
    topics = {d.topic: d.schema_name for d in run.derived}
    assert topics == _expected_channels(run)
    for topic, (_, data) in foxglove.SCHEMAS.items():
        messages = run.on(topic)
        per = run.events if topic == foxglove.LOG_TOPIC else run.truths
        assert len(messages) == len(per)  # one per Truth, or per Event
        assert [d.sequence for d in messages] == list(range(len(messages)))
        assert all(d.schema == json.loads(data) for d in messages)


def _sampled(run: Run) -> list[Derived]:
    """Each channel's messages of the first 20 steps, then every 10th and the last: a
    message's shape changes with the formation (topology changes, lost UAVs), not from one
    step to the next, and jsonschema takes milliseconds per message of the official schemas."""
    last = {d.topic: d.sequence for d in run.derived}
    return [
        d
        for d in run.derived
        if d.sequence < 20 or d.sequence % 10 == 0 or d.sequence == last[d.topic]
    ]


@pytest.fixture(scope="session")
def official_validators(official: Json) -> dict[str, jsonschema.Draft202012Validator]:
    """A validator of each official schema that the derived channels use, built once (checking
    an official schema against the meta-schema costs about a second)."""
    used = {name for name, _data in foxglove.SCHEMAS.values() if name.startswith("foxglove.")}
    return {name: _validator(official[name]) for name in sorted(used)}


def test_messages_validate_against_the_official_schema(
    run: Run, official_validators: dict[str, jsonschema.Draft202012Validator]
) -> None:
    validators = official_validators
    own = foxglove.FORMATION_ERRORS_SCHEMA
    own_validators: dict[str, jsonschema.Draft202012Validator] = {}
    checked = 0
    sampled = _sampled(run)
    for d in sampled:
        if d.schema_name.startswith("foxglove."):
            validator = validators[d.schema_name]
        else:  # the project's own plottable channel: against the schema it wrote
            assert d.schema_name == own
            text = json.dumps(d.schema, sort_keys=True)
            if text not in own_validators:
                own_validators[text] = _validator(d.schema)
            validator = own_validators[text]
        assert _problems(validator, d.payload) == [], (d.topic, d.log_time)
        checked += 1
    steps = len(run.truths)
    per_channel = min(steps, 20) + len(
        [k for k in range(20, steps) if k % 10 == 0 or k == steps - 1]
    )
    truth_checked = [d for d in sampled if d.topic in foxglove.TRUTH_TOPICS]
    assert len(truth_checked) == len(foxglove.TRUTH_TOPICS) * per_channel
    assert checked == len(sampled)


def test_messages_validate_against_the_schema_in_the_file(run: Run) -> None:
    # one validator per channel (each message carries its channel's schema: the same one,
    # test_the_channels_and_their_schemas), every message checked against it
    validators = {d.topic: _validator(d.schema) for d in {d.topic: d for d in run.derived}.values()}
    for d in _sampled(run):
        assert _problems(validators[d.topic], d.payload) == [], (d.topic, d.log_time)


_FOXGLOVE_READER_TYPES = {"object", "array", "string", "number", "integer", "boolean"}


def _walk(schema: Json, path: str) -> Iterator[tuple[str, Json]]:
    yield path, schema
    if schema.get("type") == "object":
        for name, sub in schema["properties"].items():
            yield from _walk(sub, f"{path}.{name}")
    elif schema.get("type") == "array":
        yield from _walk(schema["items"], f"{path}[]")


def _official_at(schema: Json, path: str) -> Json | None:
    """The node of ``schema`` at a :func:`_walk` path (``root.entities[].id``), or None."""
    node: Json | None = schema
    for part in path.split(".")[1:]:
        name = part.removesuffix("[]")
        node = node.get("properties", {}).get(name) if node is not None else None
        if part.endswith("[]"):
            node = node.get("items") if node is not None else None
    return node


@pytest.mark.parametrize("topic", list(foxglove.SCHEMAS))
def test_own_schemas_are_what_foxglove_reads_and_match_the_official_names(
    topic: str, official: Json
) -> None:
    name, data = foxglove.SCHEMAS[topic]
    schema = json.loads(data)
    assert schema["title"] == name
    _validator(schema)
    assert "$ref" not in data.decode() and "$defs" not in data.decode()
    for path, node in _walk(schema, "root"):
        # Foxglove's JSON Schema reader: one type per property; objects list their
        # properties; arrays have typed, non-array items.
        assert node.get("type") in _FOXGLOVE_READER_TYPES, path
        if node["type"] == "object":
            assert isinstance(node.get("properties"), dict), path
        if node["type"] == "array":
            assert node["items"].get("type") in _FOXGLOVE_READER_TYPES - {"array"}, path
    if not name.startswith("foxglove."):
        return
    for path, node in _walk(schema, "root"):
        reference = _official_at(official[name], path)
        assert reference is not None, f"{name}: {path} is not in the official schema"
        if "oneOf" in reference:  # an enum of integer constants
            assert node["type"] == "integer", path
        else:
            assert node["type"] == reference["type"], path


def test_the_validation_bites(run: Run, official: Json) -> None:
    """Wrong field names, types or extra fields are caught (so the tests above mean it)."""
    scene = _validator(official["foxglove.SceneUpdate"])
    good = run.on(foxglove.SCENE_TOPIC)[-1].payload
    assert _problems(scene, good) == []

    bad = json.loads(json.dumps(good))
    arrow = bad["entities"][0]["arrows"][0]
    arrow["shaft_len"] = arrow.pop("shaft_length")
    assert any("shaft_length" in p for p in _problems(scene, bad))

    bad = json.loads(json.dumps(good))
    bad["entities"][0]["timestamp"] = {"sec": 1.5, "nsec": 0}
    assert _problems(scene, bad)

    bad = json.loads(json.dumps(good))
    bad["entities"][0]["timestamp"] = 1.5  # seconds as a number: not Foxglove's time
    assert _problems(scene, bad)

    bad = json.loads(json.dumps(good))
    bad["entities"][0]["arrows"][0]["color"] = {"red": 1.0, "g": 0.0, "b": 0.0, "a": 1.0}
    assert _problems(scene, bad)

    poses = _validator(official["foxglove.PosesInFrame"])
    bad = json.loads(json.dumps(run.on(foxglove.POSES_TOPIC)[-1].payload))
    bad["poses"][0]["orientation"].pop("w")
    assert _problems(poses, bad)

    errors = run.on(foxglove.FORMATION_ERRORS_TOPIC)[-1]
    own = _validator(errors.schema)
    assert _problems(own, {**errors.payload, "error_m": [0.0]})  # additionalProperties: false
    assert _problems(own, {**errors.payload, "errors_m": [-1.0]})


# -- content ---------------------------------------------------------------------------------


def _xyz(v: Json) -> list[float]:
    return [v["x"], v["y"], v["z"]]


def _rotate_x(q: Json) -> np.ndarray:
    """The image of +x under the quaternion ``q``."""
    x, y, z, w = q["x"], q["y"], q["z"], q["w"]
    return np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])


def test_the_scene_shows_every_uav_the_reference_the_links_and_a_trail(run: Run) -> None:
    scenes = run.on(foxglove.SCENE_TOPIC)
    n = run.scenario.n_agents
    previous: np.ndarray | None = None
    for d, (log_time, truth) in zip(scenes, run.truths, strict=True):
        assert d.log_time == log_time
        entities = d.payload["entities"]
        assert all(e["frame_id"] == foxglove.WORLD_FRAME for e in entities)
        uavs = [e for e in entities if e["id"].startswith("uav/")]
        assert [e["id"] for e in uavs] == [f"uav/{i}" for i in range(1, n + 1)]
        assert len(uavs) == n == len(truth.states)
        states = np.array(truth.states)
        for i, (entity, state) in enumerate(zip(uavs, states, strict=True), start=1):
            assert [t["text"] for t in entity["texts"]] == [f"UAV {i}"]
            (arrow,) = entity["arrows"]
            heading = direction(state[4], state[5])
            np.testing.assert_allclose(_rotate_x(arrow["pose"]["orientation"]), heading, atol=1e-5)
            length = arrow["shaft_length"] + arrow["head_length"]
            centre = np.array(_xyz(arrow["pose"]["position"])) + 0.5 * length * heading
            np.testing.assert_allclose(centre, state[:3], atol=1e-3)  # centred on the UAV
            assert entity["lifetime"] == {"sec": 0, "nsec": 0}

        (reference,) = [e for e in entities if e["id"] == "reference"]
        (sphere,) = reference["spheres"]
        np.testing.assert_allclose(_xyz(sphere["pose"]["position"]), truth.reference_pos_m)

        (links,) = [e for e in entities if e["id"] == "sensing"]
        pairs = sensing_at(run.scenario, truth.step)
        meta = {kv["key"]: kv["value"] for kv in links["metadata"]}
        assert list(meta) == ["pairs", *foxglove.LINK_STATES]
        assert meta["pairs"] == " ".join(f"{o}>{t}" for o, t in pairs)
        by_state = {state: meta[state].split() for state in foxglove.LINK_STATES}
        every = [pair for chosen in by_state.values() for pair in chosen]
        assert sorted(every) == sorted(f"{o}>{t}" for o, t in pairs)
        lines = iter(links["lines"])
        for state in foxglove.LINK_STATES:  # one line per state that has a link, in order
            if not by_state[state]:
                continue
            line = next(lines)
            assert line["type"] == 2  # LINE_LIST: segment per pair, observer first
            chosen = [tuple(map(int, pair.split(">"))) for pair in by_state[state]]
            expected = [states[k - 1, :3] for pair in chosen for k in pair]
            np.testing.assert_allclose([_xyz(p) for p in line["points"]], expected, atol=1e-4)
        assert next(lines, None) is None

        trails = [e for e in entities if e["id"].startswith("trail/")]
        if previous is None:
            assert trails == []
        else:
            (trail,) = trails
            assert trail["id"] == f"trail/{truth.step}"
            assert trail["lifetime"]["sec"] == int(foxglove.TRAIL_S)
            points = np.array([_xyz(p) for p in trail["lines"][0]["points"]])
            np.testing.assert_allclose(points[0::2], previous, atol=1e-4)
            np.testing.assert_allclose(points[1::2], states[:, :3], atol=1e-4)
            colors = trail["lines"][0]["colors"]  # each UAV's segment in its colour
            assert len(colors) == 2 * n
            for i in range(1, n + 1):
                own = msgspec.to_builtins(foxglove.uav_color(i))
                for c in colors[2 * i - 2 : 2 * i]:
                    assert [c[k] for k in "rgb"] == [own[k] for k in "rgb"]
        previous = states[:, :3]
        assert len(entities) == n + 2 + len(trails)


def test_a_link_down_window_shows_in_the_scene(tmp_path: Path) -> None:
    # [[faults.link_down]] vision 1 -> 2 in [0.5, 1.0) s: UAV 2 loses sight of UAV 1 at steps
    # 5..9; the world reports a step's faults after its Truth, so the scene shows it from the
    # next Truth on, for one Truth after the window (swarm/recording/foxglove.py, note_faults)
    run = _record(SCENARIOS["link-faults"], tmp_path / "links.mcap")
    states: dict[int, dict[str, str]] = {}
    for d, (_, truth) in zip(run.on(foxglove.SCENE_TOPIC), run.truths, strict=True):
        (links,) = [e for e in d.payload["entities"] if e["id"] == "sensing"]
        states[truth.step] = {kv["key"]: kv["value"] for kv in links["metadata"]}
    down = [k for k, meta in states.items() if "2>1" in meta["down"].split()]
    assert down == list(range(6, 11))
    assert all("2>1" in states[k]["up"].split() for k in (*range(6), *range(11, 21)))
    colors = {
        tuple(line["color"].values())
        for d in run.on(foxglove.SCENE_TOPIC)[7:9]
        for e in d.payload["entities"]
        if e["id"] == "sensing"
        for line in e["lines"]
    }
    assert len(colors) == 2  # up and down, drawn apart


def test_each_uav_has_its_colour_and_the_leader_its_own() -> None:
    colors = [msgspec.to_builtins(foxglove.uav_color(i)) for i in range(1, 12)]
    assert len({json.dumps(c) for c in colors}) == 11
    assert foxglove.uav_color(12) == foxglove.uav_color(2)  # ten follower colours in turn


def test_events_are_log_lines(run: Run) -> None:
    lines = run.on(foxglove.LOG_TOPIC)
    assert len(lines) == len(run.events)
    for d, (log_time, event) in zip(lines, run.events, strict=True):
        assert d.log_time == log_time == event.step * round(run.scenario.time.ts_s * 1e9)
        assert d.payload["level"] == foxglove.log_level(event.kind)
        assert d.payload["message"].startswith(f"{event.kind}: {event.detail}")
        assert (d.payload["name"], d.payload["line"]) == (event.publisher, event.step)
        assert d.payload["timestamp"] == {"sec": log_time // 10**9, "nsec": log_time % 10**9}
    if run.scenario.faults.topology:
        assert any("topology_changed" in d.payload["message"] for d in lines)


def test_log_levels() -> None:
    assert foxglove.log_level("controller_error") == foxglove.ERROR
    assert foxglove.log_level("fault_kill") == foxglove.WARNING
    assert foxglove.log_level("rejected_message") == foxglove.WARNING
    assert foxglove.log_level("topology_changed") == foxglove.INFO


def test_the_links_follow_a_topology_change() -> None:
    s = SCENARIOS["topology-change"]
    assert sensing_at(s, 0) != sensing_at(s, 19)  # so the links test above sees both graphs


def test_poses_and_transforms(run: Run) -> None:
    n = run.scenario.n_agents
    frames = [foxglove.uav_frame(i) for i in range(1, n + 1)] + [foxglove.REFERENCE_FRAME]
    for poses, transforms, (_, truth) in zip(
        run.on(foxglove.POSES_TOPIC), run.on(foxglove.TRANSFORMS_TOPIC), run.truths, strict=True
    ):
        states = np.array(truth.states)
        assert poses.payload["frame_id"] == foxglove.WORLD_FRAME
        got = [_xyz(p["position"]) for p in poses.payload["poses"]]
        np.testing.assert_allclose(got, states[:, :3], atol=1e-4)
        headings = [_rotate_x(p["orientation"]) for p in poses.payload["poses"]]
        np.testing.assert_allclose(headings, direction(states[:, 4], states[:, 5]), atol=1e-5)
        tfs = transforms.payload["transforms"]
        assert [t["child_frame_id"] for t in tfs] == frames
        assert {t["parent_frame_id"] for t in tfs} == {foxglove.WORLD_FRAME}
        assert [t["translation"] for t in tfs[:n]] == [
            p["position"] for p in poses.payload["poses"]
        ]
        np.testing.assert_allclose(_xyz(tfs[-1]["translation"]), truth.reference_pos_m)


def test_formation_errors_equal_the_metrics_of_the_truth(run: Run) -> None:
    messages = run.on(foxglove.FORMATION_ERRORS_TOPIC)
    states = np.array([t.states for _, t in run.truths])
    reference = np.array([t.reference_pos_m for _, t in run.truths])
    offsets = np.array(run.scenario.formation.offsets_m)
    expected = formation_errors(states[:, :, :3], reference, offsets)
    got = np.array([d.payload["errors_m"] for d in messages])
    assert got.shape == (len(run.truths), run.scenario.n_agents)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=0)
    for d, row, (_, truth) in zip(messages, expected, run.truths, strict=True):
        assert (d.payload["step"], d.payload["t_s"]) == (truth.step, truth.t_s)
        assert d.payload["rms_m"] == pytest.approx(np.sqrt(np.mean(row**2)), rel=1e-12)
        assert d.payload["followers_rms_m"] == pytest.approx(
            np.sqrt(np.mean(row[1:] ** 2)), rel=1e-12
        )
        assert d.payload["max_m"] == pytest.approx(row.max(), rel=1e-12)


def _stamps(value: Any) -> Iterator[Json]:
    """Every header timestamp in a payload (not lifetimes)."""
    if isinstance(value, dict):
        for key, sub in value.items():
            if key == "timestamp":
                yield sub
            elif key != "lifetime":
                yield from _stamps(sub)
    elif isinstance(value, list):
        for item in value:
            yield from _stamps(item)


def test_timestamps_are_the_log_times_and_increase(run: Run) -> None:
    ts_ns = round(run.scenario.time.ts_s * 1e9)
    for topic in foxglove.TRUTH_TOPICS:
        messages = run.on(topic)
        times = [d.log_time for d in messages]
        assert times == [log_time for log_time, _ in run.truths]
        assert all(a < b for a, b in itertools.pairwise(times))
        for d, (_, truth) in zip(messages, run.truths, strict=True):
            assert d.log_time == truth.step * ts_ns  # swarm sim: the simulated time
            stamps = list(_stamps(d.payload))
            assert stamps, topic
            expected = {"sec": d.log_time // 10**9, "nsec": d.log_time % 10**9}
            assert all(s == expected for s in stamps), topic


def test_the_accounting_still_counts_only_the_swarm_messages(run: Run) -> None:
    rec = read_recording(run.path)
    assert all(not k.startswith(foxglove.TOPIC_PREFIX) for k, _, _ in rec.messages)
    assert all(k.startswith("swarm/") for k in rec.channels)
    assert rec.other_channels == _expected_channels(run)
    counts = dict.fromkeys(foxglove.TRUTH_TOPICS, len(run.truths))
    if run.events:
        counts[foxglove.LOG_TOPIC] = len(run.events)
    assert rec.other_counts == counts
    published, lost, duplicated = count_sequences(rec.messages)
    assert (lost, duplicated) == (0, 0)
    assert published == len(rec.messages) == run.summary.messages.published
    assert run.summary.messages.recorded == len(rec.messages)
    assert rec.metadata["run_end"]["recorded"] == str(len(rec.messages))
    assert rec.metadata["run_end"]["derived"] == str(len(run.derived))


# -- units -----------------------------------------------------------------------------------


def test_attitude_quaternions_are_c_vi() -> None:
    rng = np.random.default_rng(3)
    chi = rng.uniform(-np.pi, np.pi, 50)
    gamma = rng.uniform(-1.2, 1.2, 50)
    q = foxglove.attitude_quaternions(chi, gamma)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-12)
    x, y, z, w = q.T
    rotation = np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )
    np.testing.assert_allclose(rotation, velocity_to_inertial(chi, gamma), atol=1e-12)


def test_timestamp_split() -> None:
    assert foxglove.timestamp(0) == foxglove.Time(sec=0, nsec=0)
    assert foxglove.timestamp(12_345_678_901) == foxglove.Time(sec=12, nsec=345_678_901)


def _truth(n: int, step: int = 0) -> Truth:
    return Truth(
        publisher="world",
        step=step,
        seq=step,
        t_s=0.1 * step,
        states=[(5.0 * i, 0.0, 100.0, 10.0, 0.1, 0.05) for i in range(n)],
        inputs_mps2=[(0.0, 0.0, 0.0)] * n,
        wind_mps=[(0.0, 0.0, 0.0)] * n,
        reference_pos_m=(0.0, 0.0, 100.0),
        reference_state=(10.0, 0.0, 0.0),
    )


def test_without_a_matching_scenario_no_errors_and_no_links(
    caplog: pytest.LogCaptureFixture,
) -> None:
    bare = foxglove.FoxgloveDeriver.from_config_json(b'{"not": "a scenario"}')
    assert bare.scenario is None
    out = dict(bare.derive(_truth(3), 0))
    assert list(out) == [foxglove.TRANSFORMS_TOPIC, foxglove.SCENE_TOPIC, foxglove.POSES_TOPIC]
    ids = [e["id"] for e in json.loads(out[foxglove.SCENE_TOPIC])["entities"]]
    assert ids == ["uav/1", "uav/2", "uav/3", "reference"]
    assert bare.derive(_truth(0, step=1), 100) == []

    four = foxglove.FoxgloveDeriver(SCENARIOS["paper-straight"])
    with caplog.at_level("WARNING", logger="swarm.recording.foxglove"):
        assert len(four.derive(_truth(3), 0)) == 3  # 3 UAVs against a 4-UAV scenario
        assert len(four.derive(_truth(3, step=1), 1)) == 3
    assert len([r for r in caplog.records if "3 UAVs, the scenario 4" in r.getMessage()]) == 1
    assert len(four.derive(_truth(4, step=2), 2)) == 4


# -- docs/foxglove.md against the channels -----------------------------------------------------

FOXGLOVE_DOC = Path(__file__).resolve().parents[2] / "docs" / "foxglove.md"


def _doc_section(title: str) -> str:
    text = FOXGLOVE_DOC.read_text(encoding="utf-8")
    start = text.index(f"\n## {title}")
    end = text.find("\n## ", start + 1)
    return text[start : end if end >= 0 else len(text)]


def _doc_kinds(paragraph: str, level: str) -> set[str]:
    """The event kinds the log-levels paragraph lists after ``level for`` (backticked)."""
    clause = paragraph.split(f"{level} for ", 1)[1].split(";", 1)[0]
    return set(re.findall(r"`(\w+)`", clause))


def test_the_docs_name_the_channels_fields_frames_and_levels_as_they_are(run: Run) -> None:
    """docs/foxglove.md, "The channels" and "The layout", against what a recording holds: every
    derived topic with its schema name, the swarm channels' schema names, the formation-error
    fields, frames, scene entities and link-state metadata, and the log levels of each kind."""
    channels = _doc_section("The channels")
    rows = dict(re.findall(r"^\| `([^`]+)` \| `([^`]+)` \|", channels, flags=re.MULTILINE))
    documented = {t: s for t, s in rows.items() if t.startswith(foxglove.TOPIC_PREFIX)}
    assert documented == {topic: name for topic, (name, _) in foxglove.SCHEMAS.items()}
    assert rows.pop("swarm/<run>/...") == "swarm.<Type>"
    with open(run.path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    own = {
        summary.schemas[c.schema_id].name
        for c in summary.channels.values()
        if not c.topic.startswith(foxglove.TOPIC_PREFIX)
    }
    assert own and all(name.startswith("swarm.") for name in own), own

    errors = run.on(foxglove.FORMATION_ERRORS_TOPIC)[-1].payload
    layout = _doc_section("The layout")
    named = set(re.findall(r"`(\w+)(?:\[\d+\])?`", channels + layout)) & {
        "errors_m", "rms_m", "followers_rms_m", "max_m", "step", "t_s",
    }  # fmt: skip
    assert {"errors_m", "followers_rms_m", "max_m"} <= named
    assert named <= set(errors)
    assert {"step", "t_s"} <= set(errors)  # "RMS and max, step and t_s"
    n = run.scenario.n_agents
    transforms = run.on(foxglove.TRANSFORMS_TOPIC)[-1].payload["transforms"]
    assert {t["parent_frame_id"] for t in transforms} == {"world"}  # "in `world`"
    frames = {t["child_frame_id"] for t in transforms}
    assert frames == {*(f"uav_{i}" for i in range(1, n + 1)), "reference"}
    assert "frames `uav_<i>` and `reference` in `world`" in channels
    entities = {e["id"]: e for e in run.on(foxglove.SCENE_TOPIC)[-1].payload["entities"]}
    assert {f"uav/{i}" for i in range(1, n + 1)} | {"reference", "sensing"} <= set(entities)
    keys = {m["key"] for m in entities["sensing"]["metadata"]}
    assert keys == {"pairs", *foxglove.LINK_STATES}
    for key in keys:
        assert f"`{key}`" in channels, key

    levels = next(p for p in channels.split("\n\n") if p.startswith("Log levels:"))
    errors_doc, warnings_doc = _doc_kinds(levels, "error"), _doc_kinds(levels, "warning")
    assert errors_doc == foxglove._ERROR_KINDS and warnings_doc == foxglove._WARNING_KINDS
    assert all(foxglove.log_level(k) == foxglove.ERROR for k in errors_doc)
    assert all(foxglove.log_level(k) == foxglove.WARNING for k in warnings_doc)
    assert "every `fault_*`" in levels and foxglove.log_level("fault_gust") == foxglove.WARNING
    for kind in {e.kind for _, e in run.events} - errors_doc - warnings_doc:
        assert kind.startswith("fault_") or foxglove.log_level(kind) == foxglove.INFO, kind
