"""``OptimizerClient``: a ``~/start`` reply that does not come is asked for again; a goal's
feedback, result, refusal code and cancel through ``~/optimize``."""

from __future__ import annotations

import contextlib
import json
import threading
import time
from collections.abc import Iterator

import pytest


@contextlib.contextmanager
def spinning(node, threads: int = 1) -> Iterator[None]:
    """Spin a node in a thread (``threads`` > 1: callbacks in a pool, for blocking goals)."""
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor

    executor = (
        MultiThreadedExecutor(num_threads=threads, context=node.context)
        if threads > 1
        else SingleThreadedExecutor(context=node.context)
    )
    executor.add_node(node)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin)
    spinner.start()
    try:
        yield
    finally:
        stop.set()
        spinner.join()
        executor.shutdown()


@pytest.fixture
def slow_start(make_node) -> Iterator[dict]:
    """A ``/balancing_optimizer/start`` server whose replies can be held back.

    ``state["delays"]`` lists the seconds each request's reply is held (the rest: none). The
    first request starts run "run-1", whose reports then go out on ``~/generation``; later
    requests are refused as the optimiser refuses them while a run is going.
    """
    from balancing_interfaces.msg import GenerationReport
    from std_srvs.srv import Trigger

    from balancing_ros.nodes.qos import GENERATION_QOS

    state = {"delays": [], "requests": 0}
    node = make_node("balancing_optimizer")
    reports = node.create_publisher(
        GenerationReport, "/balancing_optimizer/generation", GENERATION_QOS
    )

    def serve(_request, reply):
        delays = state["delays"]
        time.sleep(delays[state["requests"]] if state["requests"] < len(delays) else 0.0)
        state["requests"] += 1
        reply.success = state["requests"] == 1
        reply.message = "run-1" if reply.success else "refused"
        return reply

    def publish() -> None:
        if state["requests"] >= 1:
            reports.publish(GenerationReport(run_id="run-1"))

    node.create_service(Trigger, "/balancing_optimizer/start", serve)
    node.create_timer(0.05, publish)
    with spinning(node):
        yield state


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
        assert client.start() == (False, "refused")


@pytest.fixture
def optimize_server(make_node) -> Iterator[dict]:
    """A ``/balancing_optimizer/optimize`` server: a goal with seed 2 is refused as busy with
    "run-0"; any other runs 5 generations (0.05 s each) as "run-<seed>", ends cancelled when
    asked to. ``state["goals"]`` collects the goals."""
    from balancing_interfaces.action import Optimize
    from balancing_interfaces.msg import GenerationReport, RunResult
    from rclpy.action import ActionServer, CancelResponse
    from rclpy.callback_groups import ReentrantCallbackGroup

    state: dict = {"goals": []}
    node = make_node("balancing_optimizer")

    def execute(handle):
        goal = handle.request
        state["goals"].append(goal)
        if goal.seed == 2:
            handle.abort()
            return Optimize.Result(result=RunResult(
                status="failed", message="busy", error_code=RunResult.ERROR_BUSY,
                active_run_id="run-0",
            ))  # fmt: skip
        run_id = f"run-{goal.seed}"
        for generation in range(6):
            if handle.is_cancel_requested:
                handle.canceled()
                return Optimize.Result(result=RunResult(
                    run_id=run_id, status="cancelled", generations=generation - 1))  # fmt: skip
            report = GenerationReport(run_id=run_id, generation=generation, evaluations=generation)
            handle.publish_feedback(Optimize.Feedback(report=report))
            time.sleep(0.05 if goal.generations < 100 else 0.5)
        handle.succeed()
        return Optimize.Result(result=RunResult(run_id=run_id, status="succeeded", generations=5))

    ActionServer(
        node, Optimize, "/balancing_optimizer/optimize", execute_callback=execute,
        cancel_callback=lambda _: CancelResponse.ACCEPT, callback_group=ReentrantCallbackGroup(),
    )  # fmt: skip
    with spinning(node, threads=2):
        yield state


def goal_client():
    from balancing_ros.cli.client import OptimizerClient

    client = OptimizerClient(call_timeout=30.0)
    deadline = time.monotonic() + 60.0
    while not client.action_ready(client.optimizer) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert client.action_ready(client.optimizer)
    return client


def test_a_goal_is_followed_through_its_feedback_to_its_result(optimize_server) -> None:
    from balancing_interfaces.action import Optimize

    from balancing_ros.cli.client import refusal
    from balancing_ros.service.refusals import ErrorCode

    seen: list[int] = []
    with goal_client() as client:
        run = client.run_goal(Optimize.Goal(seed=5, parameters=json.dumps({"apr20.grid": 4})))
        result = client.follow(run, 60.0, lambda report: seen.append(report.generation))
    assert result is not None and result.status == "succeeded" and run.run_id == "run-5"
    assert refusal(result) is ErrorCode.NONE
    assert seen == list(range(6))  # every report up to the result's last generation
    assert json.loads(optimize_server["goals"][0].parameters) == {"apr20.grid": 4}


def test_a_busy_refusal_is_read_from_its_code(optimize_server) -> None:
    from balancing_interfaces.action import Optimize

    from balancing_ros.cli.client import refusal
    from balancing_ros.service.refusals import ErrorCode

    with goal_client() as client:
        result = client.follow(client.run_goal(Optimize.Goal(seed=2)), 60.0)
    assert result is not None and refusal(result) is ErrorCode.BUSY
    assert result.active_run_id == "run-0"


def test_a_cancelled_goal_ends_with_its_cancelled_result(optimize_server) -> None:
    from balancing_interfaces.action import Optimize

    stop = threading.Event()
    with goal_client() as client:
        run = client.run_goal(Optimize.Goal(seed=3, generations=100))  # slow generations
        assert client.follow(run, 60.0, lambda _: stop.set(), stop=stop) is None
        client.cancel_goal(run)
        result = client.follow(run, 60.0)
    assert result is not None and result.status == "cancelled" and result.run_id == "run-3"
