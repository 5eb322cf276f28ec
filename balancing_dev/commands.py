"""Console scripts whose output lines are collected, and the launcher's node processes."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import pytest

LONG_RUN = ("--max-evaluations", "0", "--generations", "1000000", "--population-size", "10")


def default_env() -> dict[str, str]:
    """This machine's environment as a new user has it: no ROS domain or discovery range set."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("ROS_")}
    env["PYTHONUNBUFFERED"] = "1"
    return env


class Command:
    """A console script whose output lines are collected as they come."""

    def __init__(self, args: list[str], env: dict[str, str], cwd: Path) -> None:
        self.proc = subprocess.Popen(
            args, env=env, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        self.lines: dict[str, list[str]] = {"stdout": [], "stderr": []}
        self.changed = threading.Condition()
        self.readers = [
            threading.Thread(target=self._read, args=(name, stream), daemon=True)
            for name, stream in (("stdout", self.proc.stdout), ("stderr", self.proc.stderr))
        ]
        for reader in self.readers:
            reader.start()
        self.nodes: dict[int, int] = {}

    def _read(self, name: str, stream: Any) -> None:
        for line in stream:
            with self.changed:
                self.lines[name].append(line.rstrip("\n"))
                self.changed.notify_all()
        with self.changed:
            self.changed.notify_all()

    @property
    def stdout(self) -> str:
        return "\n".join(self.lines["stdout"])

    @property
    def stderr(self) -> str:
        return "\n".join(self.lines["stderr"])

    def wait_for_line(self, pattern: str, timeout: float = 120.0) -> re.Match:
        """The first stdout line matching pattern; fails when the command exits without it."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        with self.changed:
            while True:
                for line in self.lines["stdout"]:
                    match = regex.search(line)
                    if match:
                        return match
                if self.proc.poll() is not None and not any(r.is_alive() for r in self.readers):
                    pytest.fail(f"exited with {self.proc.returncode} before {pattern!r}:\n{self}")
                if time.monotonic() > deadline:
                    pytest.fail(f"no line {pattern!r} within {timeout} s:\n{self}")
                self.changed.wait(0.2)

    def finish(self, timeout: float = 120.0) -> int:
        code = self.proc.wait(timeout)
        for reader in self.readers:
            reader.join(10.0)
        return code

    def record_nodes(self) -> dict[int, int]:
        """The launcher's child processes (pid -> start time), kept for the checks and cleanup."""
        self.nodes = children(self.proc.pid)
        return self.nodes

    def cleanup(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        for pid, start in self.nodes.items():
            if alive(pid, start):
                os.kill(pid, signal.SIGKILL)

    def __str__(self) -> str:
        return f"stdout:\n{self.stdout}\nstderr:\n{self.stderr}"


def proc_stat(pid: int) -> list[str] | None:
    """The fields of /proc/PID/stat after the command name (state, ppid, ...), or None."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    return text.rsplit(")", 1)[1].split()


def children(parent: int) -> dict[int, int]:
    found = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            fields = proc_stat(int(entry.name))
            if fields is not None and int(fields[1]) == parent:
                found[int(entry.name)] = int(fields[19])
    return found


def alive(pid: int, start: int) -> bool:
    """True while the process that had this pid and start time runs (a zombie does not)."""
    fields = proc_stat(pid)
    return fields is not None and int(fields[19]) == start and fields[0] not in "ZX"


def wait_until_gone(nodes: dict[int, int], timeout: float = 60.0) -> list[int]:
    """The node pids still running after timeout (empty when all ended)."""
    deadline = time.monotonic() + timeout
    while True:
        left = [pid for pid, start in nodes.items() if alive(pid, start)]
        if not left or time.monotonic() > deadline:
            return left
        time.sleep(0.1)


def result_lines(stdout: str) -> dict[str, str]:
    return dict(line.split(None, 1) for line in stdout.splitlines() if " " in line.strip())
