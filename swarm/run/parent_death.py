"""A child process that ends when the process that started it dies, however that one dies.

Linux's ``prctl(PR_SET_PDEATHSIG)``: the kernel sends the child SIGTERM when its parent ends,
a SIGKILL of the parent included - the one way out that no handler of the parent can cover.
The launcher's children (docs/architecture.md, "Supervision") and the ``--jobs`` pool's
workers of ``swarm sweep`` ask for it; elsewhere (not Linux) it is a no-op.
"""

from __future__ import annotations

import ctypes
import os
import signal

_PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """Get SIGTERM when the parent dies. Safe between fork and exec (only prctl(2))."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


def die_with(parent_pid: int) -> None:
    """:func:`die_with_parent`, in a process already running (a pool's worker): if its parent
    ``parent_pid`` died before the request was made, no signal will come, so end now."""
    die_with_parent()
    if os.getppid() != parent_pid:
        os._exit(1)
