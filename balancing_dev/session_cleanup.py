"""A test run that is killed cleans up: SIGTERM or SIGHUP to pytest stops what its tests started.

pytest runs no finaliser when it is terminated by a signal, so the nodes a test started would
live on. Every process a test starts carries ``SESSION_KEY=<pytest's pid>-...`` in its
environment (conftest's ``marked_env``; children inherit it, also in process groups of their
own). On SIGTERM or SIGHUP this plugin signals every such process with SIGTERM, SIGKILLs those
still running after STOP_GRACE seconds, then raises KeyboardInterrupt so that pytest unwinds and
runs the fixtures' finalisers. Loaded by test/conftest.py (or ``-p balancing_dev.session_cleanup``).

With pytest-xdist (``-n``), the workers mark their processes with the controlling pytest's pid
(passed in SESSION_PREFIX_ENV), so a signal to that one pytest stops what every worker started.
"""

from __future__ import annotations

import contextlib
import os
import signal
import time
from pathlib import Path
from types import FrameType
from typing import Any

import pytest

SESSION_KEY = "BALANCING_TEST_ENV"
SESSION_PREFIX_ENV = "BALANCING_TEST_SESSION"
STOP_GRACE = 5.0  # s: the nodes stop within 2 s of SIGTERM when idle
CLEANUP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)

_previous: dict[int, Any] = {}
_prefix: list[str] = []  # set when the plugin is configured


def session_prefix() -> str:
    """The start of every marker of this run: the pid of the pytest that controls it."""
    return _prefix[0] if _prefix else f"{os.getpid()}-"


def marked_processes(prefix: str) -> list[int]:
    """Pids of live processes (not this one) whose SESSION_KEY value starts with ``prefix``."""
    wanted = f"{SESSION_KEY}={prefix}".encode()
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            environ = (entry / "environ").read_bytes().split(b"\0")
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z" and any(item.startswith(wanted) for item in environ):
            found.append(int(entry.name))
    return found


def stop_marked_processes(prefix: str, grace: float = STOP_GRACE) -> list[int]:
    """SIGTERM the processes marked with ``prefix``, SIGKILL what is left after ``grace``.

    Returns the pids that had to be killed.
    """
    for pid in marked_processes(prefix):
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGTERM)
    deadline = time.monotonic() + grace
    while (left := marked_processes(prefix)) and time.monotonic() < deadline:
        time.sleep(0.05)
    for pid in left:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)
    return left


def _on_signal(number: int, _: FrameType | None) -> None:
    for sig in CLEANUP_SIGNALS:  # a second signal does not interrupt the cleanup
        signal.signal(sig, signal.SIG_IGN)
    stop_marked_processes(session_prefix())
    raise KeyboardInterrupt(f"pytest got {signal.Signals(number).name}")


def pytest_configure(config: pytest.Config) -> None:
    inherited = os.environ.get(SESSION_PREFIX_ENV, "")
    worker = hasattr(config, "workerinput")  # an xdist worker: its controller's prefix
    _prefix[:] = [inherited if worker and inherited else f"{os.getpid()}-"]
    os.environ[SESSION_PREFIX_ENV] = _prefix[0]  # the workers the controller starts inherit it
    for number in CLEANUP_SIGNALS:
        _previous[number] = signal.signal(number, _on_signal)


def pytest_unconfigure(config: pytest.Config) -> None:
    for number, handler in _previous.items():
        signal.signal(number, handler)
    _previous.clear()
    _prefix.clear()
