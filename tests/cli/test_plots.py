"""The figure set of a recording (swarm/present/plots.py) and ``swarm plot``."""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from typer.testing import CliRunner

from cli import app
from swarm.core import config as cfg
from swarm.core.messages import Message, Telemetry, encode
from swarm.core.metrics import formation_errors
from swarm.present import plots
from swarm.recording.writer import Recorder, read_recording
from swarm.run.sim import run_sim

STEPS = 40
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
MIN_PNG_BYTES = 20_000
FAULTS = {
    "faults.crash": [{"agent": 3, "at_s": 1.0, "restart_s": 2.0}],
    "faults.vision.loss_p": 0.3,
}
TIME_FIGURES = ("position_error", "state_error", "control_input", "cost", "solve_time")


def _record(
    out: Path,
    name: str,
    *,
    steps: int = STEPS,
    controller: str | None = None,
    agents: int | None = None,
    fields: dict[str, object] | None = None,
) -> Path:
    scenario = cfg.apply_overrides(
        cfg.load_scenario(name), source="test", steps=steps, controller=controller, agents=agents
    )
    if fields:
        scenario = cfg.set_fields(scenario, fields, source="test")
    run_sim(scenario, out=out)
    return out


def _rewrite(
    src: Path,
    dst: Path,
    keep: Callable[[str, Message], bool],
    status: str,
    chunk_size: int = 1 << 20,
) -> Path:
    """A copy of a recording with only the messages ``keep`` accepts."""
    rec = read_recording(src)
    assert rec.config_json is not None
    clock = itertools.count()
    with open(dst, "wb") as stream:
        recorder = Recorder(
            stream,
            run_id="sim",
            config_json=rec.config_json,
            metadata=rec.metadata["run"],
            log_time_ns=lambda: next(clock),
            chunk_size=chunk_size,
        )
        for key, _, message in rec.messages:
            if keep(key, message):
                recorder.on_message(key, encode(message))
        recorder.close(status=status)
    return dst


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("recordings")
    runs = {
        "straight": _record(d / "straight.mcap", "paper-straight"),
        "turn": _record(d / "turn.mcap", "paper-turn"),
        "eight": _record(d / "eight.mcap", "paper-8"),
        "faulted": _record(d / "faulted.mcap", "paper-8", fields=FAULTS),
        "uncontrolled": _record(d / "none.mcap", "paper-straight", controller="none"),
        "many": _record(d / "many.mcap", "paper-straight", steps=12, agents=64),
    }
    runs["cut"] = _rewrite(
        runs["straight"], d / "cut.mcap", lambda _k, m: m.step < 15, status="interrupted"
    )
    runs["no_telemetry"] = _rewrite(
        runs["straight"], d / "no-tel.mcap", lambda _k, m: not isinstance(m, Telemetry), "ok"
    )
    return runs


def _plot_strictly(path: Path, out_dir: Path) -> list[Path]:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # matplotlib must render without a single warning
        return plots.plot_recording(path, out_dir)


def _assert_pngs(files: list[Path], out_dir: Path, names: tuple[str, ...]) -> None:
    assert files == [out_dir / f"{n}.png" for n in names]
    for f in files:
        data = f.read_bytes()
        assert data.startswith(PNG_MAGIC), f
        assert len(data) > MIN_PNG_BYTES, f"{f}: {len(data)} bytes"


def _uav_lines(ax: Axes) -> int:
    return sum(1 for line in ax.get_lines() if (line.get_gid() or "").startswith("uav-"))


def _legend_texts(fig: Figure) -> list[str]:
    return [t.get_text() for legend in fig.legends for t in legend.get_texts()]


@pytest.mark.parametrize("run", ["straight", "turn", "eight", "faulted", "uncontrolled"])
def test_every_figure_is_written(recordings: dict[str, Path], tmp_path: Path, run: str) -> None:
    files = _plot_strictly(recordings[run], tmp_path / "plots")
    _assert_pngs(files, tmp_path / "plots", plots.FIGURE_NAMES)


