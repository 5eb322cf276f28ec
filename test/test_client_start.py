"""``OptimizerClient.start``: a ``~/start`` reply that does not come is asked for again."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import pytest


@pytest.fixture
def slow_start(make_node) -> Iterator[dict]:
    """A ``/balancing_optimizer/start`` server whose replies can be held back.

    ``state["delays"]`` lists the seconds each request's reply is held (the rest: none). The
    first request starts run "run-1"; later ones are refused as the optimiser refuses them.
    """
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    state = {"delays": [], "requests": 0}

    def serve(_request, reply):
        delays = state["delays"]
        time.sleep(delays[state["requests"]] if state["requests"] < len(delays) else 0.0)
        state["requests"] += 1
        reply.success = state["requests"] == 1
        reply.message = "run-1" if reply.success else "a run is going (run-1); cancel it or wait"
        return reply

    node = make_node("balancing_optimizer")
    node.create_service(Trigger, "/balancing_optimizer/start", serve)
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin)
    spinner.start()
    yield state
    stop.set()
    spinner.join()
    executor.shutdown()


def ready_client(call_timeout: float):
    from balancing_ros.cli.client import OptimizerClient

    client = OptimizerClient(call_timeout=call_timeout)
    assert client._start.wait_for_service(timeout_sec=30.0)
    return client


def test_a_start_whose_reply_is_late_is_asked_again_and_gets_its_run(slow_start) -> None:
    slow_start["delays"] = [1.5]  # longer than the client waits for one reply
    with ready_client(call_timeout=1.0) as client:
        assert client.start() == (True, "run-1")
    assert slow_start["requests"] == 2


def test_a_start_that_never_gets_a_reply_raises_after_its_tries(slow_start) -> None:
    slow_start["delays"] = [0.8, 0.8]
    with ready_client(call_timeout=0.5) as client, pytest.raises(TimeoutError) as raised:
        client.start(tries=2)
    assert "in 2 tries of 0.5 s" in str(raised.value)


def test_a_refusal_on_the_first_try_is_not_taken_for_a_run(slow_start) -> None:
    slow_start["requests"] = 1  # a run started by someone else is going
    with ready_client(call_timeout=5.0) as client:
        assert client.start() == (False, "a run is going (run-1); cancel it or wait")
