"""Helpers of the tests that run `momentvs` in subprocesses and wait on loopback peers."""

from __future__ import annotations

import sys
import time


def cli(*args) -> list[str]:
    """The command line of ``momentvs ARGS`` with this interpreter."""
    return [sys.executable, "-c", "from momentvs.cli import app; app()", *args]


def reap(proc, timeout: float = 15.0):
    """``proc.communicate(timeout)``; the process is killed if it is still running after."""
    try:
        return proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def wait(cond, timeout: float = 2.0, step: float = 0.005) -> bool:
    """Poll ``cond()`` until it holds or ``timeout`` s pass; its last value."""
    deadline = time.perf_counter() + timeout
    while time.perf_counter() < deadline and not cond():
        time.sleep(step)
    return bool(cond())
