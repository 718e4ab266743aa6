"""Where a run's recording goes: default names that say what differs, never an overwrite.

A default name is ``<scenario>-<controller>-seed<S>[-<changes>][-run].mcap`` in ``runs/``,
where ``<changes>`` lists every field that differs from the scenario as loaded (the CLI's
overrides and fault options: ``vision.loss_p=0.3``), so a faulted run does not take the name of
the fault-free one. Beyond :data:`MAX_CHANGES_CHARS` the list becomes ``changes-<hash>`` (the
resolved configuration is in the recording anyway). A default name that exists gets the next
free number (``-2``, ``-3``, ...); an ``--out`` the user gave that exists is refused unless
``--force`` (docs/decisions.md, "Output names").
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, Final, Literal

from swarm.core import config as cfg
from swarm.core.config.validate import to_builtins
from swarm.run.sweep import flatten

RUNS_DIR: Final = Path("runs")
MAX_CHANGES_CHARS: Final = 60
"""Longest list of changes written out in a file name; a longer one is hashed."""
_NAMED_ALREADY: Final = frozenset({"name", "description", "seed", "controller.kind"})
"""Fields every default name carries anyway (or that say nothing about the run: description)."""
_GENERATED: Final = ("formation.", "initial.")
"""The tables ``--agents N`` generates anew."""
_PREFIXES: Final = ("faults.", "controller.", "time.")


class OutputExistsError(Exception):
    """The output the user named exists and ``--force`` was not given."""


def changed_fields(base: cfg.Scenario, resolved: cfg.Scenario) -> list[tuple[str, Any]]:
    """(dotted path, new value) of every field of ``resolved`` that differs from ``base``,
    sorted by path; the scenario name, seed and controller kind are left out (every default
    name carries them). A list (offsets, a wind's components) counts as one field. A different
    number of UAVs is one change, ``agents``, standing for the generated formation and initial
    state (``--agents N``)."""
    before, after = flatten(to_builtins(base)), flatten(to_builtins(resolved))
    changes = [
        (path, value)
        for path, value in after.items()
        if path not in _NAMED_ALREADY and before.get(path, object()) != value
    ]
    if resolved.n_agents != base.n_agents:
        changes = [(p, v) for p, v in changes if not p.startswith(_GENERATED)]
        changes.append(("agents", resolved.n_agents))
    return sorted(changes)


def _short(path: str) -> str:
    for prefix in _PREFIXES:
        if path.startswith(prefix):
            return path[len(prefix) :]
    return path


def _text(value: Any) -> str:
    text = value if isinstance(value, str) else json.dumps(value, separators=(",", ":"))
    return "".join(c if c.isalnum() or c in "._=+-" else "_" for c in text)


def default_recording(
    base: cfg.Scenario,
    resolved: cfg.Scenario,
    *,
    mode: Literal["sim", "run"],
    directory: Path = RUNS_DIR,
) -> Path:
    """The default recording path of ``resolved`` (loaded as ``base``), for ``swarm sim`` or
    ``swarm run`` (``-run`` suffix)."""
    label = cfg.parse_controller_ref(resolved.controller.kind).label  # no path in a name
    stem = f"{resolved.name}-{label}-seed{resolved.seed}"
    changes = changed_fields(base, resolved)
    if changes:
        listed = "-".join(f"{_short(p)}={_text(v)}" for p, v in changes)
        if len(listed) > MAX_CHANGES_CHARS:
            digest = hashlib.sha256(listed.encode()).hexdigest()[:10]
            listed = f"changes-{digest}"
        stem = f"{stem}-{listed}"
    return directory / f"{stem}{'-run' if mode == 'run' else ''}.mcap"


def claim_output(path: Path, *, explicit: bool, force: bool) -> Path:
    """The path to write: ``path`` if it is free or ``force``; for a default name that exists,
    the next free ``<stem>-<n><suffix>``; for an explicit one, :class:`OutputExistsError`."""
    if force or not path.exists():
        return path
    if explicit:
        raise OutputExistsError(
            f"{path} exists: give --force to overwrite it, or --out another file"
        )
    n = 2
    while (candidate := path.with_name(f"{path.stem}-{n}{path.suffix}")).exists():
        n += 1
    return candidate
