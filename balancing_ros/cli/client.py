"""A client of the optimiser node for scripts: set parameters, start a run, wait for its result.

It owns its rclpy context and spins in a background thread, so a script can use it with plain
blocking calls.
"""

from __future__ import annotations

import os
import queue
import threading
import time
from collections.abc import Callable

import rclpy
from balancing_interfaces.msg import GenerationReport, RunResult
from rcl_interfaces.srv import GetParameters, SetParametersAtomically
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from std_srvs.srv import Trigger

from balancing_ros.nodes.qos import GENERATION_QOS, RESULT_QOS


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
        self.node.create_subscription(
            RunResult, f"{self.optimizer}/result", self.results.put, RESULT_QOS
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

    def wait_ready(self, timeout: float, system: object | None = None) -> bool:
        """Wait for the optimiser's services; False on timeout or when a launched process died."""
        deadline = time.monotonic() + timeout
        clients = (self._start, self._cancel, self._set, self._get)
        while time.monotonic() < deadline:
            if all(c.service_is_ready() for c in clients):
                return True
            if system is not None and system.failed():
                return False
            time.sleep(0.05)
        return False

    def _call(self, client: object, request: object) -> object:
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

    def get_parameter(self, name: str) -> object:
        reply = self._call(self._get, GetParameters.Request(names=[name]))
        return parameter_value_to_python(reply.values[0])

    def start(self) -> tuple[bool, str]:
        """Trigger ``~/start``: (True, run_id) or (False, reason)."""
        reply = self._call(self._start, Trigger.Request())
        return reply.success, reply.message

    def cancel(self) -> tuple[bool, str]:
        reply = self._call(self._cancel, Trigger.Request())
        return reply.success, reply.message

    def wait_result(
        self,
        run_id: str,
        timeout: float,
        on_report: Callable[[GenerationReport], None] | None = None,
    ) -> RunResult | None:
        """Wait for the RunResult of a run, passing its generation reports to on_report.

        The two topics arrive independently: after the result, the reports up to the one of
        the result's last generation are still passed on (for at most 2 s).
        """
        deadline = drain_deadline = time.monotonic() + timeout
        last_seen = -1
        result = None
        while time.monotonic() < deadline:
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
