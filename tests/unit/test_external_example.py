"""examples/external_agent.py is an agent written outside the project (docs/protocol.md): it
imports zenoh and the standard library only, by its source and when it runs."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "external_agent.py"
PROJECT = ("swarm", "agents", "world", "cli", "examples", "numpy", "msgspec")


def _imported(tree: ast.AST) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, "a relative import"
            names.add((node.module or "").split(".")[0])
    return names


def test_its_source_imports_zenoh_and_the_standard_library_only() -> None:
    names = _imported(ast.parse(EXAMPLE.read_text()))
    assert "zenoh" in names
    assert names - {"zenoh"} <= set(sys.stdlib_module_names), names - {"zenoh"}


def test_loaded_alone_it_brings_in_nothing_of_the_project() -> None:
    probe = (
        "import importlib.util, json, sys\n"
        f"spec = importlib.util.spec_from_file_location('external_agent', {str(EXAMPLE)!r})\n"
        "module = sys.modules['external_agent'] = importlib.util.module_from_spec(spec)\n"
        "spec.loader.exec_module(module)\n"
        "print(json.dumps(sorted(sys.modules)))\n"
    )
    done = subprocess.run(
        [sys.executable, "-I", "-c", probe], capture_output=True, text=True, check=False,
        timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    loaded = json.loads(done.stdout)
    assert "zenoh" in loaded
    assert not [m for m in loaded if m.split(".")[0] in PROJECT]