def test_one_line_per_uav_on_every_axis(recordings: dict[str, Path]) -> None:
    series = plots.load_series(recordings["eight"])
    figs = plots.figures(series)
    assert list(figs) == list(plots.FIGURE_NAMES)
    for name in TIME_FIGURES:
        axes = figs[name].axes
        assert axes, name
        assert all(_uav_lines(ax) == 8 for ax in axes), name
        labels = [t for t in _legend_texts(figs[name]) if t.startswith("UAV")]
        assert labels == [
            "UAV 1 (leader: tracking)" if name == "position_error" else "UAV 1 (leader)",
            *(f"UAV {i}" for i in range(2, 9)),
        ], name
        assert "paper-8 | dmpc | seed 0 | 8 UAVs" in figs[name].get_suptitle()
    assert len(figs["position_error"].axes) == 4  # the norm and e1's x, y, z
    assert [_uav_lines(ax) for ax in figs["trajectory_3d"].axes] == [8, 8]
    # the control input figure draws the bounds +-a_max on each axis (paper-8's own a_max)
    a_max = cfg.load_scenario("paper-8").vehicle.a_max_mps2
    for ax, bound in zip(figs["control_input"].axes, a_max, strict=True):
        levels = {
            round(float(line.get_ydata()[0]), 6)
            for line in ax.get_lines()
            if not (line.get_gid() or "").startswith("uav-")
        }
        assert {bound, -bound} <= levels


def test_series_of_a_recording(recordings: dict[str, Path]) -> None:
    s = plots.load_series(recordings["eight"])
    assert (s.scenario, s.controller, s.seed, s.n_agents, s.ts_s) == ("paper-8", "dmpc", 0, 8, 0.1)
    assert s.t_s.shape == (STEPS + 1,)
    assert s.states.shape == (STEPS + 1, 8, 6)
    assert s.inputs_mps2.shape == (STEPS, 8, 3)
    np.testing.assert_allclose(s.input_t_s, np.arange(STEPS) * 0.1, atol=1e-9)
    assert s.error.shape == (STEPS, 8, 6) and np.isfinite(s.error).all()
    assert not s.truncated and s.status == "ok" and s.has_telemetry
    assert s.marks.empty
    scenario = cfg.from_json(read_recording(recordings["eight"]).config_json or b"", source="t")
    expected = formation_errors(
        s.positions_m, s.reference_m, np.asarray(scenario.formation.offsets_m, dtype=np.float64)
    )
    np.testing.assert_array_equal(s.formation_error_m, expected)
    assert np.abs(s.inputs_mps2).max() <= max(scenario.vehicle.a_max_mps2)


def test_faults_are_extracted_and_marked(recordings: dict[str, Path]) -> None:
    s = plots.load_series(recordings["faulted"])
    kinds = [(e.kind, e.agent, e.t_s) for e in s.marks.events]
    assert kinds == [("fault_kill", 3, 1.0), ("fault_restart", 3, 2.0)]
    assert s.marks.spans() == [(1.0, 2.0, "down", 3)]
    assert s.marks.impairment_t_s.size > 0
    assert dict(s.marks.impairment_actions).get("lost", 0) > 0
    # agent 3 published no telemetry while it was down (steps 10..19)
    assert np.isnan(s.solve_ms[10:20, 2]).all()
    assert np.isfinite(s.solve_ms[:10, 2]).all() and np.isfinite(s.solve_ms[20:, 2]).all()

    figs = plots.figures(s)
    for name in TIME_FIGURES:
        texts = _legend_texts(figs[name])
        assert "fault_kill (UAV 3)" in texts and "fault_restart (UAV 3)" in texts, name
        assert any(t.startswith("UAV 3 down 1.0-2.0 s") for t in texts), name
        assert any(t.startswith("impairments") for t in texts), name
        for ax in figs[name].axes:
            vertical = {
                float(line.get_xdata()[0])
                for line in ax.get_lines()
                if len(set(line.get_xdata())) == 1 and line.get_gid() is None
            }
            assert {1.0, 2.0} <= vertical, name
    assert any(t.startswith("fault_kill: where") for t in _legend_texts(figs["trajectory_3d"]))


