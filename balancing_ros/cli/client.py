"""A client of the optimiser node for scripts: set parameters, start a run, wait for its result.

It owns its rclpy context and spins in a background thread, so a script can use it with plain
blocking calls. While waiting for a result it watches the optimiser: when the optimiser's node
leaves the graph, or its result publisher stops asserting its liveliness (a killed process
says nothing to DDS), for GONE_AFTER seconds, ``wait_result`` raises OptimizerGone.
"""

from __future__ import annotations

import os
import queue
import re
import threading
import time
from collections.abc import Callable
from typing import Any

import rclpy
from balancing_interfaces.msg import GenerationReport, RunResult
from rcl_interfaces.srv import GetParameters, SetParametersAtomically
from rclpy.context import Context
from rclpy.event_handler import QoSLivelinessChangedInfo, SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from std_srvs.srv import Trigger

from balancing_ros.nodes.qos import GENERATION_QOS, RESULT_QOS, watching

LIVELINESS_WATCH = 2.0  # seconds without a liveliness assertion before a publisher counts as lost
GONE_AFTER = 2.0  # seconds the optimiser must stay lost or off the graph before it counts as gone
GRAPH_CHECK_EVERY = 0.25  # seconds between looks at the graph while waiting
RUN_GOING = re.compile(r"a run is going \(([^)]+)\)")  # ~/start's refusal (nodes/accepted_run.py)


class OptimizerGone(RuntimeError):
    """The optimiser a client waits on left the graph or lost its liveliness."""


class OptimizerClient:
    """Blocking calls to an optimiser node (default ``/balancing_optimizer``)."""

    def __init__(self, optimizer: str = "/balancing_optimizer", call_timeout: float = 10.0) -> None:
        self.optimizer = optimizer.rstrip("/")
        self.call_timeout = call_timeout
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(f"balancing_client_{os.getpid()}", context=self.context)
        self.reports: queue.Queue[GenerationReport] = queue.Queue()
        self.results: queue.Queue[RunResult] = queue.Queue()
        self.node.create_subscription(
            GenerationReport, f"{self.optimizer}/generation", self.reports.put, GENERATION_QOS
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
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._spinner = threading.Thread(target=self._spin, daemon=True)
        self._spinner.start()

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.05)
            except Exception:  # the context was shut down while spinning
                return

    def close(self) -> None:
        self.context.try_shutdown()
        self._spinner.join(timeout=2.0)
        self._executor.shutdown()
        self.node.destroy_node()

    def __enter__(self) -> OptimizerClient:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def _on_liveliness(self, info: QoSLivelinessChangedInfo) -> None:
        self._alive_publishers = info.alive_count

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
        """Wait for the optimiser's services and node; False on timeout, on ``stop`` or when a
        launched process died."""
        deadline = time.monotonic() + timeout
        clients = (self._start, self._cancel, self._set, self._get)
        while time.monotonic() < deadline:
            if all(c.service_is_ready() for c in clients) and self.optimizer_nodes() > 0:
                return True
            if system is not None and system.failed():
                return False
            if stop is not None and stop.is_set():
                return False
            time.sleep(0.05)
        return False

    def _call(self, client: Any, request: Any) -> Any:
        event = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _: event.set())
        if not event.wait(self.call_timeout):
            raise TimeoutError(f"no reply from {client.srv_name} within {self.call_timeout} s")
        return future.result()

    def set_parameters(self, values: dict[str, object]) -> str:
        """Set the optimiser's parameters together; return '' or the reason of the refusal."""
        request = SetParametersAtomically.Request(
            parameters=[Parameter(n, value=v).to_parameter_msg() for n, v in values.items()]
        )
        reply = self._call(self._set, request)
        return "" if reply.result.successful else reply.result.reason

    def get_parameter(self, name: str) -> Any:
        reply = self._call(self._get, GetParameters.Request(names=[name]))
        return parameter_value_to_python(reply.values[0])

    def start(self, tries: int = 3) -> tuple[bool, str]:
        """Trigger ``~/start``: (True, run_id) or (False, reason).

        DDS can lose a reply while the service's reply path is still being discovered, so a
        request without a reply within ``call_timeout`` is sent again, up to ``tries`` times.
        A retry refused because a run is going takes that run as the one the first request
        started. TimeoutError when no try got a reply.
        """
        for attempt in range(tries):
            event = threading.Event()
            future = self._start.call_async(Trigger.Request())
            future.add_done_callback(lambda _, done=event: done.set())
            if event.wait(self.call_timeout):
                reply = future.result()
                going = RUN_GOING.match(reply.message)
                if attempt > 0 and not reply.success and going:
                    return True, going[1]
                return reply.success, reply.message
            self._start.remove_pending_request(future)
        raise TimeoutError(
            f"no reply from {self._start.srv_name} in {tries} tries of {self.call_timeout} s"
        )

    def cancel(self) -> tuple[bool, str]:
        reply = self._call(self._cancel, Trigger.Request())
        return reply.success, reply.message

    def wait_result(
        self,
        run_id: str,
        timeout: float,
        on_report: Callable[[GenerationReport], None] | None = None,
        stop: threading.Event | None = None,
    ) -> RunResult | None:
        """Wait for the RunResult of a run, passing its generation reports to on_report.

        Only messages of ``run_id`` count. The two topics arrive independently: after the
        result, the reports up to the one of the result's last generation are still passed on
        (for at most 2 s). None after ``timeout`` or once ``stop`` is set; OptimizerGone when
        the optimiser disappears meanwhile.
        """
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
            try:
                report = self.reports.get_nowait()
            except queue.Empty:
                report = None
            if report is not None:
                if report.run_id == run_id:
                    last_seen = max(last_seen, report.generation)
                    if on_report is not None:
                        on_report(report)
                continue
            if result is not None:
                if last_seen >= result.generations or time.monotonic() > drain_deadline:
                    return result
                time.sleep(0.01)
                continue
            try:
                candidate = self.results.get(timeout=0.02)
            except queue.Empty:
                continue
            if candidate.run_id == run_id:
                result = candidate
                drain_deadline = min(deadline, time.monotonic() + 2.0)
        return result
