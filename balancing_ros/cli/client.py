"""The client of one optimiser node, for balancing-run and scripts (balancing-campaign drives
several through the same ``RosClient``, balancing_ros.cli.ros_client).

``OptimizerClient`` is a ``RosClient`` for one named optimiser: waiting for it, following a
goal to its result, cancelling it, and the ``~/start`` and ``~/cancel`` services. While it
follows a run it watches the optimiser: when the optimiser's node leaves the graph, or its
result publisher stops asserting its liveliness (a killed process says nothing to DDS), for
GONE_AFTER seconds, it raises OptimizerGone.

Refusals are read from ``RunResult.error_code`` (``refusal``), never from the message.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from typing import Any

from balancing_interfaces.action import Optimize
from balancing_interfaces.msg import GenerationReport, RunResult
from rcl_interfaces.srv import GetParameters, SetParametersAtomically
from rclpy.event_handler import QoSLivelinessChangedInfo, SubscriptionEventCallbacks
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from balancing_ros.cli.ros_client import ACTION, GoalRun, RosClient, refusal
from balancing_ros.nodes.qos import GENERATION_QOS, RESULT_QOS, watching

__all__ = ["GONE_AFTER", "GoalRun", "OptimizerClient", "OptimizerGone", "RosClient", "refusal"]

LIVELINESS_WATCH = 2.0  # seconds without a liveliness assertion before a publisher counts as lost
GONE_AFTER = 2.0  # seconds the optimiser must stay lost or off the graph before it counts as gone
GRAPH_CHECK_EVERY = 0.25  # seconds between looks at the graph while waiting
DRAIN = 2.0  # seconds to wait after a result for the reports up to its last generation


class OptimizerGone(RuntimeError):
    """The optimiser a client waits on left the graph or lost its liveliness."""


class OptimizerClient(RosClient):
    """Blocking calls to one optimiser node (default ``/balancing_optimizer``)."""

    def __init__(self, optimizer: str = "/balancing_optimizer", call_timeout: float = 10.0) -> None:
        super().__init__("balancing_client", call_timeout)
        self.optimizer = optimizer.rstrip("/")
        self.reports: queue.Queue[GenerationReport] = queue.Queue()
        self.results: queue.Queue[RunResult] = queue.Queue()
        self._last_report: tuple[float, str] | None = None  # (monotonic s, run id)
        self.node.create_subscription(
            GenerationReport, f"{self.optimizer}/generation", self._on_report, GENERATION_QOS
        )
        self._alive_publishers: int | None = None  # None until the first liveliness event
        self._absent_since: float | None = None
        self.node.create_subscription(
            RunResult,
            f"{self.optimizer}/result",
            self.results.put,
            watching(RESULT_QOS, LIVELINESS_WATCH),
            event_callbacks=SubscriptionEventCallbacks(liveliness=self._on_liveliness),
        )
        self._start = self.node.create_client(Trigger, f"{self.optimizer}/start")
        self._cancel = self.node.create_client(Trigger, f"{self.optimizer}/cancel")
        self._set = self.node.create_client(
            SetParametersAtomically, f"{self.optimizer}/set_parameters_atomically"
        )
        self._get = self.node.create_client(GetParameters, f"{self.optimizer}/get_parameters")
        self._getters[self.optimizer] = self._get

    def __enter__(self) -> OptimizerClient:
        return self

    def _on_report(self, report: GenerationReport) -> None:
        self._last_report = (time.monotonic(), report.run_id)
        self.reports.put(report)

    def _on_liveliness(self, info: QoSLivelinessChangedInfo) -> None:
        self._alive_publishers = info.alive_count

    # The optimiser on the graph ----------------------------------------------------------------

    def optimizer_nodes(self) -> int:
        """How many nodes of the optimiser's name this client sees on the graph."""
        namespace, _, name = self.optimizer.rpartition("/")
        wanted = (name, namespace or "/")
        return sum(1 for n in self.node.get_node_names_and_namespaces() if n == wanted)

    def settled_optimizer_nodes(self, quiet: float = 0.5, limit: float = 3.0) -> int:
        """The optimiser count once it has not changed for ``quiet`` seconds (at most ``limit``).

        Participants are discovered one by one: a second optimiser of the same name may show
        up a moment after the first.
        """
        end = time.monotonic() + limit
        count = self.optimizer_nodes()
        since = time.monotonic()
        while time.monotonic() - since < quiet and time.monotonic() < end:
            time.sleep(0.02)
            now = self.optimizer_nodes()
            if now != count:
                count, since = now, time.monotonic()
        return count

    def absence(self) -> str:
        """Why the optimiser seems gone right now ('' while it is there)."""
        if self._alive_publishers == 0:
            return f"its liveliness was lost (no sign of life within {LIVELINESS_WATCH:g} s)"
        if self.optimizer_nodes() == 0:
            return "its node left the ROS graph"
        return ""

    def check_present(self) -> None:
        """Raise OptimizerGone when the optimiser has been absent for GONE_AFTER seconds."""
        reason = self.absence()
        now = time.monotonic()
        if not reason:
            self._absent_since = None
            return
        if self._absent_since is None:
            self._absent_since = now
        if now - self._absent_since >= GONE_AFTER:
            raise OptimizerGone(f"the optimiser {self.optimizer} is gone: {reason}")

    def wait_ready(
        self,
        timeout: float,
        system: Any | None = None,
        stop: threading.Event | None = None,
    ) -> bool:
        """Wait for the optimiser's action, services and node; False on timeout, on ``stop`` or
        when a launched process died."""
        deadline = time.monotonic() + timeout
        clients = (self._start, self._cancel, self._set, self._get)
        while time.monotonic() < deadline:
            if (
                all(c.service_is_ready() for c in clients)
                and self.action_ready(self.optimizer)
                and self.optimizer_nodes() > 0
            ):
                return True
            if system is not None and system.failed():
                return False
            if stop is not None and stop.is_set():
                return False
            time.sleep(0.05)
        return False

    # Parameters --------------------------------------------------------------------------------

    def set_parameters(self, values: dict[str, object]) -> str:
        """Set the optimiser's parameters together; return '' or the reason of the refusal."""
        request = SetParametersAtomically.Request(
            parameters=[Parameter(n, value=v).to_parameter_msg() for n, v in values.items()]
        )
        reply = self.call(self._set, request)
        return "" if reply.result.successful else reply.result.reason

    def get_parameter(self, name: str) -> Any:
        return self.get_parameters(self.optimizer, [name])[name]

    # A run through the action ------------------------------------------------------------------

    def run_goal(self, goal: Optimize.Goal) -> GoalRun:
        """Send a goal; TimeoutError when the node does not answer within ``call_timeout``."""
        run = self.send_goal(self.optimizer, goal)
        if not run.answered.wait(self.call_timeout):
            raise TimeoutError(
                f"no answer from {self.optimizer}/{ACTION} to a goal within {self.call_timeout:g} s"
            )
        return run

    def follow(
        self,
        run: GoalRun,
        timeout: float,
        on_report: Callable[[GenerationReport], None] | None = None,
        stop: threading.Event | None = None,
    ) -> RunResult | None:
        """Wait for a goal's result, passing its feedback reports to ``on_report``.

        The result and the feedback arrive independently: after the result, the reports up
        to the result's last generation are still passed on (for at most DRAIN s). None after
        ``timeout`` or once ``stop`` is set; OptimizerGone when the optimiser disappears.
        """

        def next_report() -> GenerationReport | None:
            try:
                return run.reports.get_nowait()
            except queue.Empty:
                return None

        def result() -> RunResult | None:
            if run.result is None:
                self.changed.wait(0.02)
                self.changed.clear()
            return run.result

        return self._follow(timeout, next_report, result, on_report, stop)

    def _follow(
        self,
        timeout: float,
        next_report: Callable[[], GenerationReport | None],
        result_of: Callable[[], RunResult | None],
        on_report: Callable[[GenerationReport], None] | None,
        stop: threading.Event | None,
    ) -> RunResult | None:
        deadline = drain_deadline = time.monotonic() + timeout
        next_check = time.monotonic() + GRAPH_CHECK_EVERY
        self._absent_since = None
        last_seen = -1
        result = None
        while time.monotonic() < deadline:
            if stop is not None and stop.is_set() and result is None:
                return None
            if result is None and time.monotonic() >= next_check:
                self.check_present()
                next_check = time.monotonic() + GRAPH_CHECK_EVERY
            report = next_report()
            if report is not None:
                last_seen = max(last_seen, report.generation)
                if on_report is not None:
                    on_report(report)
                continue
            if result is not None:
                if last_seen >= result.generations or time.monotonic() > drain_deadline:
                    return result
                time.sleep(0.01)
                continue
            result = result_of()
            if result is not None:
                drain_deadline = min(deadline, time.monotonic() + DRAIN)
        return result

    # A run through ~/start ---------------------------------------------------------------------

    def start(self, tries: int = 3) -> tuple[bool, str]:
        """Trigger ``~/start``: (True, run_id) or (False, reason).

        DDS can lose a reply while the service's reply path is still being discovered, so a
        request without a reply within ``call_timeout`` is sent again, up to ``tries`` times.
        A retry that is refused takes the run whose reports arrive meanwhile (the node runs one
        at a time) as the one the first request started. TimeoutError when no try got a reply.
        """
        first = time.monotonic()
        for attempt in range(tries):
            event = threading.Event()
            future = self._start.call_async(Trigger.Request())
            future.add_done_callback(lambda _, done=event: done.set())
            if event.wait(self.call_timeout):
                reply = future.result()
                if attempt > 0 and not reply.success:
                    going = self._live_run(first, time.monotonic() + self.call_timeout)
                    if going:
                        return True, going
                return reply.success, reply.message
            self._start.remove_pending_request(future)
        raise TimeoutError(
            f"no reply from {self._start.srv_name} in {tries} tries of {self.call_timeout:g} s"
        )

    def _live_run(self, since: float, until: float) -> str:
        """The run id of a report received after ``since`` (waits until ``until``; '' if none)."""
        while True:
            last = self._last_report
            if last is not None and last[0] >= since:
                return last[1]
            if time.monotonic() >= until:
                return ""
            time.sleep(0.02)

    def cancel(self) -> tuple[bool, str]:
        reply = self.call(self._cancel, Trigger.Request())
        return reply.success, reply.message

    def wait_result(
        self,
        run_id: str,
        timeout: float,
        on_report: Callable[[GenerationReport], None] | None = None,
        stop: threading.Event | None = None,
    ) -> RunResult | None:
        """Wait for the RunResult of a run on ``~/result``, passing its reports on
        ``~/generation`` to ``on_report``; only messages of ``run_id`` count (else as
        ``follow``)."""

        def next_report() -> GenerationReport | None:
            while True:
                try:
                    report = self.reports.get_nowait()
                except queue.Empty:
                    return None
                if report.run_id == run_id:
                    return report

        def result() -> RunResult | None:
            try:
                candidate = self.results.get(timeout=0.02)
            except queue.Empty:
                return None
            return candidate if candidate.run_id == run_id else None

        return self._follow(timeout, next_report, result, on_report, stop)