def test_many_uavs_get_a_colour_bar_not_a_legend(
    recordings: dict[str, Path], tmp_path: Path
) -> None:
    files = _plot_strictly(recordings["many"], tmp_path)
    _assert_pngs(files, tmp_path, plots.FIGURE_NAMES)
    figs = plots.figures(plots.load_series(recordings["many"]))
    for name in TIME_FIGURES:
        fig = figs[name]
        assert not [t for t in _legend_texts(fig) if t.startswith("UAV ")], name
        colour_bars = [ax for ax in fig.axes if "UAV id" in ax.get_ylabel()]
        assert len(colour_bars) == 1, name
        data_axes = [ax for ax in fig.axes if ax not in colour_bars]
        assert all(_uav_lines(ax) == 64 for ax in data_axes), name
        widths = {
            line.get_linewidth()
            for line in data_axes[0].get_lines()
            if (line.get_gid() or "").startswith("uav-")
        }
        assert max(widths) < 1.0


def test_a_run_cut_short(recordings: dict[str, Path], tmp_path: Path) -> None:
    s = plots.load_series(recordings["cut"])
    assert s.truncated and s.status == "interrupted"
    assert s.t_s.size == 15 and s.telemetry_t_s.size == 15
    assert "cut short: 14 of 40 steps" in s.title("x")
    files = _plot_strictly(recordings["cut"], tmp_path)
    _assert_pngs(files, tmp_path, plots.FIGURE_NAMES)


def test_a_recording_without_telemetry(recordings: dict[str, Path], tmp_path: Path) -> None:
    s = plots.load_series(recordings["no_telemetry"])
    assert not s.has_telemetry and s.t_s.size == STEPS + 1
    files = _plot_strictly(recordings["no_telemetry"], tmp_path)
    _assert_pngs(files, tmp_path, ("position_error", "control_input", "trajectory_3d"))
    assert len(plots.figures(s)["position_error"].axes) == 1


def test_figure_functions_take_empty_arrays() -> None:
    empty = np.zeros(0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        figs = [
            plots.plot_position_error(empty, np.zeros((0, 4))),
            plots.plot_state_error(empty, np.zeros((0, 4, 3))),
            plots.plot_control_input(empty, np.zeros((0, 4, 3)), np.full(3, 5.0), ts_s=0.1),
            plots.plot_cost(empty, np.zeros((0, 4))),
            plots.plot_solve_time(empty, np.zeros((0, 4)), 0.1),
            plots.plot_trajectory_3d(np.zeros((0, 4, 3)), np.zeros((0, 3))),
        ]
        for fig in figs:
            fig.canvas.draw()


runner = CliRunner()


def test_cli_plot_prints_the_files_written(recordings: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "figs"
    result = runner.invoke(app, ["plot", str(recordings["faulted"]), "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert result.stdout.splitlines() == [str(out / f"{n}.png") for n in plots.FIGURE_NAMES]


def test_cli_plot_defaults_next_to_the_recording(
    recordings: dict[str, Path], tmp_path: Path
) -> None:
    src = tmp_path / "run.mcap"
    src.write_bytes(recordings["cut"].read_bytes())
    result = runner.invoke(app, ["plot", str(src)])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "run-plots" / "position_error.png").is_file()


def test_cli_plot_rejects_what_is_not_a_recording(tmp_path: Path) -> None:
    missing = runner.invoke(app, ["plot", str(tmp_path / "nope.mcap")])
    assert missing.exit_code == 2 and "no such file" in missing.output
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    bad = runner.invoke(app, ["plot", str(junk), "-o", str(tmp_path / "out")])
    assert bad.exit_code == 2 and "not a readable swarm recording" in bad.output


def test_a_recording_whose_file_was_cut_is_plotted_from_what_is_intact(
    recordings: dict[str, Path], tmp_path: Path
) -> None:
    """A recorder killed mid-run leaves a file without footer: plotted as far as it goes."""
    chunked = _rewrite(
        recordings["eight"], tmp_path / "chunked.mcap", lambda _k, _m: True, "ok", 16 * 1024
    )
    cut = tmp_path / "cut.mcap"
    data = chunked.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    series = plots.load_series(cut)
    assert series.truncated
    assert 0 < series.t_s.size < 41
    files = _plot_strictly(cut, tmp_path / "out")
    _assert_pngs(files, tmp_path / "out", plots.FIGURE_NAMES)
