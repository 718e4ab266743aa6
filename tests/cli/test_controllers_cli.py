"""`swarm controllers`, and a plugin controller in `swarm sweep` (as a grid value and with a
grid over its parameters) and `swarm compare` (docs/controllers.md "Loading")."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cli import app

ROOT = Path(__file__).resolve().parents[2]
PLUGIN = f"{ROOT}/examples/formation_pd.py:PLUGIN"
runner = CliRunner()


def test_controllers_lists_the_builtins_with_their_tables() -> None:
    result = runner.invoke(app, ["controllers", "--json"])
    assert result.exit_code == 0, result.output
    rows = json.loads(result.stdout)
    assert [r["name"] for r in rows[:4]] == ["dmpc", "backstepping", "qp", "none"]
    assert all(r["origin"] == "built-in" for r in rows[:4])
    estimators = [r["name"] for r in rows if r["role"] == "estimator"]
    assert estimators == ["difference", "kalman", "polynomial"]
    assert [p["name"] for p in rows[0]["parameters"]] == [
        "controller.dmpc",
        "controller.backstepping",
    ]
    shown = runner.invoke(app, ["controllers"])
    assert "[controller.dmpc]" not in shown.stdout and "controller.dmpc" in shown.stdout


def _sweep(tmp_path: Path, *args: str) -> list[dict[str, object]]:
    out = tmp_path / "sweep"
    result = runner.invoke(app, ["sweep", "paper-straight", *args, "--steps", "10", "--out",
                                 str(out)])  # fmt: skip
    assert result.exit_code == 0, result.output
    rows: list[dict[str, object]] = json.loads((out / "summary.json").read_text())
    return rows


def test_a_plugin_is_a_grid_value_and_its_parameters_a_grid(tmp_path: Path) -> None:
    rows = _sweep(tmp_path / "a", "--grid", f"controller=dmpc,{PLUGIN}")
    assert sorted(str(r["controller"]) for r in rows) == sorted(["dmpc", PLUGIN])
    assert all(r["status"] == "ok" for r in rows), rows
    rows = _sweep(tmp_path / "b", "-c", PLUGIN, "--grid", "controller.params.kp_per_s2=0.5,1")
    assert len(rows) == 2 and all(r["status"] == "ok" for r in rows), rows
    rms = {r["formation_rms_m"] for r in rows}
    assert len(rms) == 2  # the parameter reached the controller


def test_compare_takes_plugin_recordings(tmp_path: Path) -> None:
    paths = []
    for kind in ("dmpc", PLUGIN):
        out = tmp_path / f"{len(paths)}.mcap"
        result = runner.invoke(app, ["sim", "-c", kind, "--steps", "10", "--out", str(out)])
        assert result.exit_code == 0, result.output
        paths.append(str(out))
    result = runner.invoke(app, ["compare", *paths, "--json"])
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize("command", ["sim", "validate", "sweep"])
def test_an_unknown_controller_is_exit_2_everywhere(command: str, tmp_path: Path) -> None:
    args = [command, "paper-straight", "-c", "pdd"]
    if command == "sweep":
        args += ["--grid", "dropout=0,0.1", "--out", str(tmp_path / "s")]
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    assert "controller.kind: no controller 'pdd'" in result.output
