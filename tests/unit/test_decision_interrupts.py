"""Ctrl-C inside a controller (agents/decision_check.py): an interrupt that reaches Python as
another exception (numba's compiled kernels turn it into a SystemError) is still an interrupt,
never a controller failure that the run flies on after."""

from __future__ import annotations

from typing import Any, cast

import pytest

from agents.decision_check import checked_decision
from agents.interface import Controller


class _Raising:
    def __init__(self, exc: Exception) -> None:
        self.exc = exc

    def step(self, _observation: Any) -> Any:
        raise self.exc


def _from_compiled_code() -> SystemError:
    """What numba raises when SIGINT arrives inside a kernel: a SystemError whose cause is
    the KeyboardInterrupt (seen with Ctrl-C to `swarm sim --agents 256`)."""
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as interrupt:
            raise SystemError("CPUDispatcher returned a result with an exception set") from (
                interrupt
            )
    except SystemError as exc:
        return exc


def test_an_interrupt_in_compiled_code_is_an_interrupt() -> None:
    controller = cast(Controller, _Raising(_from_compiled_code()))
    with pytest.raises(KeyboardInterrupt):
        checked_decision(controller, cast(Any, None))


def test_any_other_exception_is_a_controller_failure() -> None:
    controller = cast(Controller, _Raising(ValueError("bad gains")))
    decision, failure = checked_decision(controller, cast(Any, None))
    assert decision is None and failure is not None and "ValueError: bad gains" in failure
