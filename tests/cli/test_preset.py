"""``--preset NAME`` (swarm/core/config/presets.py): a named set of ``--set`` assignments,
applied before the user's ``--set``; listed by ``swarm scenarios`` and in ``--help``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cli import app
from swarm.core import config as cfg

runner = CliRunner()


def _validate(*args: str) -> dict[str, object]:
    result = runner.invoke(app, ["validate", "paper-straight", *args])
    assert result.exit_code == 0, result.output
    resolved: dict[str, object] = json.loads(result.stdout)
    return resolved


def test_delay_aware_applies_the_settings_of_docs_faults() -> None:
    plain = _validate()
    resolved = _validate("--preset", "delay-aware")
    for data, expected in ((plain, (0.0, "difference", 5)), (resolved, (1.0, "polynomial", 10))):
        controller, estimator = data["controller"], data["estimator"]
        assert isinstance(controller, dict) and isinstance(estimator, dict)
        dmpc = controller["dmpc"]
        got = (dmpc["gain_change_weight"], estimator["method"], dmpc["horizon"])
        assert got == expected


def test_a_user_set_wins_over_the_preset_whatever_the_order_on_the_line() -> None:
    resolved = _validate("--set", "controller.dmpc.horizon=7", "--preset", "delay-aware")
    controller, estimator = resolved["controller"], resolved["estimator"]
    assert isinstance(controller, dict) and isinstance(estimator, dict)
    assert controller["dmpc"]["horizon"] == 7
    assert estimator["method"] == "polynomial"  # the preset's other fields still apply


@pytest.mark.parametrize("command", ["sim", "run", "sweep", "validate"])
def test_an_unknown_preset_exits_2_naming_the_known_ones(command: str, tmp_path: Path) -> None:
    args = [command, "paper-straight", "--preset", "delay-awre", "--steps", "2"]
    if command == "sweep":
        args += ["--out", str(tmp_path / "sweep")]
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    text = " ".join(result.output.split())
    assert "unknown preset 'delay-awre'" in text
    assert "known: delay-aware" in text
    assert not list(tmp_path.iterdir())  # nothing was run or written


def test_presets_are_listed_by_scenarios_and_in_help() -> None:
    listed = runner.invoke(app, ["scenarios"])
    assert listed.exit_code == 0
    helped = runner.invoke(app, ["sim", "--help"])
    assert helped.exit_code == 0
    for name in cfg.PRESETS:
        assert name in listed.stdout
        assert name in helped.stdout
    assert 'estimator.method="polynomial"' in " ".join(listed.stdout.split())


def test_a_preset_changes_the_default_recording_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The recording's name says the run differs from the scenario file (the preset's fields
    count as changes): the same run with and without it records into two files."""
    monkeypatch.chdir(tmp_path)
    for extra in ([], ["--preset", "delay-aware"]):
        result = runner.invoke(app, ["sim", "paper-straight", "--steps", "3", *extra])
        assert result.exit_code == 0, result.output
    assert len(list((tmp_path / "runs").iterdir())) == 2


def test_preset_fields_in_order_later_wins() -> None:
    fields = cfg.preset_fields(["delay-aware"], source="test")
    assert fields == dict(cfg.PRESETS["delay-aware"].fields)
    with pytest.raises(cfg.ScenarioError, match="known: delay-aware"):
        cfg.preset_fields(["delay-aware", "x"], source="test")
