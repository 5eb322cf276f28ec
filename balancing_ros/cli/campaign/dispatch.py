"""Sending a campaign's runs to optimiser nodes through their ``~/optimize`` action.

Every node gets one goal at a time and a new one as soon as its result is in, so all nodes stay
busy. A goal carries its run's whole configuration, node parameters included (the goal's
``parameters``): the campaign never sets a node's parameters. A node that dies (its process
exited, it left the ROS graph) or stops answering (no feedback and no result for
``silence_timeout`` seconds) has its run re-sent to another node, once; the seed is in the goal,
so the re-sent run gives the same result. A node lost that way whose process is not known to
have exited (its network may have failed) is watched: once it is back, its abandoned goal is
cancelled and it takes runs again when that goal has ended (``absence.py``); the abandoned
run's result never becomes a row. A goal the node refuses as busy (``ERROR_BUSY``: a run of
another client holds it) is sent again later.
"""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from balancing_interfaces.action import Optimize

from balancing_ros.cli.campaign.absence import Absence
from balancing_ros.cli.campaign.spec import CampaignRun
from balancing_ros.cli.campaign.table import Finished
from balancing_ros.cli.ros_client import GoalRun, RosClient, refusal
from balancing_ros.service.refusals import ErrorCode

STATUS_FAILED = "failed"
#: Least seconds between two feedback messages of a campaign's goal (each costs the run's node a
#: DDS sample to this process; the node's default is 0.1 s).
FEEDBACK_PERIOD = 1.0
#: How long a node may be missing from the graph before it counts as gone (s).
GRAPH_GRACE = 3.0
GONE_FROM_GRAPH = "left the ROS graph"
MAX_REJECTIONS = 5
#: Without names: how long the set of nodes found must stay the same before the campaign starts
#: (s); a node found later joins the running campaign.
DISCOVERY_SETTLE = 2.0


def goal_of(run: CampaignRun) -> Optimize.Goal:
    """The action goal of a campaign run: its whole configuration, and FEEDBACK_PERIOD unless
    the run gives a feedback_period (the campaign needs feedback only as a sign of life)."""
    c = run.config
    parameters = {"feedback_period": FEEDBACK_PERIOD, **run.parameters}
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
        parameters=json.dumps(parameters, sort_keys=True),
    )


@dataclass
class Attempt:
    """One sending of a run to a node."""

    run: CampaignRun
    number: int
    goal: GoalRun
    publish_every: int
    cancelled: bool = False


@dataclass
class Worker:
    """One optimiser node and the run it has."""

    name: str
    publish_every: int = 1
    attempt: Attempt | None = None
    gone: str = ""
    available_at: float = 0.0
    last_seen: float = field(default_factory=time.monotonic)
    absence: Absence | None = None  # lost to the network: watched for its return
    lost: bool = False  # gone, its process not known to have exited


