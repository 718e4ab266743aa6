"""A new controller plugin package, ready to install: ``swarm controller new NAME``.

It writes a minimal, working plugin of the public API (agents/api.py, docs/controllers.md
"A new controller in one command"): a pyproject registering the plugin under the entry-point
group ``uav_swarm_sil.controllers``, the controller with its typed parameters, a test that
flies it on paper-straight in ``swarm sim``, and a README. ``pip install -e DIR`` then makes it
appear in ``swarm controllers`` and fly as ``--controller NAME``.
"""

from __future__ import annotations

import importlib.util
import keyword
import re
from pathlib import Path
from typing import Final

from agents.builtin_controllers import BUILTINS
from agents.loading import ENTRY_POINT_GROUP

PROJECT_DISTRIBUTION: Final = "uav-swarm-sil"
"""The distribution the plugin depends on (pyproject.toml ``[project] name``)."""
_NAME = re.compile(r"[a-z][a-z0-9_-]{0,39}")


class ScaffoldError(ValueError):
    """A name or directory the scaffold refuses (the CLI exits 2 with this message)."""


def package_name(name: str) -> str:
    """The import name of controller ``name``: ``my-pd`` -> ``my_pd``."""
    return name.replace("-", "_")


def check_name(name: str) -> str:
    """``name`` if it can name a controller and its package, else :class:`ScaffoldError`."""
    if not _NAME.fullmatch(name) or name.endswith(("-", "_")):
        raise ScaffoldError(
            f"controller name {name!r}: use 1-40 lower-case letters, digits, '-' or '_', "
            "starting with a letter"
        )
    package = package_name(name)
    if keyword.iskeyword(package):
        raise ScaffoldError(f"controller name {name!r}: {package!r} is a Python keyword")
    if name in BUILTINS:
        raise ScaffoldError(f"controller name {name!r} is a built-in controller")
    if importlib.util.find_spec(package) is not None:
        raise ScaffoldError(
            f"controller name {name!r}: a module {package!r} is already importable here"
        )
    return name


def _pyproject(name: str) -> str:
    package = package_name(name)
    return f"""[build-system]
requires = ["setuptools>=64"]
build-backend = "setuptools.build_meta"

[project]
name = "{name}"
version = "0.1.0"
description = "The {name} formation controller, a plugin of {PROJECT_DISTRIBUTION}"
readme = "README.md"
requires-python = ">=3.11"
dependencies = ["{PROJECT_DISTRIBUTION}"]

[project.optional-dependencies]
test = ["pytest>=8.0"]

# `swarm controllers` lists it and `--controller {name}` flies it once this is installed.
[project.entry-points."{ENTRY_POINT_GROUP}"]
{name} = "{package}:PLUGIN"

[tool.setuptools.packages.find]
where = ["src"]
"""


