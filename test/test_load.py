"""Load on the nodes: concurrent client processes on one model node, and a subscriber that falls
behind on the optimiser's topics (real processes, real DDS; no timing ratios)."""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterator

from balancing_dev.load import LoadSpec, run_load
from balancing_dev.ros_env import rclpy_context
from balancing_dev.runs import start_run
from balancing_dev.waits import EVENT_TIMEOUT, spin_until, subscriptions_matched, wait_for_service

GENERATIONS = 100
SLEEP = 0.2  # seconds the slow subscriber spends on each GenerationReport


def assert_exactly_one_correct_reply_each(result) -> None:
    assert result.requests == sum(r.requests for r in result.reports)
    assert not result.wrong, result.wrong[:5]
    assert result.lost == 0, [(r.client, r.lost) for r in result.reports if r.lost]
    assert result.duplicates == 0 and result.unmatched == 0
    assert result.taken == result.requests  # one reply taken from DDS per request
    assert result.correct == result.requests
    assert result.all_correct()


def test_concurrent_client_processes_each_get_exactly_one_correct_reply(processes, ros_env):
    server = processes.start("balancing-model-node")
    result = run_load(ros_env, LoadSpec(clients=4, requests=10, batch=50, seed=11))
    assert len(result.reports) == 4 and result.requests == 40
    assert_exactly_one_correct_reply_each(result)
    assert server.poll() is None


def test_pipelined_requests_beyond_the_default_queue_depth_all_get_replies(processes, ros_env):
    """32 requests in flight at once: more than the ROS default service queue (10) holds."""
    processes.start("balancing-model-node")
    spec = LoadSpec(clients=4, requests=16, batch=50, seed=12, window=8, timeout=60.0)
    assert_exactly_one_correct_reply_each(run_load(ros_env, spec))


@contextlib.contextmanager
def slow_subscriber(env: dict[str, str], sleep: float) -> Iterator[list]:
    """A subscriber to ``~/generation`` in its own context and thread that sleeps per message.

    Yields the list of the reports whose callback has started, once its subscription has
    matched the optimiser's publisher.
    """
    from balancing_interfaces.msg import GenerationReport
    from rclpy.executors import SingleThreadedExecutor

    from balancing_ros.nodes.qos import GENERATION_QOS, GENERATION_TOPIC

    handled: list = []

    def on_report(report: GenerationReport) -> None:
        handled.append(report)
        time.sleep(sleep)

    with rclpy_context(env) as context:
        import rclpy

        node = rclpy.create_node("slow_subscriber", context=context)
        node.create_subscription(GenerationReport, GENERATION_TOPIC, on_report, GENERATION_QOS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        stop = threading.Event()

        def spin() -> None:
            while not stop.is_set():
                executor.spin_once(timeout_sec=0.05)

        thread = threading.Thread(target=spin, daemon=True)
        thread.start()
        try:
            deadline = time.monotonic() + EVENT_TIMEOUT
            while not subscriptions_matched(node) and time.monotonic() < deadline:
                time.sleep(0.05)
            yield handled
        finally:
            stop.set()
            thread.join(timeout=5 * sleep + 5.0)
            executor.shutdown()
            node.destroy_node()


def timed_run(node, start_client) -> tuple[float, object, list]:
    """Trigger ``~/start``; the seconds until the RunResult arrived, the result, the reports."""

    node.reports.clear()
    began = time.monotonic()
    run_id = start_run(node, start_client)
    assert spin_until(node, lambda: any(r.run_id == run_id for r in node.results), 300.0)
    elapsed = time.monotonic() - began
    result = next(r for r in node.results if r.run_id == run_id)
    spin_until(
        node,
        lambda: any(r.run_id == run_id and r.generation == GENERATIONS for r in node.reports),
        EVENT_TIMEOUT,
    )
    return elapsed, result, [r for r in node.reports if r.run_id == run_id]


def test_a_subscriber_that_falls_behind_does_not_slow_the_optimiser(processes, make_node, ros_env):
    from balancing_interfaces.msg import GenerationReport, RunResult
    from rclpy.qos import QoSProfile
    from std_srvs.srv import Trigger

    from balancing_ros.nodes.qos import GENERATION_TOPIC, RESULT_QOS, RESULT_TOPIC

    params = ["population_size:=50", f"generations:={GENERATIONS}", "seed:=5"]
    server = processes.start(
        "balancing-optimizer-node", "--ros-args", *[a for p in params for a in ("-p", p)]
    )
    node = make_node("load_test_client")
    node.reports, node.results = [], []
    # a deep queue: this process shares two cores with the optimiser and the slow reader
    node.create_subscription(
        GenerationReport, GENERATION_TOPIC, node.reports.append, QoSProfile(depth=1000)
    )
    node.create_subscription(RunResult, RESULT_TOPIC, node.results.append, RESULT_QOS)
    start = node.create_client(Trigger, "/balancing_optimizer/start")
    wait_for_service(start, server)
    assert spin_until(node, lambda: subscriptions_matched(node), EVENT_TIMEOUT)
    _, alone, alone_reports = timed_run(node, start)

    with slow_subscriber(ros_env, SLEEP) as handled:
        assert spin_until(
            node, lambda: node.count_subscribers(GENERATION_TOPIC) >= 2, EVENT_TIMEOUT
        )
        # its reader has matched the optimiser's writer; give the writer side a margin too
        spin_until(node, lambda: False, 3.0)
        elapsed, slowed, slowed_reports = timed_run(node, start)
        behind = len(handled)
        deadline = time.monotonic() + 10 * SLEEP + 5.0
        while len(handled) <= behind + 1 and time.monotonic() < deadline:
            time.sleep(0.05)
        later = len(handled)

    for result, reports in ((alone, alone_reports), (slowed, slowed_reports)):
        assert result.status == "succeeded", result.message
        assert result.generations == GENERATIONS
        assert [r.generation for r in reports] == list(range(GENERATIONS + 1))
        assert result.evaluations == reports[-1].evaluations
    assert (slowed.best_fitness, slowed.evaluations) == (alone.best_fitness, alone.evaluations)
    assert list(slowed.best_parameters) == list(alone.best_parameters)
    # The slow reader really fell behind: when the result arrived it had started on only a part
    # of the reports, and it went on receiving queued ones after the run had ended. Waiting for
    # it would have taken GENERATIONS * SLEEP = 20 s.
    assert behind < (GENERATIONS + 1) // 2
    assert later > behind + 1
    assert elapsed < GENERATIONS * SLEEP / 2, f"run took {elapsed:.1f} s with a slow subscriber"
