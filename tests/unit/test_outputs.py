"""Default output names carry what differs from the scenario file; nothing is overwritten
unless asked (swarm/run/outputs.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm.core import config as cfg
from swarm.run.outputs import OutputExistsError, changed_fields, claim_output, default_recording


def _base() -> cfg.Scenario:
    return cfg.load_scenario("paper-8")


def test_an_unchanged_scenario_is_named_by_scenario_controller_and_seed() -> None:
    base = _base()
    assert changed_fields(base, base) == []
    path = default_recording(base, base, mode="sim")
    assert path == Path("runs") / f"paper-8-{base.controller.kind}-seed{base.seed}.mcap"
    assert default_recording(base, base, mode="run").name.endswith("-run.mcap")


def test_faults_and_overrides_appear_in_the_name() -> None:
    base = _base()
    faulted = cfg.set_fields(
        base, {"faults.vision.loss_p": 0.3, "faults.vision.latency_s": 0.2}, source="t"
    )
    assert changed_fields(base, faulted) == [
        ("faults.vision.latency_s", 0.2),
        ("faults.vision.loss_p", 0.3),
    ]
    name = default_recording(base, faulted, mode="run").name
    assert (
        name
        == f"paper-8-{base.controller.kind}-seed0-vision.latency_s=0.2-vision.loss_p=0.3-run.mcap"
    )
    plain = default_recording(base, base, mode="run").name
    assert name != plain


def test_controller_seed_and_steps_are_named_once() -> None:
    base = _base()
    other = cfg.apply_overrides(base, source="t", controller="qp", seed=4, steps=30)
    assert changed_fields(base, other) == [("time.steps", 30)]
    assert default_recording(base, other, mode="sim").name == "paper-8-qp-seed4-steps=30.mcap"


def test_many_changes_give_a_short_name_with_a_hash() -> None:
    base = _base()
    many = cfg.set_fields(
        base,
        {f"faults.{link}.loss_p": 0.1 for link in ("vision", "plan", "command")}
        | {f"faults.{link}.latency_s": 0.05 for link in ("vision", "plan", "command")},
        source="t",
    )
    name = default_recording(base, many, mode="sim").name
    assert len(name) < 100 and "-changes-" in name
    fewer = cfg.set_fields(base, {"faults.vision.loss_p": 0.1}, source="t")
    assert default_recording(base, fewer, mode="sim").name != name


def test_a_default_name_that_exists_gets_the_next_free_number(tmp_path: Path) -> None:
    path = tmp_path / "a.mcap"
    assert claim_output(path, explicit=False, force=False) == path
    path.write_bytes(b"old")
    second = claim_output(path, explicit=False, force=False)
    assert second == tmp_path / "a-2.mcap"
    second.write_bytes(b"old")
    assert claim_output(path, explicit=False, force=False) == tmp_path / "a-3.mcap"
    assert path.read_bytes() == b"old"


def test_an_explicit_existing_file_is_refused_unless_forced(tmp_path: Path) -> None:
    path = tmp_path / "mine.mcap"
    path.write_bytes(b"old")
    with pytest.raises(OutputExistsError, match="--force"):
        claim_output(path, explicit=True, force=False)
    assert claim_output(path, explicit=True, force=True) == path
    assert claim_output(path, explicit=False, force=True) == path


def test_a_generated_formation_is_named_by_its_size() -> None:
    base = _base()
    bigger = cfg.apply_overrides(base, source="t", agents=16)
    assert changed_fields(base, bigger) == [("agents", 16)]
    assert default_recording(base, bigger, mode="run").name.endswith("-seed0-agents=16-run.mcap")
