"""The import contract of docs/architecture.md ("Layers") is enforced, and it can fail.

`lint-imports` runs in the test command over the real tree; here it is run once more over a
copy of the tree with one import that breaks a layer, and must refuse it, naming the contract.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")
PACKAGES = ("swarm", "world", "agents")


def _copy_tree(dest: Path) -> None:
    for package in PACKAGES:
        shutil.copytree(
            ROOT / package, dest / package, ignore=shutil.ignore_patterns("__pycache__")
        )
    shutil.copy(ROOT / "pyproject.toml", dest / "pyproject.toml")


def _lint(tree: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(LINT_IMPORTS), "--no-cache"],
        cwd=tree,
        env={"PYTHONPATH": str(tree), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


@pytest.fixture(scope="module")
def lint_available() -> None:
    if not LINT_IMPORTS.exists():
        pytest.fail(
            f"lint-imports not installed beside {sys.executable} (pip install -e '.[test]')"
        )


def test_the_tree_keeps_the_contract(tmp_path: Path, lint_available: None) -> None:
    _copy_tree(tmp_path)
    done = _lint(tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "0 broken" in done.stdout


@pytest.mark.parametrize(
    ("module", "line", "contract"),
    [
        ("swarm/core/frames.py", "import swarm.run.sim", "Layers"),
        ("world/reference.py", "import agents.estimation", "Layers"),
        ("agents/aco.py", "import zenoh", "zenoh is imported by the transport alone"),
        ("swarm/results/analysis.py", "import matplotlib", "matplotlib is imported by the"),
    ],
)
def test_an_import_against_the_contract_is_refused(
    tmp_path: Path, lint_available: None, module: str, line: str, contract: str
) -> None:
    _copy_tree(tmp_path)
    target = tmp_path / module
    target.write_text(target.read_text() + f"\n{line}  # noqa\n")
    done = _lint(tmp_path)
    assert done.returncode != 0
    assert f"{contract}" in done.stdout and "BROKEN" in done.stdout, done.stdout


def test_every_module_of_swarm_is_in_a_layer() -> None:
    layered = {
        "core",
        "faults",
        "security",
        "transport",
        "recording",
        "results",
        "run",
        "present",
        "cli",
    }
    found = {p.name for p in (ROOT / "swarm").iterdir() if p.suffix == ".py" or p.is_dir()}
    found -= {"__init__.py", "__pycache__", "scenarios", "py.typed"}
    assert found == layered


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` (module -> modules it imports), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 1:
                return [*stack[stack.index(n) :], n]
            if n not in state and (found := visit(n)):
                return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m)):
            return found
    return None


def test_no_module_imports_itself_through_others() -> None:
    import grimp

    g = grimp.build_graph(*PACKAGES, cache_dir=None)
    packages = {m for m in g.modules if (ROOT / m.replace(".", "/")).is_dir()}
    graph = {
        m: {n for n in g.find_modules_directly_imported_by(m) if n not in packages}
        for m in g.modules
        if m not in packages
    }
    assert _cycle(graph) is None, " -> ".join(_cycle(graph) or [])


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
