"""`swarm controller new NAME` (agents/scaffold.py, docs/controllers.md "A new controller in one
command"): the package it writes installs with `pip install -e` into a fresh virtual
environment, appears in `swarm controllers`, flies in `swarm sim`, and its own test passes;
a bad name or a directory in use is refused (exit 2) and nothing is written."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
from collections.abc import Iterator
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cli import app

ROOT = Path(__file__).resolve().parents[2]
NAME = "scaffold-pd"
runner = CliRunner()


def _run(argv: list[str], **kwargs: object) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # only what is installed
    return subprocess.run(argv, capture_output=True, text=True, check=False, timeout=600,
                          env=env, **kwargs)  # type: ignore[call-overload]  # fmt: skip


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, Path]]:
    """(the venv's python, the package directory): one fresh venv for the module, the project
    visible in it as in an environment where it is installed, the package installed by pip."""
    base = tmp_path_factory.mktemp("scaffold")
    package = base / NAME
    made = _run([sys.executable, "-m", "cli", "controller", "new", NAME, "--dir", str(package)],
                cwd=ROOT)  # fmt: skip
    assert made.returncode == 0, made.stderr
    assert f"pip install -e {package}" in " ".join(made.stderr.split())
    venv = base / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    site = _run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"])
    # The project and its dependencies, as this interpreter sees them (the project first).
    lines = [str(ROOT), *{sysconfig.get_paths()[k] for k in ("purelib", "platlib")}]
    (Path(site.stdout.strip()) / "_project_under_test.pth").write_text("\n".join(lines) + "\n")
    pip = _run([sys.executable, "-m", "pip", "--python", str(python), "install", "-e",
                str(package)])  # fmt: skip
    assert pip.returncode == 0, pip.stdout[-2000:] + pip.stderr[-2000:]
    yield python, package


@pytest.mark.integration
def test_the_installed_scaffold_is_listed_and_flies(installed: tuple[Path, Path]) -> None:
    python, package = installed
    listed = _run([str(python), "-m", "cli", "controllers", "--json"])
    assert listed.returncode == 0, listed.stderr
    rows = {r["name"]: r for r in json.loads(listed.stdout)}
    assert rows[NAME]["origin"] == f"entry point scaffold_pd:PLUGIN ({NAME})"
    assert [p["name"] for p in rows[NAME]["parameters"]] == ["gain_per_s2", "damping_per_s"]
    flown = _run([str(python), "-m", "cli", "sim", "paper-straight", "--controller", NAME,
                  "--steps", "50", "--out", str(package / "flight.mcap")])  # fmt: skip
    assert flown.returncode == 0, flown.stderr
    own = _run([str(python), "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests"],
               cwd=package)  # fmt: skip
    assert own.returncode == 0, own.stdout[-3000:]
    assert "2 passed" in own.stdout


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("My PD", "controller name 'My PD': use 1-40 lower-case letters"),
        ("2pd", "controller name '2pd': use 1-40 lower-case letters"),
        ("class", "'class' is a Python keyword"),
        ("dmpc", "controller name 'dmpc' is a built-in controller"),
        ("numpy", "a module 'numpy' is already importable here"),
    ],
)
def test_a_bad_name_is_refused_and_nothing_written(tmp_path: Path, name: str, message: str) -> None:
    result = runner.invoke(app, ["controller", "new", name, "--dir", str(tmp_path / "pkg")])
    assert result.exit_code == 2, result.output
    assert message in " ".join(result.stderr.split())
    assert not (tmp_path / "pkg").exists()


def test_a_directory_in_use_is_refused_and_left_alone(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    result = runner.invoke(app, ["controller", "new", "my-pd", "--dir", str(tmp_path)])
    assert result.exit_code == 2, result.output
    assert "exists and is not an empty directory: nothing written" in result.stderr
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]
    empty = tmp_path / "empty"
    empty.mkdir()
    made = runner.invoke(app, ["controller", "new", "my-pd", "--dir", str(empty)])
    assert made.exit_code == 0, made.output
    assert (empty / "src" / "my_pd" / "__init__.py").exists()
    assert '[project.entry-points."uav_swarm_sil.controllers"]\nmy-pd = "my_pd:PLUGIN"' in (
        (empty / "pyproject.toml").read_text()
    )
