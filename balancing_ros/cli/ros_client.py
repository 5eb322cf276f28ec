"""One rclpy context and node for the command-line clients, and the goals they send.

``RosClient`` owns an rclpy context and a node that one executor spins in a background thread,
so callers use plain blocking calls. ``send_goal`` sends an ``~/optimize`` goal from that
thread (rclpy's ActionClient is not thread-safe) and returns its ``GoalRun``, which the
executor's callbacks fill (acceptance, feedback reports, result). Refusals are read from
``RunResult.error_code`` (``refusal``), never from the message.
"""

from __future__ import annotations

import os
import queue
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

import rclpy
from balancing_interfaces.action import Optimize
from balancing_interfaces.msg import GenerationReport, RunResult
from rcl_interfaces.srv import GetParameters
from rclpy.action import ActionClient
from rclpy.action.graph import get_action_names_and_types
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import parameter_value_to_python

from balancing_ros.service.refusals import ErrorCode

OPTIMIZE_TYPE = "balancing_interfaces/action/Optimize"
ACTION = "optimize"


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
        self.cancel_code: int | None = None  # the return code of the reply to a cancel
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

    def on_cancel_reply(self, future: Any) -> None:
        reply = future.result()
        if reply is not None:
            self.cancel_code = int(reply.return_code)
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
        """Ask the node to cancel a goal's run (nothing when the goal was not accepted); the
        reply's return code goes to ``run.cancel_code``."""
        handle = run.handle
        if handle is None:
            return

        def cancel() -> None:
            handle.cancel_goal_async().add_done_callback(run.on_cancel_reply)

        self._executor.create_task(cancel)
