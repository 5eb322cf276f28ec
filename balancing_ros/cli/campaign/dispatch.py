"""Sending a campaign's runs to optimiser nodes through their ``~/optimize`` action.

Every node gets one goal at a time and a new one as soon as its result is in, so all nodes stay
busy. A node that dies (its process exited, it left the ROS graph) or stops answering (no
feedback and no result for ``silence_timeout`` seconds) has its run re-sent to another node, once;
the seed is in the goal, so the re-sent run gives the same result.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import rclpy
from balancing_interfaces.action import Optimize
from rcl_interfaces.srv import GetParameters, SetParametersAtomically
from rclpy.action import ActionClient
from rclpy.action.graph import get_action_names_and_types
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python

from balancing_ros.cli.campaign.spec import CampaignRun
from balancing_ros.cli.campaign.table import Finished

OPTIMIZE_TYPE = "balancing_interfaces/action/Optimize"
ACTION = "optimize"
STATUS_FAILED = "failed"
#: How long a node may be missing from the graph before it counts as gone (s).
GRAPH_GRACE = 3.0
MAX_REJECTIONS = 5
#: Without names: how long the set of nodes found must stay the same before the campaign starts
#: (s); a node found later joins the running campaign.
DISCOVERY_SETTLE = 2.0


def goal_of(run: CampaignRun) -> Optimize.Goal:
    """The action goal of a campaign run."""
    c = run.config
    return Optimize.Goal(
        model=c.model,
        case_id=c.effective_case,
        algorithm=c.algorithm,
        population_size=c.population_size,
        generations=c.generations,
        max_evaluations=c.max_evaluations,
        seed=c.seed,
        weights=list(c.weights) if run.several_objectives else [],
        criterion=c.criterion if run.several_objectives else "",
        options=json.dumps(c.options, sort_keys=True) if c.options else "",
    )


@dataclass
class Attempt:
    run: CampaignRun
    number: int
    sent: float
    heard: float
    publish_every: int
    handle: Any | None = None  # the goal handle, once accepted
    rejected: bool = False
    result: Any | None = None  # the RunResult, once in


@dataclass
class Worker:
    """One optimiser node: its action client, its run, the parameters the campaign set on it."""

    name: str
    action: ActionClient
    set_client: Any
    get_client: Any
    publish_every: int = 1
    attempt: Attempt | None = None
    gone: str = ""
    available_at: float = 0.0
    last_seen: float = field(default_factory=time.monotonic)
    initial: dict[str, object] = field(default_factory=dict)
    current: dict[str, object] = field(default_factory=dict)


class Dispatcher:
    """Owns an rclpy context (spun in a background thread) and one Worker per optimiser node."""

    def __init__(
        self,
        silence_timeout: float = 60.0,
        call_timeout: float = 10.0,
        process_exit: Callable[[str], int | None] | None = None,
        note: Callable[[str], None] = print,
    ) -> None:
        self.note = note
        self.silence_timeout = silence_timeout
        self.call_timeout = call_timeout
        self.process_exit = process_exit
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(f"balancing_campaign_{os.getpid()}", context=self.context)
        self.workers: list[Worker] = []
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._spinner = threading.Thread(target=self._spin, daemon=True)
        self._spinner.start()
        self._last_graph = 0.0
        self._open = False  # connected without names: nodes that appear later join
        self._looked_for_new = 0.0
        self._joining: dict[str, Worker] = {}  # found late, their action server not ready yet
        self._wake = threading.Event()  # set by the executor when a goal or result arrives
        self._stopping = False

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.05)
            except Exception as exc:
                if not self.context.ok():
                    return  # shut down while spinning
                print(f"warning: {type(exc).__name__}: {exc}", file=sys.stderr)

    def close(self) -> None:
        for worker in self.workers:
            worker.action.destroy()
        self.context.try_shutdown()
        self._spinner.join(timeout=2.0)
        self._executor.shutdown()
        self.node.destroy_node()

    # Finding the nodes -------------------------------------------------------------------------

    def optimizers_in_graph(self) -> list[str]:
        """Every node serving an Optimize action named ``<node>/optimize``."""
        suffix = f"/{ACTION}"
        return sorted(
            name[: -len(suffix)]
            for name, types in get_action_names_and_types(self.node)
            if name.endswith(suffix) and OPTIMIZE_TYPE in types
        )

    def connect(
        self,
        names: list[str] | None,
        timeout: float,
        launch_failure: Callable[[], str] | None = None,
        stop: threading.Event | None = None,
    ) -> list[str]:
        """Wait for the named nodes (or any, until none new is found for DISCOVERY_SETTLE s: then
        nodes that appear later join the run); return them.

        Raises TimeoutError naming the nodes that did not appear, or saying why the launched
        nodes cannot come (``launch_failure()``, '' while they may).
        """
        deadline = time.monotonic() + timeout
        wanted = [n if n.startswith("/") else f"/{n}" for n in names] if names else None
        settle = 0.0
        seen: list[str] = []
        while True:
            found = self.optimizers_in_graph()
            if wanted is not None:
                ready = [n for n in wanted if n in found]
                if len(ready) == len(wanted) and self._add_all(wanted, deadline):
                    return wanted
            elif found:
                if found != seen:
                    settle, seen = time.monotonic() + DISCOVERY_SETTLE, found
                if time.monotonic() >= settle and self._add_all(found, deadline):
                    self._open = True
                    return found
            failure = launch_failure() if launch_failure else ""
            if stop is not None and stop.is_set():
                failure = "interrupted"
            if failure:
                raise TimeoutError(f"no optimiser nodes: {failure}")
            if time.monotonic() > deadline:
                missing = sorted(set(wanted or []) - set(found)) if wanted else []
                what = ", ".join(missing) if missing else "any node serving ~/optimize"
                raise TimeoutError(f"no optimiser node found within {timeout:g} s: {what}")
            time.sleep(0.1)

    def _add_all(self, names: list[str], deadline: float) -> bool:
        for name in names:
            if not any(w.name == name for w in self.workers):
                self.workers.append(self._worker(name))
        ready = all(w.action.server_is_ready() for w in self.workers)
        if not ready:
            return False
        for worker in self.workers:
            worker.publish_every = int(self._get(worker, "publish_every"))
        return True

    def _join_new(self) -> None:
        """Add the optimiser nodes that appeared in the graph since ``connect`` (without names)."""
        known = {w.name for w in self.workers}
        for name in self.optimizers_in_graph():
            if name in known:
                continue
            worker = self._joining.setdefault(name, self._worker(name))
            if not worker.action.server_is_ready():
                continue
            try:
                worker.publish_every = int(self._get(worker, "publish_every"))
            except TimeoutError:
                continue  # asked again at the next look
            del self._joining[name]
            self.workers.append(worker)
            self.note(f"{name} found: {len(self.workers)} optimiser nodes now")

    def _worker(self, name: str) -> Worker:
        return Worker(
            name=name,
            action=ActionClient(self.node, Optimize, f"{name}/{ACTION}"),
            set_client=self.node.create_client(
                SetParametersAtomically, f"{name}/set_parameters_atomically"
            ),
            get_client=self.node.create_client(GetParameters, f"{name}/get_parameters"),
        )

    # Parameter calls -----------------------------------------------------------------------------

    def _call(self, client: Any, request: Any) -> Any:
        if not client.wait_for_service(timeout_sec=self.call_timeout):
            raise TimeoutError(f"{client.srv_name} is not available")
        event = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _: event.set())
        if not event.wait(self.call_timeout):
            raise TimeoutError(f"no reply from {client.srv_name} within {self.call_timeout:g} s")
        return future.result()

    def _get(self, worker: Worker, name: str) -> Any:
        reply = self._call(worker.get_client, GetParameters.Request(names=[name]))
        return parameter_value_to_python(reply.values[0])

    def _apply_parameters(self, worker: Worker, wanted: Mapping[str, object]) -> str:
        """Set the run's node parameters, restore those an earlier run changed; '' or why not."""
        for name in wanted:
            if name not in worker.initial:
                worker.initial[name] = self._get(worker, name)
        target = {**worker.initial, **wanted}
        changes: dict[str, Any] = {
            n: v for n, v in target.items() if worker.current.get(n, worker.initial[n]) != v
        }
        if not changes:
            return ""
        request = SetParametersAtomically.Request(
            parameters=[Parameter(n, value=v).to_parameter_msg() for n, v in changes.items()]
        )
        reply = self._call(worker.set_client, request)
        if not reply.result.successful:
            return reply.result.reason
        worker.current.update(changes)
        if "publish_every" in changes:
            worker.publish_every = int(changes["publish_every"])
        return ""

    # Running ---------------------------------------------------------------------------------

    def run(
        self,
        runs: list[CampaignRun],
        on_finished: Callable[[Finished], None],
        stop: threading.Event,
        on_sent: Callable[[CampaignRun, str], None] | None = None,
        tick: Callable[[], None] | None = None,
    ) -> list[CampaignRun]:
        """Run every run on the workers until done or ``stop`` is set; return the runs not done.

        ``on_finished`` gets each run's end (succeeded, failed or cancelled by its node),
        ``on_sent`` each goal sent (run, node), ``tick`` is called about every 20 ms.
        """
        queue = deque((run, 1) for run in runs)
        rejections: dict[int, int] = {}
        first_node: dict[int, str] = {}
        while (queue or self._busy()) and not stop.is_set():
            now = time.monotonic()
            if self._open and now - self._looked_for_new > 0.5:
                self._looked_for_new = now
                self._join_new()
            for worker in self._check_health(now):
                attempt = worker.attempt
                worker.attempt = None
                label = (
                    f": re-sending {attempt.run.label}" if attempt and attempt.number == 1 else ""
                )
                self.note(f"{worker.name} {worker.gone}{label}")
                if attempt is None:
                    continue
                self._cancel(attempt)
                if attempt.number == 1:
                    first_node[attempt.run.index] = worker.name
                    queue.appendleft((attempt.run, 2))
                else:
                    on_finished(Finished(
                        attempt.run, STATUS_FAILED,
                        f"{worker.name} {worker.gone}; the run had been re-sent from "
                        f"{first_node.get(attempt.run.index, 'another node')} already",
                        worker.name, attempt.number, attempt.publish_every,
                    ))  # fmt: skip
            alive = [w for w in self.workers if not w.gone]
            if not alive:
                for run, number in queue:
                    on_finished(Finished(run, STATUS_FAILED, "no optimiser node left", "", number))
                queue.clear()
                break
            for worker in alive:
                if worker.attempt is None and queue and now >= worker.available_at:
                    run, number = queue.popleft()
                    failure = self._send(worker, run, number, now)
                    if failure and worker.gone:  # the goal was not sent: another node takes it
                        self.note(f"{worker.name} {worker.gone}")
                        queue.appendleft((run, number))
                    elif failure:
                        on_finished(Finished(run, STATUS_FAILED, failure, worker.name, number))
                    elif on_sent is not None:
                        on_sent(run, worker.name)
            for worker in alive:
                attempt = worker.attempt
                if attempt is None:
                    continue
                outcome = self._poll(worker, attempt)
                if outcome is None:
                    continue
                worker.attempt = None
                if outcome == "rejected":
                    count = rejections[attempt.run.index] = rejections.get(attempt.run.index, 0) + 1
                    worker.available_at = time.monotonic() + 1.0
                    if count < MAX_REJECTIONS:
                        queue.appendleft((attempt.run, attempt.number))
                        continue
                    outcome = Finished(
                        attempt.run, STATUS_FAILED,
                        f"goal rejected {count} times (by {worker.name} last): invalid for the "
                        "node's settings, or the node is busy with another client's run",
                        worker.name, attempt.number, attempt.publish_every,
                    )  # fmt: skip
                assert isinstance(outcome, Finished)
                on_finished(outcome)
            if tick is not None:
                tick()
            self._wake.wait(0.02)
            self._wake.clear()
        left = [run for run, _ in queue] + [w.attempt.run for w in self.workers if w.attempt]
        return left

    def _busy(self) -> bool:
        return any(w.attempt is not None for w in self.workers)

    def _send(self, worker: Worker, run: CampaignRun, number: int, now: float) -> str:
        """Set the run's node parameters and send its goal; '' or why the run failed."""
        try:
            refused = self._apply_parameters(worker, run.parameters)
        except TimeoutError as exc:
            worker.gone = f"stopped answering ({exc})"
            return f"{worker.name} {worker.gone}"
        if refused:
            return f"{worker.name} refused the run's parameters: {refused}"
        attempt = Attempt(run, number, now, now, worker.publish_every)
        worker.attempt = attempt
        self._executor.create_task(self._send_goal, worker, attempt)
        return ""

    # The action calls run in the executor's thread: rclpy's ActionClient is not thread-safe (a
    # reply that comes before the request is registered from another thread is dropped).

    def _send_goal(self, worker: Worker, attempt: Attempt) -> None:
        def heard(_: Any) -> None:
            attempt.heard = time.monotonic()

        future = worker.action.send_goal_async(goal_of(attempt.run), feedback_callback=heard)
        future.add_done_callback(lambda done: self._on_goal_response(attempt, done))

    def _on_goal_response(self, attempt: Attempt, future: Any) -> None:
        handle = future.result()
        if handle is None or not handle.accepted:
            attempt.rejected = True
        else:
            attempt.handle = handle
            attempt.heard = time.monotonic()
            handle.get_result_async().add_done_callback(lambda done: self._on_result(attempt, done))
            if self._stopping:
                handle.cancel_goal_async()
        self._wake.set()

    def _on_result(self, attempt: Attempt, future: Any) -> None:
        attempt.result = future.result().result.result
        self._wake.set()

    def _poll(self, worker: Worker, attempt: Attempt) -> Finished | str | None:
        """The attempt's end once its result is in, 'rejected', or None while it runs."""
        if attempt.rejected:
            return "rejected"
        result = attempt.result
        if result is None:
            return None
        if not result.run_id and "run is going" in result.message:
            return "rejected"  # accepted, then found the node busy with another client's run
        return Finished(
            attempt.run, result.status or STATUS_FAILED, result.message, worker.name,
            attempt.number, attempt.publish_every, result,
        )  # fmt: skip

    def _cancel(self, attempt: Attempt) -> None:
        if attempt.handle is not None:
            self._executor.create_task(attempt.handle.cancel_goal_async)

    def _check_health(self, now: float) -> list[Worker]:
        """Workers found gone just now (process exited, left the graph, stopped answering)."""
        names: set[str] | None = None
        if now - self._last_graph > 0.5:
            self._last_graph = now
            names = set(self.node.get_fully_qualified_node_names())
        gone = []
        for worker in self.workers:
            if worker.gone:
                continue
            code = self.process_exit(worker.name) if self.process_exit else None
            if code is not None:
                worker.gone = f"exited with {code}"
            elif names is not None and worker.name in names:
                worker.last_seen = now
            elif names is not None and now - worker.last_seen > GRAPH_GRACE:
                worker.gone = "left the ROS graph"
            elif worker.attempt and now - worker.attempt.heard > self.silence_timeout:
                worker.gone = f"stopped answering (nothing for {self.silence_timeout:g} s)"
            if worker.gone:
                gone.append(worker)
        return gone

    def interrupt(self, timeout: float) -> None:
        """Cancel the goals still running and wait (up to timeout) for their nodes to end them."""
        self._stopping = True
        for worker in self.workers:
            if worker.attempt is not None:
                self._cancel(worker.attempt)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self._check_health(time.monotonic())
            pending = [
                w for w in self.workers
                if w.attempt is not None and not w.gone
                and not w.attempt.rejected and w.attempt.result is None
            ]  # fmt: skip
            if not pending:
                return
            self._wake.wait(0.05)
            self._wake.clear()
