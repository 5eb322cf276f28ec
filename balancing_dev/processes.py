"""Console scripts as processes for the tests: entry points, start, stop, logs, the
left-behind check."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from balancing_dev.ros_env import BIN, isolated_env
from balancing_dev.session_cleanup import SESSION_KEY, marked_processes, session_prefix


def entry_point(name: str) -> str:
    """Path of one of the package's console scripts in the running venv."""
    path = BIN / name
    if not path.exists():
        raise FileNotFoundError(f"console script {name} not installed next to {sys.executable}")
    return str(path)


@contextlib.contextmanager
def marked_env(domain: int) -> Iterator[dict[str, str]]:
    """The environment of a test's processes; at exit, fail if one of them is still alive."""
    marker = f"{session_prefix()}{domain}-{time.monotonic_ns()}"
    yield isolated_env(domain, **{SESSION_KEY: marker})
    left = marked_processes(marker)
    for pid in left:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)
    if left:
        pytest.fail(f"processes left behind (killed): {left}")


class Processes:
    """Starts console scripts as processes and stops them at teardown."""

    def __init__(self, env: dict[str, str], logs: Path) -> None:
        self.env = env
        self.logs = logs
        self.started: list[subprocess.Popen] = []

    def start(self, name: str, *args: str, cwd: Path | None = None) -> subprocess.Popen:
        log = self.logs / f"{name}-{len(self.started)}.log"
        handle = log.open("w")
        proc = subprocess.Popen(
            [entry_point(name), *args],
            env=self.env,
            stdout=handle,
            stderr=subprocess.STDOUT,
            cwd=cwd,
        )
        proc.log_path = log  # type: ignore[attr-defined]
        self.started.append(proc)
        return proc

    def stop(self, proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 60.0) -> int:
        if proc.poll() is None:
            proc.send_signal(sig)
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        return proc.returncode

    def stop_all(self) -> None:
        for proc in reversed(self.started):
            self.stop(proc)

    def tracebacks(self) -> list[str]:
        """The logs of started processes that hold a Python traceback."""
        return [str(p.log_path) for p in self.started if "Traceback" in log_of(p)]  # type: ignore[attr-defined]


def stop_and_check(procs: Processes) -> None:
    """Stop every started process; fail when a log holds a traceback."""
    procs.stop_all()
    broken = procs.tracebacks()
    if broken:
        logs = "\n\n".join(f"{path}:\n{Path(path).read_text()[-3000:]}" for path in broken)
        pytest.fail(f"a process logged a traceback:\n{logs}")


def log_of(proc: subprocess.Popen) -> str:
    return Path(proc.log_path).read_text()  # type: ignore[attr-defined]


PUBLISHER = Path(__file__).with_name("description_publisher.py")


def publish_description(processes, text_file: Path, topic: str = "/robot_description"):
    """Another process publishes a file's text on a topic, transient local, as
    robot_state_publisher does, then keeps running."""
    log = processes.logs / f"publisher-{len(processes.started)}.log"
    proc = subprocess.Popen(
        [sys.executable, str(PUBLISHER), str(text_file), topic],
        env=processes.env,
        stdout=log.open("w"),
        stderr=subprocess.STDOUT,
    )
    proc.log_path = log  # type: ignore[attr-defined]
    processes.started.append(proc)
    return proc
