"""The optimiser's outputs of a run: ``~/generation``, ``~/generation_batch``, ``~/result``,
the report archive behind ``~/get_reports``, and the wait for their subscribers.

A report is serialized once: the same bytes go to the archive, a batch and ``~/generation``
(published only while a subscriber is matched there, looked at every LOOK_SECONDS and at a
run's start). Publishing while the node shuts down (a run cancelled by SIGINT) ends quietly.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from balancing_interfaces.msg import GenerationReport, RunResult
from rclpy.node import Node
from rclpy.serialization import serialize_message

from balancing_ros.nodes.qos import GENERATION_QOS, RESULT_QOS
from balancing_ros.nodes.report_archive import ReportArchive
from balancing_ros.nodes.report_batches import LOOK_SECONDS, ReportBatches


class RunTopics:
    """The publishers of a node's runs (created on ``node``)."""

    def __init__(self, node: Node) -> None:
        self._node = node
        self._generation = node.create_publisher(GenerationReport, "~/generation", GENERATION_QOS)
        self._result = node.create_publisher(RunResult, "~/result", RESULT_QOS)
        self._archive = ReportArchive(node)
        self._batches = ReportBatches(node)
        self._direct = True  # a subscriber on ~/generation, as last looked at
        self._looked_at = float("-inf")

    def wait_for_subscribers(self, wanted: int, timeout: float, cancel: threading.Event) -> None:
        """Hold a run until the reports (``~/generation`` and ``~/generation_batch`` together)
        and ``~/result`` each have ``wanted`` matched subscriptions, or ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        while min(self._report_subscribers(), self._result.get_subscription_count()) < wanted:
            if time.monotonic() > deadline:
                self._node.get_logger().warning(f"starting with fewer than {wanted} subscribers")
                break
            if cancel.wait(0.02):
                break
        self._batches.look()  # batch from the run's first report if a recorder is there now
        self._look()

    def _report_subscribers(self) -> int:
        return self._generation.get_subscription_count() + self._batches.subscribers()

    def _look(self) -> None:
        self._looked_at = time.monotonic()
        self._direct = self._generation.get_subscription_count() > 0

    def report(self, report: GenerationReport) -> None:
        """Publish a report: into the archive, a batch (when wanted) and ``~/generation`` (when
        subscribed: a publish costs the run even without a reader)."""
        data = serialize_message(report)
        self._archive.add(report, data)
        if self._batches.wanted():
            self._guarded(lambda: self._batches.keep(report, data))
        if time.monotonic() - self._looked_at >= LOOK_SECONDS:
            self._look()
        if self._direct:
            self._guarded(lambda: self._generation.publish(data))

    def result(self, result: RunResult) -> None:
        """Publish a run's result after its last reports; it counts the reports published."""
        result.reports_published = self._archive.finish(result.run_id)
        self._guarded(self._batches.flush)
        self._guarded(lambda: self._result.publish(result))

    def _guarded(self, send: Callable[[], object]) -> None:
        """Call ``send``; its failure counts only while the node is not shutting down."""
        try:
            send()
        except Exception:
            if self._node.context.ok():
                raise
