"""Fixtures and helpers shared by every kind of test (unit/, property/, integration/, cli/).

Tests under integration/ start real processes and zenoh sessions on loopback; they are marked
``integration`` here by folder, so ``pytest -m "not integration"`` runs the rest.
"""

from __future__ import annotations

import hashlib
import json
import struct
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from agents.controllers import DmpcController
from agents.interface import ControlResult
from agents.prediction import TrackingProblem
from swarm.core import config as cfg
from swarm.core.messages import Truth
from swarm.recording.writer import read_recording
from swarm.run.sim import run_sim

PAPER_8_V1 = str(Path(__file__).parent / "golden" / "paper-8-v1.toml")
"""paper-8 as it was before issue 14 (3 m/s, a_max = da_max = 5 m/s^2), frozen: the scenario
of the golden hashes and of the paper-8 figures of docs/faults.md (docs/decisions.md,
"paper-8 at 6 m/s")."""


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if "integration" in Path(str(item.path)).parts:
            item.add_marker(pytest.mark.integration)


@pytest.fixture(autouse=True)
def _run_directories_under_pytest(
    request: pytest.FixtureRequest,
    monkeypatch: pytest.MonkeyPatch,
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    """A run's temporary directory (swarm/run/launcher.py: kept when the run fails, degrades or
    does not start) goes under pytest's own temporary root, which pytest prunes, instead of
    /tmp: also for a `swarm run` the test starts as a process (TMPDIR)."""
    if "unit" in Path(str(request.node.path)).parts:
        return
    base = tmp_path_factory.mktemp("run-dirs")
    monkeypatch.setattr(tempfile, "tempdir", str(base))
    monkeypatch.setenv("TMPDIR", str(base))


@pytest.fixture(scope="session")
def golden_sim(
    tmp_path_factory: pytest.TempPathFactory,
) -> Callable[[tuple[str, ...]], tuple[int, str, Path]]:
    """`swarm sim` (the typer app in process) of a golden flight (tests/helpers/golden.py,
    GOLDEN), flown once per session at its first request: ``golden_sim(args)`` is its exit
    code, its output and its recording. Read by tests/integration/test_golden.py (the truth
    hashes) and tests/integration/test_foxglove_recordings.py (what Foxglove reads, on the
    faulted paper-8 one)."""
    from helpers.golden import STEPS, ids
    from typer.testing import CliRunner

    from cli import app

    flown: dict[tuple[str, ...], tuple[int, str, Path]] = {}

    def sim(args: tuple[str, ...]) -> tuple[int, str, Path]:
        if args not in flown:
            out = tmp_path_factory.mktemp("golden-sim") / f"{ids(args).replace(' ', '_')}.mcap"
            argv = ["sim", *args, "--steps", str(STEPS), "--out", str(out)]
            result = CliRunner().invoke(app, argv)
            flown[args] = (result.exit_code, result.output, out)
        return flown[args]

    return sim


@pytest.fixture(scope="session")
def golden_run(
    tmp_path_factory: pytest.TempPathFactory,
) -> Callable[[tuple[str, ...]], tuple[subprocess.CompletedProcess[str], Path]]:
    """The real `swarm run` of a golden flight (tests/helpers/golden.py, RUNS), flown once per
    session at its first request: ``golden_run(args)`` is the finished process and its
    recording. Read by tests/integration/test_golden.py (the truth hashes) and
    tests/integration/test_foxglove_recordings.py (what Foxglove reads, on the faulted one)."""
    from helpers.golden import fly_run, ids

    flown: dict[tuple[str, ...], tuple[subprocess.CompletedProcess[str], Path]] = {}

    def run(args: tuple[str, ...]) -> tuple[subprocess.CompletedProcess[str], Path]:
        if args not in flown:
            out = tmp_path_factory.mktemp("golden-run") / f"{ids(args).replace(' ', '_')}.mcap"
            flown[args] = (fly_run(args, out), out)
        return flown[args]

    return run


@pytest.fixture(scope="session")
def unstarted_run(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[subprocess.CompletedProcess[str], Path]:
    """A real `swarm run paper-straight --steps 20 --external-agent 2 --startup-timeout 2` (a
    process; COLUMNS=400, so no line of its output is wrapped) that cannot start: agent 2 is an
    external agent nobody starts. The finished process and its recording. Read by
    tests/integration/test_runtime.py (what a run that does not start says and keeps) and
    tests/integration/test_external_agent.py (the missing external agent is named)."""
    import os
    import sys

    out = tmp_path_factory.mktemp("unstarted") / "nostart.mcap"
    argv = [sys.executable, "-m", "cli", "run", "paper-straight", "--steps", "20"]
    argv += ["--external-agent", "2", "--startup-timeout", "2", "--out", str(out)]
    # The logs a failed start keeps go under pytest's root: a session fixture runs before
    # _run_directories_under_pytest sets TMPDIR for a test (each CI run left one in /tmp).
    logs = tmp_path_factory.mktemp("unstarted-run-dirs")
    done = subprocess.run(
        argv,
        capture_output=True,
        timeout=120,
        text=True,
        check=False,
        env={**os.environ, "COLUMNS": "400", "TMPDIR": str(logs)},
    )
    return done, out


def scenario(
    name: str, *, steps: int, controller: str = "dmpc", agents: int | None = None
) -> cfg.Scenario:
    """A built-in scenario with the CLI's overrides applied (validated)."""
    return cfg.apply_overrides(
        cfg.load_scenario(name), source=name, steps=steps, controller=controller, agents=agents
    )


def truth_messages(path: Path) -> list[Truth]:
    """The recording's truth messages from the world, in step order (a truth from another
    publisher is an impostor the analysis sets aside, docs/admission.md)."""
    truth = [
        m
        for _k, _t, m in read_recording(path).messages
        if isinstance(m, Truth) and m.publisher == "world"
    ]
    return sorted(truth, key=lambda m: m.step)


def truth_states(path: Path) -> list[list[tuple[float, ...]]]:
    """Every step's UAV states [x, y, z, v, chi, gamma] from the recording, in step order."""
    return [list(m.states) for m in truth_messages(path)]


def dmpc_solves(scenario: cfg.Scenario, out: Path) -> list[tuple[TrackingProblem, ControlResult]]:
    """Run ``scenario`` in process (``swarm sim``, recording to ``out``) and return every
    (problem, result) the DMPC controllers solved, in call order (docs/model.md section 7)."""
    solves: list[tuple[TrackingProblem, ControlResult]] = []
    original = DmpcController.solve

    def spy(self: DmpcController, problem: TrackingProblem) -> ControlResult:
        result = original(self, problem)
        solves.append((problem, result))
        return result

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(DmpcController, "solve", spy)
        run_sim(scenario, out=out)
    return solves


def sim_json(*args: str) -> dict[str, Any]:
    """``swarm sim ARGS --json`` through the typer app in process; the summary it prints."""
    from typer.testing import CliRunner

    from cli import app

    result = CliRunner().invoke(app, ["sim", *args, "--json"])
    assert result.exit_code == 0, result.output
    summary: dict[str, Any] = strict_json_loads(result.stdout)
    return summary


def _not_json(constant: str) -> None:
    raise AssertionError(f"{constant} is not JSON (strict JSON has no Infinity or NaN)")


def strict_json_loads(text: str) -> Any:
    """``json.loads`` that rejects what strict JSON does not have (Infinity, NaN)."""
    return json.loads(text, parse_constant=_not_json)


def report_json(path: Path) -> dict[str, Any]:
    """The analysis report of ``path`` as ``swarm analyze --json`` prints it (strict JSON)."""
    from swarm.results.analysis import analyze_recording
    from swarm.results.strict_json import dumps

    report: dict[str, Any] = strict_json_loads(dumps(analyze_recording(path).report))
    return report


def count_sequences(messages: list[tuple[str, int, Any]]) -> tuple[int, int, int]:
    """(published, lost, duplicated) from the per-publisher sequence numbers of a recording,
    counted directly from a list (the oracle of the accumulator's streaming count,
    swarm/results/accumulate.py)."""
    seqs: dict[str, list[int]] = {}
    for _key, _t, message in messages:
        if message.publisher == "recorder":
            continue
        seqs.setdefault(message.publisher, []).append(message.seq)
    published = lost = duplicated = 0
    for values in seqs.values():
        unique = set(values)
        expected = max(unique) + 1
        published += expected
        lost += expected - len(unique)
        duplicated += len(values) - len(unique)
    return published, lost, duplicated


def truth_hash(path: Path) -> tuple[int, str]:
    """(truth messages, SHA-256 of every step's states and applied inputs as little-endian
    doubles): equal hashes mean bit-for-bit equal trajectories."""
    h = hashlib.sha256()
    truth = truth_messages(path)
    for m in truth:
        h.update(struct.pack("<q", m.step))
        for s in m.states:
            h.update(struct.pack("<6d", *s))
        for u in m.inputs_mps2:
            h.update(struct.pack("<3d", *u))
    return len(truth), h.hexdigest()
