"""The launcher compiles numba's kernels once before a run (swarm/run/kernels.py): every module
with a cached kernel must be in its list, or a fresh clone's first run compiles that kernel in
every agent process at once (issue 13, "a first run that works")."""

from __future__ import annotations

import re
from pathlib import Path

from swarm.run import kernels

ROOT = Path(__file__).resolve().parents[2]
CACHED = re.compile(r"@numba\.njit\([^)]*cache=True")


def test_every_module_with_a_cached_kernel_is_compiled_before_a_run() -> None:
    with_kernels = {
        ".".join(path.relative_to(ROOT).with_suffix("").parts)
        for top in ("agents", "world", "swarm")
        for path in (ROOT / top).rglob("*.py")
        if CACHED.search(path.read_text(encoding="utf-8"))
    }
    listed = {module.__name__ for module in kernels.KERNEL_MODULES}
    assert with_kernels and with_kernels <= listed, sorted(with_kernels - listed)
