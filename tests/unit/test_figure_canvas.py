"""The one maker of matplotlib figures (swarm/present/figure_canvas.py) and the modules of the
figure set (docs/architecture.md, section "Layers")."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PRESENT = ROOT / "swarm" / "present"
CANVAS_MODULES = ("matplotlib.figure", "matplotlib.backends", "matplotlib.pyplot")
MAX_LINES = 800


def _imported(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


def test_only_figure_canvas_imports_matplotlibs_figure_or_canvas() -> None:
    offenders = {
        str(p.relative_to(ROOT)): sorted(n for n in _imported(p) if n.startswith(CANVAS_MODULES))
        for p in sorted((ROOT / "swarm").rglob("*.py"))
        if p != PRESENT / "figure_canvas.py"
    }
    assert {k: v for k, v in offenders.items() if v} == {}


def test_no_private_name_is_imported_across_present_modules() -> None:
    crossings = [
        f"{p.name}: {node.module}.{a.name}"
        for p in sorted(PRESENT.glob("*.py"))
        for node in ast.walk(ast.parse(p.read_text()))
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("swarm.")
        for a in node.names
        if a.name.startswith("_")
    ]
    assert crossings == []


@pytest.mark.parametrize("path", sorted(PRESENT.glob("*.py")), ids=lambda p: p.name)
def test_every_present_module_is_under_the_line_limit(path: Path) -> None:
    assert len(path.read_text().splitlines()) < MAX_LINES


def test_a_new_figure_has_the_agg_canvas_and_the_asked_size() -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from swarm.present.figure_canvas import new_figure

    fig = new_figure(9.0, 7.0)
    assert isinstance(fig.canvas, FigureCanvasAgg)
    assert tuple(fig.get_size_inches()) == (9.0, 7.0)
    assert fig.get_layout_engine() is not None
