"""Stopping and finding the processes a test started (house rule: SIGINT, then SIGTERM, then
SIGKILL, only to PIDs the test started)."""

from __future__ import annotations

import signal
import subprocess
from typing import Any


def stop_process(process: subprocess.Popen[Any]) -> None:
    """SIGINT, SIGTERM, then SIGKILL, to this process only (one the test started), each given
    time to work before the next."""
    for sig, wait_s in ((signal.SIGINT, 10.0), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        if process.poll() is not None:
            return
        process.send_signal(sig)
        try:
            process.wait(timeout=wait_s)
            return
        except subprocess.TimeoutExpired:
            continue
