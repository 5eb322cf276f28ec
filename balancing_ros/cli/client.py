"""The ROS client of the optimiser nodes, for balancing-run, balancing-campaign and scripts.

``RosClient`` owns an rclpy context and a node that one executor spins in a background thread,
so callers use plain blocking calls. ``send_goal`` sends an ``~/optimize`` goal from that
thread (rclpy's ActionClient is not thread-safe) and returns its ``GoalRun``, which the
executor's callbacks fill (acceptance, feedback reports, result).

``OptimizerClient`` adds one named optimiser: waiting for it, following a goal to its result,
cancelling it, and the ``~/start`` and ``~/cancel`` services. While it follows a run it watches
the optimiser: when the optimiser's node leaves the graph, or its result publisher stops
asserting its liveliness (a killed process says nothing to DDS), for GONE_AFTER seconds, it
raises OptimizerGone.

Refusals are read from ``RunResult.error_code`` (``refusal``), never from the message.
"""

from __future__ import annotations

import os
import queue
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from balancing_interfaces.action import Optimize
from balancing_interfaces.msg import GenerationReport, RunResult
from rcl_interfaces.srv import GetParameters, SetParametersAtomically
from rclpy.action import ActionClient
from rclpy.action.graph import get_action_names_and_types
from rclpy.context import Context
from rclpy.event_handler import QoSLivelinessChangedInfo, SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from std_srvs.srv import Trigger

from balancing_ros.nodes.qos import GENERATION_QOS, RESULT_QOS, watching
from balancing_ros.service.refusals import ErrorCode

OPTIMIZE_TYPE = "balancing_interfaces/action/Optimize"
ACTION = "optimize"
LIVELINESS_WATCH = 2.0  # seconds without a liveliness assertion before a publisher counts as lost
GONE_AFTER = 2.0  # seconds the optimiser must stay lost or off the graph before it counts as gone
GRAPH_CHECK_EVERY = 0.25  # seconds between looks at the graph while waiting
DRAIN = 2.0  # seconds to wait after a result for the reports up to its last generation


class OptimizerGone(RuntimeError):
    """The optimiser a client waits on left the graph or lost its liveliness."""


def refusal(result: RunResult) -> ErrorCode:
    """Why the node refused to run a goal (NONE when it ran it, even to a failure)."""
    code = ErrorCode(result.error_code)
    return ErrorCode.NONE if code is ErrorCode.RUN_FAILED else code


class GoalRun:
    """One goal sent to an optimiser's ``~/optimize``, as the executor's callbacks fill it.

    ``heard``: when the node last answered (acceptance or feedback), monotonic seconds;
    ``run_id``: from the first feedback or the result ('' until then).
    """

    def __init__(self, optimizer: str, goal: Optimize.Goal, wake: threading.Event) -> None:
        self.optimizer, self.goal = optimizer, goal
        self.sent = self.heard = time.monotonic()
        self.answered = threading.Event()  # accepted or rejected
        self.handle: Any | None = None  # the goal handle, once accepted
        self.rejected = False  # the server did not accept the goal
        self.result: RunResult | None = None
        self.run_id = ""
        self.reports: queue.Queue[GenerationReport] = queue.Queue()
        self._wake = wake

    def on_feedback(self, message: Any) -> None:
        report = message.feedback.report
        self.heard = time.monotonic()
        self.run_id = self.run_id or report.run_id
        self.reports.put(report)
        self._wake.set()

    def on_response(self, future: Any) -> None:
        handle = future.result()
        if handle is None or not handle.accepted:
            self.rejected = True
        else:
            self.handle = handle
            self.heard = time.monotonic()
            handle.get_result_async().add_done_callback(self.on_result)
        self.answered.set()
        self._wake.set()

    def on_result(self, future: Any) -> None:
        result = future.result().result.result
        self.run_id = self.run_id or result.run_id
        self.result = result
        self._wake.set()


class RosClient:
    """An rclpy context and node, spun by one executor in a background thread."""

    def __init__(self, name: str = "balancing_client", call_timeout: float = 10.0) -> None:
        self.call_timeout = call_timeout
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(f"{name}_{os.getpid()}", context=self.context)
        self.changed = threading.Event()  # set by every goal callback
        self._actions: dict[str, ActionClient] = {}
        self._getters: dict[str, Any] = {}
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._spinner = threading.Thread(target=self._spin, daemon=True)
        self._spinner.start()

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.05)
            except Exception as exc:
                if not self.context.ok():
                    return  # shut down while spinning
                print(f"warning: {type(exc).__name__}: {exc}", file=sys.stderr)

    def close(self) -> None:
        for action in self._actions.values():
            action.destroy()
        self.context.try_shutdown()
        self._spinner.join(timeout=2.0)
        self._executor.shutdown()
        self.node.destroy_node()

    def __enter__(self) -> RosClient:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def call(self, client: Any, request: Any) -> Any:
        """A service call's reply; TimeoutError after ``call_timeout`` seconds without one."""
        event = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _: event.set())
        if not event.wait(self.call_timeout):
            client.remove_pending_request(future)
            raise TimeoutError(f"no reply from {client.srv_name} within {self.call_timeout:g} s")
        return future.result()

    def node_names(self) -> set[str]:
        """The fully qualified names of the nodes on the graph."""
        return set(self.node.get_fully_qualified_node_names())

    def optimizers_in_graph(self) -> list[str]:
        """Every node serving an Optimize action named ``<node>/optimize``."""
        suffix = f"/{ACTION}"
        return sorted(
            name[: -len(suffix)]
            for name, types in get_action_names_and_types(self.node)
            if name.endswith(suffix) and OPTIMIZE_TYPE in types
        )

    def action(self, optimizer: str) -> ActionClient:
        """The ``~/optimize`` action client of a node (made on first use)."""
        if optimizer not in self._actions:
            self._actions[optimizer] = ActionClient(self.node, Optimize, f"{optimizer}/{ACTION}")
        return self._actions[optimizer]

    def action_ready(self, optimizer: str) -> bool:
        return bool(self.action(optimizer).server_is_ready())

    def get_parameters(self, optimizer: str, names: Sequence[str]) -> dict[str, Any]:
        """A node's parameter values by name (None for one it does not have)."""
        if optimizer not in self._getters:
            self._getters[optimizer] = self.node.create_client(
                GetParameters, f"{optimizer}/get_parameters"
            )
        getter = self._getters[optimizer]
        if not getter.wait_for_service(timeout_sec=self.call_timeout):
            raise TimeoutError(f"{getter.srv_name} is not available")
        reply = self.call(getter, GetParameters.Request(names=list(names)))
        return {n: parameter_value_to_python(v) for n, v in zip(names, reply.values, strict=True)}

    def send_goal(self, optimizer: str, goal: Optimize.Goal) -> GoalRun:
        """Send a goal to a node's ``~/optimize`` (from the executor's thread)."""
        run = GoalRun(optimizer, goal, self.changed)
        action = self.action(optimizer)

        def send() -> None:
            future = action.send_goal_async(goal, feedback_callback=run.on_feedback)
            future.add_done_callback(run.on_response)

        self._executor.create_task(send)
        return run

    def cancel_goal(self, run: GoalRun) -> None:
        """Ask the node to cancel a goal's run (nothing when the goal was not accepted)."""
        if run.handle is not None:
            self._executor.create_task(run.handle.cancel_goal_async)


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
