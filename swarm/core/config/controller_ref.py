"""What ``[controller] kind`` names: a built-in, an installed plugin, a module or a file.

The four forms of docs/controllers.md ("Loading"):

- a built-in name: ``dmpc``, ``backstepping``, ``qp``, ``none`` (agents/builtin_controllers.py);
- an entry-point name: a plugin installed by pip that registers under the group
  ``uav_swarm_sil.controllers`` (``pid``);
- ``module:attr``: an importable module and an attribute of it (``mypkg.control:PID``);
- ``path/to/file.py:attr``: a Python file and an attribute of it (made absolute at validation,
  so that agent processes started elsewhere load the same file).

Only the form is checked here, in the core; whether the plugin loads and its parameters are
valid is checked by agents/loading.py before anything runs.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Final, Literal

BUILTIN_CONTROLLERS: Final = ("dmpc", "backstepping", "qp", "none")
"""The controllers shipped with the emulator, in the order ``swarm controllers`` lists them."""
BUILTIN_ESTIMATORS: Final = ("difference", "kalman", "polynomial")
"""The neighbour estimators shipped with the emulator (``[estimator] method``, the same four
forms; docs/controllers.md "The neighbour estimator")."""

_ATTR = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_MODULE = _ATTR
_ENTRY_POINT = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")

RefForm = Literal["builtin", "entry_point", "module", "file"]


@dataclass(frozen=True)
class ControllerRef:
    """A parsed ``kind``: its form, the module or file it names and the attribute in it."""

    form: RefForm
    target: str
    """builtin / entry point: the name; module: the dotted module; file: the path."""
    attr: str = ""

    @property
    def label(self) -> str:
        """A short name for file names and tables: the built-in or entry-point name, or the
        attribute (``PID`` for ``mypkg.control:PID``)."""
        return self.attr or self.target


def parse_controller_ref(
    kind: str, builtins: tuple[str, ...] = BUILTIN_CONTROLLERS
) -> ControllerRef:
    """The form of ``kind``; ``ValueError`` with the reason when it has none of the four.
    ``builtins``: the built-in names (:data:`BUILTIN_ESTIMATORS` for ``[estimator] method``)."""
    text = kind.strip()
    if text != kind or not text:
        raise ValueError(
            "expected a built-in name, an entry-point name, module:attr or file.py:attr"
        )
    if text in builtins:
        return ControllerRef("builtin", text)
    if ":" in text:
        target, _, attr = text.rpartition(":")
        if not _ATTR.match(attr):
            raise ValueError(f"{attr!r} after ':' is not an attribute name")
        if target.endswith(".py") or "/" in target:
            return ControllerRef("file", target, attr)
        if not _MODULE.match(target):
            raise ValueError(f"{target!r} is neither a module name nor a path to a .py file")
        return ControllerRef("module", target, attr)
    if not _ENTRY_POINT.match(text):
        raise ValueError(
            f"{text!r} is not a built-in ({', '.join(builtins)}), an entry-point "
            "name, module:attr or file.py:attr"
        )
    return ControllerRef("entry_point", text)


def absolute_kind(kind: str, *, base: Path, builtins: tuple[str, ...] = BUILTIN_CONTROLLERS) -> str:
    """``kind`` with a relative file path made absolute against ``base`` (any other form as
    it is): agent processes resolve the same file wherever they start."""
    ref = parse_controller_ref(kind, builtins)
    if ref.form != "file":
        return kind
    path = Path(ref.target).expanduser()
    if not path.is_absolute():
        path = base / path
    return f"{path.resolve()}:{ref.attr}"
