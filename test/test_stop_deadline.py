"""A stop that native code would hang still ends in time (balancing_ros/nodes/stop_deadline.py):
a spin loop stuck in a wait is woken, then ended; a teardown that hangs is ended; a callback at
work is waited for."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from balancing_dev.processes import marked_env
from balancing_dev.ros_env import reserve_domain
from balancing_ros.nodes.stop_deadline import FORCED_EXIT, LEAVE_TIME, TAIL_TIME

pytestmark = pytest.mark.processes

# A node process whose executor or teardown misbehaves as the argument says; it prints "ready"
# once it spins.
NODE = """
import sys, threading, time
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from balancing_ros.nodes.runner import run_node

how = sys.argv[1]
ready = threading.Event()

class StuckExecutor(SingleThreadedExecutor):
    '''spin_once waits in rclpy's wait without a timeout (what rclpy's own signal handling
    could leave it in), until a wake; or for good.'''
    def spin_once(self, timeout_sec=None):
        if not ready.is_set():
            ready.set()
            print("ready", flush=True)
        if how == "stuck_for_good":
            while True:
                time.sleep(1.0)
        super().spin_once(timeout_sec=None)

class BusyNode(Node):
    '''A timer callback that works for 3 s: a stop waits for it.'''
    def __init__(self):
        super().__init__("busy")
        self.timer = self.create_timer(0.01, self.work)
    def work(self):
        self.destroy_timer(self.timer)
        print("working", flush=True)
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            sum(range(1000))
        print("worked", flush=True)

class HangingNode(Node):
    def __init__(self):
        super().__init__("hanging_teardown")
    def close(self):
        print("closed", flush=True)
    def destroy_node(self):
        while True:
            time.sleep(1.0)

class Idle(SingleThreadedExecutor):
    def spin_once(self, timeout_sec=None):
        if not ready.is_set():
            ready.set()
            print("ready", flush=True)
        super().spin_once(timeout_sec)

if how == "hanging_teardown":
    sys.exit(run_node(HangingNode, executor_factory=Idle))
if how == "busy_callback":
    sys.exit(run_node(BusyNode, executor_factory=Idle))
sys.exit(run_node(lambda: Node("stuck"), executor_factory=StuckExecutor))
"""


def stop_of(how: str) -> tuple[int, float, str]:
    """Start the node, SIGINT it once it spins: (exit code, s from the signal, output)."""
    with reserve_domain() as reservation, marked_env(reservation.domain) as env:
        proc = subprocess.Popen(
            [sys.executable, "-c", NODE, how],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        assert proc.stdout is not None
        first = "working\n" if how == "busy_callback" else "ready\n"
        line = proc.stdout.readline()
        while line == "ready\n" and first != line:
            line = proc.stdout.readline()
        assert line == first, line + proc.stdout.read()
        time.sleep(0.2)
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=30.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
            pytest.fail(f"{how}: still running 30 s after SIGINT:\n{out}")
        return proc.returncode, time.monotonic() - sent, out


def test_a_spin_loop_stuck_in_a_wait_is_woken_and_stops_in_order() -> None:
    code, took, out = stop_of("wait_for_a_wake")
    assert code == 0, out
    assert LEAVE_TIME <= took < 2 * LEAVE_TIME + TAIL_TIME + 3.0, (took, out)
    assert "did not leave" not in out


def test_a_spin_loop_stuck_for_good_is_ended_with_the_reason_and_the_stacks() -> None:
    code, took, out = stop_of("stuck_for_good")
    assert code == FORCED_EXIT, out
    assert 2 * LEAVE_TIME <= took < 2 * LEAVE_TIME + 3.0, (took, out)
    assert "did not leave its spin loop" in out and "spin_once" in out, out


def test_a_teardown_that_hangs_after_the_close_is_ended_within_the_tail_time() -> None:
    code, took, out = stop_of("hanging_teardown")
    assert code == FORCED_EXIT, out
    assert "closed" in out and "Timeout (" in out and "destroy_node" in out, out
    assert TAIL_TIME <= took < TAIL_TIME + 3.0, (took, out)


def test_a_callback_at_work_when_the_signal_comes_is_waited_for_then_the_node_stops_in_order():
    code, took, out = stop_of("busy_callback")
    assert code == 0, out
    assert "worked" in out and "did not leave" not in out, out
    assert 2 * LEAVE_TIME < took < 3.0 + TAIL_TIME + 3.0, (took, out)