class Dispatcher:
    """One Worker per optimiser node, on the goal calls of a ``RosClient``."""

    def __init__(
        self,
        silence_timeout: float = 60.0,
        call_timeout: float = 10.0,
        process_exit: Callable[[str], int | None] | None = None,
        note: Callable[[str], None] = print,
    ) -> None:
        self.note = note
        self.silence_timeout = silence_timeout
        self.process_exit = process_exit
        self.client = RosClient("balancing_campaign", call_timeout)
        self.workers: list[Worker] = []
        self._last_graph = 0.0
        self._open = False  # connected without names: nodes that appear later join
        self._looked_for_new = 0.0
        self._stopping = False

    def close(self) -> None:
        self.client.close()

    # Finding the nodes -------------------------------------------------------------------------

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
            found = self.client.optimizers_in_graph()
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
                self.workers.append(Worker(name))
        if not all(self.client.action_ready(w.name) for w in self.workers):
            return False
        for worker in self.workers:
            worker.publish_every = self._publish_every(worker.name)
        return True

    def _join_new(self) -> None:
        """Add the optimiser nodes that appeared in the graph since ``connect`` (without names)."""
        known = {w.name for w in self.workers}
        for name in self.client.optimizers_in_graph():
            if name in known:
                continue
            if not self.client.action_ready(name):
                continue  # found late, its action server not ready yet
            try:
                publish_every = self._publish_every(name)
            except TimeoutError:
                continue  # asked again at the next look
            self.workers.append(Worker(name, publish_every))
            self.note(f"{name} found: {len(self.workers)} optimiser nodes now")

    def _publish_every(self, name: str) -> int:
        """The node's publish_every (a goal's ``parameters`` may give another for its run)."""
        return int(self.client.get_parameters(name, ["publish_every"])["publish_every"])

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
                if worker.lost:
                    from_graph = worker.gone == GONE_FROM_GRAPH
                    worker.absence = Absence(now, attempt.goal if attempt else None, from_graph)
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
                    self._send(worker, run, number)
                    if on_sent is not None:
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
                        f"goal rejected {count} times (by {worker.name} last): the node is busy "
                        "with another client's run, or does not accept goals",
                        worker.name, attempt.number, attempt.publish_every,
                    )  # fmt: skip
                assert isinstance(outcome, Finished)
                on_finished(outcome)
            if tick is not None:
                tick()
            self.client.changed.wait(0.02)
            self.client.changed.clear()
        left = [run for run, _ in queue] + [w.attempt.run for w in self.workers if w.attempt]
        return left

    def _busy(self) -> bool:
        return any(w.attempt is not None for w in self.workers)

    def _send(self, worker: Worker, run: CampaignRun, number: int) -> None:
        """Send the run's goal to the worker's node."""
        given = run.parameters.get("publish_every")
        publish_every = given if isinstance(given, int) else worker.publish_every
        goal = self.client.send_goal(worker.name, goal_of(run))
        worker.attempt = Attempt(run, number, goal, publish_every)

    def _poll(self, worker: Worker, attempt: Attempt) -> Finished | str | None:
        """The attempt's end once its result is in, 'rejected', or None while it runs."""
        goal = attempt.goal
        if self._stopping and not attempt.cancelled and goal.handle is not None:
            self._cancel(attempt)  # accepted after the campaign was interrupted
        if goal.rejected:
            return "rejected"
        result = goal.result
        if result is None:
            return None
        code = refusal(result)
        if code is ErrorCode.BUSY:
            return "rejected"  # accepted, then found the node busy with another client's run
        message = result.message
        if code is not ErrorCode.NONE:
            message = f"{worker.name} refused the run ({code.name}): {message}"
        return Finished(
            attempt.run, result.status or STATUS_FAILED, message, worker.name,
            attempt.number, attempt.publish_every, result,
        )  # fmt: skip

    def _cancel(self, attempt: Attempt) -> None:
        if attempt.goal.handle is not None:
            attempt.cancelled = True
            self.client.cancel_goal(attempt.goal)

    def _check_health(self, now: float) -> list[Worker]:
        """Workers found gone just now (process exited, left the graph, stopped answering)."""
        names: set[str] | None = None
        if now - self._last_graph > 0.5:
            self._last_graph = now
            names = self.client.node_names()
        gone = []
        for worker in self.workers:
            if worker.gone:
                if worker.absence is not None:
                    self._watch_return(worker, names, now)
                continue
            code = self.process_exit(worker.name) if self.process_exit else None
            worker.lost = code is None
            if code is not None:
                worker.gone = f"exited with {code}"
            elif names is not None and worker.name in names:
                worker.last_seen = now
            elif names is not None and now - worker.last_seen > GRAPH_GRACE:
                worker.gone = GONE_FROM_GRAPH
            elif worker.attempt and now - worker.attempt.goal.heard > self.silence_timeout:
                worker.gone = f"stopped answering (nothing for {self.silence_timeout:g} s)"
            if worker.gone:
                gone.append(worker)
        return gone

    def _watch_return(self, worker: Worker, names: set[str] | None, now: float) -> None:
        """A lost worker: once back, cancel its abandoned goal; once that ended, use it again."""
        absence = worker.absence
        assert absence is not None  # checked by the caller
        in_graph = None if names is None else worker.name in names
        if absence.back_at is None:
            if self.process_exit is not None and self.process_exit(worker.name) is not None:
                worker.absence = None  # its process exited meanwhile: it does not come back
                return
            if not absence.back(now, in_graph):
                return
            goal = absence.goal
            if goal is not None and absence.running():
                self.note(f"{worker.name} is back: cancelling its abandoned run {goal.run_id}")
                self.client.cancel_goal(goal)
            else:
                self.note(f"{worker.name} is back")
        if absence.free(now):
            goal = absence.goal
            if goal is not None and goal.result is not None:
                self.note(
                    f"{worker.name}: its abandoned run {goal.result.run_id} ended "
                    f"{goal.result.status or 'failed'} (not a row: its run was re-sent)"
                )
            worker.absence, worker.gone, worker.lost = None, "", False
            worker.last_seen = worker.available_at = now
            self.note(f"{worker.name} takes runs again")

    def interrupt(self, timeout: float) -> None:
        """Cancel the goals still running and wait (up to timeout) for their nodes to end them."""
        self._stopping = True
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self._check_health(time.monotonic())
            pending = [
                w.attempt for w in self.workers
                if w.attempt is not None and not w.gone
                and not w.attempt.goal.rejected and w.attempt.goal.result is None
            ]  # fmt: skip
            if not pending:
                return
            for attempt in pending:
                if not attempt.cancelled:
                    self._cancel(attempt)  # once its goal is accepted
            self.client.changed.wait(0.05)
            self.client.changed.clear()
