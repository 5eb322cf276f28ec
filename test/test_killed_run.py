"""A test run that is killed cleans up: SIGTERM or SIGHUP to pytest stops every process its
tests started (balancing_dev/session_cleanup.py), here a real model node of a pytest run in a
subprocess, run by pytest itself or by one of its pytest-xdist workers."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from balancing_dev.waits import EVENT_TIMEOUT

TEST_DIR = Path(__file__).resolve().parent

INNER = """
import os, subprocess, sys, time
from pathlib import Path
from balancing_dev.session_cleanup import SESSION_KEY, session_prefix

def test_starts_a_node_and_waits():
    env = dict(os.environ, **{SESSION_KEY: session_prefix() + "inner"})
    node = subprocess.Popen(
        [str(Path(sys.executable).parent / "balancing-model-node")],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, start_new_session=True,
    )
    Path(os.environ["NODE_PID_FILE"]).write_text(str(node.pid))
    time.sleep(600)
"""


def alive(pid: int) -> bool:
    """True when ``pid`` is a process that is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.parametrize("workers", [0, 2], ids=["in-process", "xdist-workers"])
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_a_signalled_pytest_stops_the_processes_its_tests_started(
    ros_env: dict[str, str], tmp_path: Path, sig: signal.Signals, workers: int
) -> None:
    (tmp_path / "test_inner.py").write_text(INNER)
    pid_file = tmp_path / "node.pid"
    paths = [str(TEST_DIR.parent), str(TEST_DIR), ros_env.get("PYTHONPATH", "")]
    env = dict(ros_env, NODE_PID_FILE=str(pid_file), PYTHONPATH=os.pathsep.join(paths))
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"]
    command += ["-p", "balancing_dev.session_cleanup", "test_inner.py"]
    command += ["-n", str(workers)] if workers else ["-p", "no:xdist"]
    with (tmp_path / "inner.log").open("w") as log:
        inner = subprocess.Popen(command, cwd=tmp_path, env=env, stdout=log, stderr=log)
    try:
        deadline = time.monotonic() + EVENT_TIMEOUT
        while not pid_file.exists() and inner.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert pid_file.exists(), (tmp_path / "inner.log").read_text()
        while not pid_file.read_text():  # created before its text is written
            time.sleep(0.05)
        node = int(pid_file.read_text())
        assert alive(node)
        inner.send_signal(sig)
        inner.wait(30)
        assert not alive(node), "the node outlived the pytest run that started it"
        assert inner.returncode != 0  # an interrupted run
    finally:
        if inner.poll() is None:
            inner.kill()
            inner.wait()
        if pid_file.exists() and pid_file.read_text() and alive(int(pid_file.read_text())):
            os.kill(int(pid_file.read_text()), signal.SIGKILL)
