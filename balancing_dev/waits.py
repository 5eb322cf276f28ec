"""Waiting for ROS events in tests: spinning a node until something holds, services, calls."""

from __future__ import annotations

import subprocess
import time
from collections.abc import Callable
from typing import Any

import pytest

from balancing_dev.processes import log_of

# How long a test waits for an event (a process serving, a reply, a message) before failing:
# generous, since the suite shares two cores with other work; a passing test never waits it out.
EVENT_TIMEOUT = 120.0


def wait_for_service(
    client: Any, proc: subprocess.Popen | None = None, timeout: float = EVENT_TIMEOUT
):
    """Wait until a service client sees its server; fail early if the server process died."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if client.wait_for_service(timeout_sec=0.2):
            return
        if proc is not None and proc.poll() is not None:
            pytest.fail(f"server exited with {proc.returncode}:\n{log_of(proc)}")
    pytest.fail(f"service {client.srv_name} not available after {timeout} s")


RESEND_AFTER = 10.0  # s: an idempotent request without a reply by then is sent again


def call(
    node: Any,
    client: Any,
    request: Any,
    timeout: float = EVENT_TIMEOUT,
    resend_after: float | None = None,
) -> Any:
    """Call a service and spin the node until the reply arrives.

    With ``resend_after`` (for requests that may be answered twice: evaluations, parameters),
    a request without a reply after that many seconds is sent again, as the package's own
    clients do: a server that receives a request before it has matched the client's reply
    reader drops the reply (Fast DDS waits 100 ms for the match, then logs "failed to send
    response"), which a loaded machine makes happen now and then.
    """
    futures = [client.call_async(request)]
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        wait = left if resend_after is None else min(left, resend_after)
        spin_until(node, lambda: any(f.done() for f in futures), max(0.0, wait))
        answered = [f for f in futures if f.done()]
        if answered:
            return answered[0].result()
        if time.monotonic() >= deadline:
            pytest.fail(f"no reply from {client.srv_name} within {timeout} s")
        futures.append(client.call_async(request))


def subscriptions_matched(node: Any) -> bool:
    """True when every subscription of the node has matched at least one publisher."""
    return all(s.get_publisher_count() > 0 for s in node.subscriptions)


def spin_until(node: Any, done: Callable[[], bool], timeout: float) -> bool:
    """Spin a node (in its own context) until done() is true or the timeout passes."""
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    deadline = time.monotonic() + timeout
    try:
        while not done() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.remove_node(node)
        executor.shutdown()
    return done()


def wait_until(done, timeout: float, proc: subprocess.Popen | None = None) -> None:
    deadline = time.monotonic() + timeout
    while not done():
        if proc is not None and proc.poll() is not None:
            pytest.fail(f"recorder exited with {proc.returncode}:\n{log_of(proc)}")
        if time.monotonic() > deadline:
            pytest.fail("timed out" + (f"; recorder log:\n{log_of(proc)}" if proc else ""))
        time.sleep(0.02)


def until(answered: Callable[[], bool], timeout: float) -> bool:
    """Ask again (each request waits for its reply) until the answer is yes or time is up."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if answered():
            return True
        time.sleep(0.1)  # pace the requests; each one waits for its reply
    return False
