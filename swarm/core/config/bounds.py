"""Bound checks on one field that raise :class:`~swarm.core.config.errors.ScenarioError`.

The wording is the one every limit of the scenario uses (``must be > 0.0, got -1.0``, ``must
be within [0, 1] = [0.0, 1.0], got 2.0``), values printed with ``repr``; the fields they guard
are listed in ``swarm/core/config/validate.py`` (docs/architecture.md, "Configuration").
"""

from __future__ import annotations

from swarm.core.config.errors import ScenarioError


def check_gt(source: str, field: str, value: float, bound: float, what: str = "") -> None:
    """``value > bound``, else an error naming ``field``; ``what`` names the bound in words."""
    if not value > bound:
        raise ScenarioError(source, field, f"must be > {what or repr(bound)}, got {value!r}")


def check_ge(source: str, field: str, value: float, bound: float) -> None:
    """``value >= bound``, else an error naming ``field``."""
    if not value >= bound:
        raise ScenarioError(source, field, f"must be >= {bound!r}, got {value!r}")


def check_each_gt(source: str, field: str, values: tuple[float, ...], bound: float) -> None:
    """:func:`check_gt` on every component, named ``field[i]``."""
    for i, v in enumerate(values):
        check_gt(source, f"{field}[{i}]", v, bound)


def check_each_ge(source: str, field: str, values: tuple[float, ...], bound: float) -> None:
    """:func:`check_ge` on every component, named ``field[i]``."""
    for i, v in enumerate(values):
        check_ge(source, f"{field}[{i}]", v, bound)


def check_within(source: str, field: str, value: float, lo: float, hi: float, names: str) -> None:
    """``lo <= value <= hi``, else an error naming ``field``; ``names`` names the bounds."""
    if not lo <= value <= hi:
        raise ScenarioError(
            source, field, f"must be within [{names}] = [{lo!r}, {hi!r}], got {value!r}"
        )