def _module(name: str) -> str:
    return f'''"""The {name} formation controller (docs/controllers.md of {PROJECT_DISTRIBUTION}).

A proportional-derivative law towards the mean of the references (each neighbour's position
plus this UAV's offset from it; the navigator for the leader), as an inertial acceleration
turned into the velocity-frame input u = [a_x, a_y, a_z] m/s^2 and clipped to |a| <= a_max.
Edit ``step``; its parameters are ``{_class(name)}Params`` (``--set
controller.params.gain_per_s2=VALUE`` sets one).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.api import ControllerPlugin, Decision, Observation, Setup


@dataclass(frozen=True)
class {_class(name)}Params:
    gain_per_s2: float = 1.0
    """Position gain, 1/s^2."""
    damping_per_s: float = 2.0
    """Velocity gain, 1/s."""


def _along(state: np.ndarray) -> np.ndarray:
    """The unit vector along [v, chi, gamma] (the velocity frame's first axis)."""
    _, chi, gamma = state
    return np.array([np.cos(chi) * np.cos(gamma), np.sin(chi) * np.cos(gamma), np.sin(gamma)])


class {_class(name)}:
    def __init__(self, params: {_class(name)}Params, setup: Setup) -> None:
        self._params = params
        self._a_max = setup.limits.a_max_mps2

    def reset(self) -> None:
        """Nothing is kept between periods."""

    def step(self, observation: Observation) -> Decision:
        own = observation.own
        if observation.reference is not None:  # the leader follows the navigator
            target_m = observation.reference.pos_m
            velocity_mps = observation.reference.state[0] * _along(observation.reference.state)
        else:  # a follower: the mean of its neighbours' references
            target_m = np.mean([n.pos_m + n.offset_m for n in observation.neighbours], axis=0)
            velocity_mps = np.mean([n.ground_velocity_mps for n in observation.neighbours], axis=0)
        error_m = target_m - own.pos_m
        a = self._params.gain_per_s2 * error_m + self._params.damping_per_s * (
            velocity_mps - own.ground_velocity_mps
        )
        _, chi, _ = own.state
        along = _along(own.state)
        left = np.array([-np.sin(chi), np.cos(chi), 0.0])
        u = np.clip([a @ along, a @ left, a @ np.cross(along, left)], -self._a_max, self._a_max)
        return Decision(u_mps2=u, telemetry={{"position_error_m": float(np.linalg.norm(error_m))}})


PLUGIN = ControllerPlugin(
    name="{name}",
    params={_class(name)}Params,
    build={_class(name)},
    description="PD towards the mean reference (a new plugin: edit it)",
)
'''


def _class(name: str) -> str:
    """``my-pd`` -> ``MyPd``: the controller's class name."""
    return "".join(part.capitalize() for part in re.split(r"[-_]", name) if part)


def _test(name: str) -> str:
    return f'''"""{name} flies paper-straight in `swarm sim`, from the command line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from {package_name(name)} import PLUGIN


def test_the_plugin_has_typed_defaults() -> None:
    params = PLUGIN.params()
    assert params.gain_per_s2 > 0 and params.damping_per_s > 0


def test_it_flies_paper_straight_in_sim(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "cli", "sim", "paper-straight", "--controller", "{name}",
         "--steps", "50", "--out", str(tmp_path / "run.mcap"), "--json"],
        capture_output=True, text=True, check=False, timeout=600,
    )
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert summary["controller"] == "{name}" and summary["steps"] == 50
    assert summary["metrics"]["formation_final_m"] < 20.0  # it flew, in formation-ish
'''


def _readme(name: str) -> str:
    return f"""# {name}

A formation controller plugin of `{PROJECT_DISTRIBUTION}` (its docs/controllers.md), made by
`swarm controller new {name}`.

```bash
pip install -e .                 # registers it under {ENTRY_POINT_GROUP}
swarm controllers                # lists it
swarm sim paper-straight --controller {name}
swarm run paper-8 --controller {name} --set controller.params.gain_per_s2=0.8
pytest tests                     # flies it on paper-straight in sim
```

The law is in `src/{package_name(name)}/__init__.py`; its parameters are the dataclass there.
"""


def scaffold_files(name: str) -> dict[str, str]:
    """The package's files (relative path: text) for controller ``name`` (checked)."""
    package = package_name(check_name(name))
    return {
        "pyproject.toml": _pyproject(name),
        "README.md": _readme(name),
        f"src/{package}/__init__.py": _module(name),
        f"tests/test_{package}.py": _test(name),
    }


def write_scaffold(name: str, directory: Path) -> list[Path]:
    """Write the package of ``name`` into ``directory``, which must not exist or be empty;
    returns the files written. Nothing is written when the name or directory is refused."""
    files = scaffold_files(name)
    if directory.exists() and (not directory.is_dir() or any(directory.iterdir())):
        raise ScaffoldError(f"{directory} exists and is not an empty directory: nothing written")
    written = []
    for relative, text in files.items():
        path = directory / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        written.append(path)
    return written
