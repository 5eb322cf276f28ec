"""Runs that must end cleanly: failures inside, memory, changing settings, cancel, races.

Real optimiser and model nodes in their own processes; the test's own node is the client (and,
where a test needs a misbehaving peer, a model node that lies).
"""

from __future__ import annotations

import json
import resource
import time
from pathlib import Path

import pytest
from balancing_interfaces.msg import RunResult

from balancing_dev.parameters import model_parameters_client, set_model_parameters, set_parameters
from balancing_dev.runs import (
    REMOTE_RUN,
    optimizer_starter,
    result_of,
    trigger,
    wait_for_model_nodes,
)
from balancing_dev.waits import EVENT_TIMEOUT, spin_until

# ERROR_MODEL_UNAVAILABLE: the model nodes cannot serve the run at its start; ERROR_RUN_FAILED:
# the run failed after it started
BUSY, UNAVAILABLE, RUN_FAILED = (
    RunResult.ERROR_BUSY,
    RunResult.ERROR_MODEL_UNAVAILABLE,
    RunResult.ERROR_RUN_FAILED,
)


@pytest.fixture
def optimizer(processes, make_node):
    return optimizer_starter(processes, make_node)


# --- failures inside a run ------------------------------------------------------------------


def serve_a_lying_model_node(node, name: str = "/liar") -> None:
    """Services of a model node that describes a model without objectives (on ``node``)."""
    from balancing_interfaces.srv import DescribeModel, EvaluateDesigns

    def describe(_, response):
        response.success = True
        response.variable_names, response.units = ["a", "b"], ["m", "m"]
        response.lower_bounds, response.upper_bounds = [0.0, 0.0], [1.0, 1.0]
        response.n_points = 1
        return response

    def evaluate(request, response):
        response.success = True
        return response

    node.create_service(DescribeModel, f"{name}/describe", describe)
    node.create_service(EvaluateDesigns, f"{name}/evaluate", evaluate)


def test_a_run_that_fails_inside_ends_failed_with_the_reason_and_frees_the_slot(optimizer):
    node = optimizer("-p", "evaluator:=remote", "-p", 'model_nodes:=["/liar"]')
    serve_a_lying_model_node(node)
    reply = trigger(node, node.start)
    assert reply.success, reply.message
    result = result_of(node, reply.message, timeout=60.0)
    assert result.status == "failed" and result.error_code == UNAVAILABLE
    assert "/liar" in result.message, result.message
    assert json.loads(result.settings)["evaluator"]["model_nodes"] == ["/liar"]

    ok = set_parameters(node, evaluator="local", generations=2, population_size=6)
    assert all(r.successful for r in ok), [r.reason for r in ok]
    again = trigger(node, node.start)
    assert again.success, again.message
    assert result_of(node, again.message).status == "succeeded"
    assert node.server.poll() is None


def vm_size(pid: int) -> int:
    """A process's address-space size in bytes."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmSize:"):
            return int(line.split()[1]) * 1024
    raise AssertionError("no VmSize")


def test_a_run_needing_more_memory_than_available_is_refused_with_the_estimate(optimizer):
    node = optimizer()
    # DE's duplicate lookup needs 2 x population^2 x variables bytes: 15000 -> about 5 GiB
    algorithm, huge = set_parameters(node, algorithm="de", population_size=1_000_000)
    assert algorithm.successful and not huge.successful
    assert "GiB" in huge.reason and "memory" in huge.reason, huge.reason

    fits = set_parameters(node, algorithm="de", population_size=15_000, generations=1)
    assert all(r.successful for r in fits), [r.reason for r in fits]
    # the optimiser may now take only 2 GiB more address space than it holds
    pid = node.server.pid
    _, hard = resource.prlimit(pid, resource.RLIMIT_AS)
    resource.prlimit(pid, resource.RLIMIT_AS, (vm_size(pid) + 2 * 2**30, hard))
    refused = trigger(node, node.start)
    assert not refused.success
    assert "would need about" in refused.message and "GiB" in refused.message, refused.message
    assert "duplicate lookup" in refused.message

    (small,) = set_parameters(node, population_size=10)
    assert small.successful, small.reason
    ok = trigger(node, node.start)
    assert ok.success, ok.message
    assert result_of(node, ok.message).status == "succeeded"
    assert node.server.poll() is None


# --- settings fixed when a run is accepted ----------------------------------------------------


def subscribe_to_results(make_node, name: str):
    from balancing_interfaces.msg import GenerationReport, RunResult

    from balancing_ros.nodes.qos import GENERATION_QOS, RESULT_QOS

    node = make_node(name)
    node.create_subscription(
        GenerationReport, "/balancing_optimizer/generation", lambda _: None, GENERATION_QOS
    )
    node.create_subscription(RunResult, "/balancing_optimizer/result", lambda _: None, RESULT_QOS)
    return node


def test_a_run_keeps_the_settings_it_was_accepted_with_and_reports_them(optimizer, make_node):
    from balancing_ros.models import get_model
    from balancing_ros.optimizers import minimize

    node = optimizer(
        *("-p", "population_size:=10", "-p", "generations:=5", "-p", "seed:=3"),
        *("-p", "min_subscribers:=2", "-p", "subscriber_timeout:=120.0"),
    )
    reply = trigger(node, node.start)
    assert reply.success, reply.message
    # changed while the accepted run waits for its second subscriber
    changed = set_parameters(node, **{"apr20.grid": 10, "publish_every": 2, "seed": 99})
    assert all(r.successful for r in changed), [r.reason for r in changed]
    subscribe_to_results(make_node, "second_subscriber")
    result = result_of(node, reply.message)
    assert result.status == "succeeded", result.message

    settings = json.loads(result.settings)
    model_settings = settings["model_settings"]
    assert model_settings["grid"] is None and model_settings["n_points"] == 4
    assert settings["publish_every"] == 1 and settings["run"]["seed"] == 3
    reports = [r for r in node.reports if r.run_id == reply.message]
    assert [r.generation for r in reports] == list(range(6))
    assert reports[0].settings == result.settings
    assert all(r.settings == "" for r in reports[1:])
    assert {r.settings_hash for r in reports} == {result.settings_hash}
    local = minimize(get_model("apr20", case=1), "tlbo", seed=3, population_size=10, generations=5)
    assert result.best_fitness == local.fun

    after = trigger(node, node.start)
    assert after.success, after.message
    later = result_of(node, after.message)
    assert json.loads(later.settings)["model_settings"]["n_points"] == 100
    assert later.settings_hash != result.settings_hash


def test_a_remote_run_fails_clearly_when_the_model_node_settings_change(processes, optimizer):
    model = processes.start("balancing-model-node")
    node = optimizer(*REMOTE_RUN, "-p", "generations:=1000000")
    wait_for_model_nodes(node, {"/balancing_model": model})
    reply = trigger(node, node.start)
    assert reply.success, reply.message
    assert spin_until(node, lambda: len(node.reports) >= 3, 60.0)
    (changed,) = set_model_parameters(node, model_parameters_client(node), **{"apr20.grid": 10})
    assert changed.successful, changed.reason
    result = result_of(node, reply.message, timeout=60.0)
    assert result.status == "failed"
    assert "changed during the run" in result.message, result.message
    assert result.error_code == result.ERROR_MODEL_MISMATCH

    # a new run starts with the optimiser's settings, which the model node no longer has
    again = trigger(node, node.start)
    assert again.success, again.message
    mismatch = result_of(node, again.message)
    assert mismatch.status == "failed" and "settings other than the run's" in mismatch.message
    assert mismatch.error_code == mismatch.ERROR_MODEL_MISMATCH
    same = set_parameters(node, **{"apr20.grid": 10, "generations": 3})
    assert all(r.successful for r in same), [r.reason for r in same]
    third = trigger(node, node.start)
    assert third.success, third.message
    assert result_of(node, third.message).status == "succeeded"
    assert model.poll() is None and node.server.poll() is None


def test_a_remote_run_on_model_nodes_with_other_settings_fails_at_its_start(processes, optimizer):
    first = processes.start("balancing-model-node", "--ros-args", "-r", "__node:=model_a")
    other = ("-r", "__node:=model_b", "-p", "apr20.grid:=10")
    second = processes.start("balancing-model-node", "--ros-args", *other)
    node = optimizer(*REMOTE_RUN, "-p", 'model_nodes:=["/model_a", "/model_b"]')
    wait_for_model_nodes(node, {"/model_a": first, "/model_b": second})
    reply = trigger(node, node.start)
    assert reply.success, reply.message
    result = result_of(node, reply.message)
    assert result.status == "failed" and result.generations == 0
    assert "/model_b" in result.message and "settings other than the run's" in result.message
    assert '"grid": 10' in result.message
    assert result.error_code == result.ERROR_MODEL_MISMATCH


def test_hybrid_runs_remotely_with_the_local_result(processes, optimizer):
    from balancing_ros.models import get_model
    from balancing_ros.optimizers import minimize

    model = processes.start("balancing-model-node")
    run = ("-p", "algorithm:=hybrid", "-p", "max_evaluations:=400", "-p", "generations:=0")
    node = optimizer(*REMOTE_RUN, *run, "-p", "seed:=2", "-p", "remote_timeout:=30.0")
    wait_for_model_nodes(node, {"/balancing_model": model})
    reply = trigger(node, node.start)
    assert reply.success, reply.message
    result = result_of(node, reply.message, timeout=120.0)
    assert result.status == "succeeded", result.message
    local = minimize(
        get_model("apr20", case=1), "hybrid", seed=2, population_size=20, max_evaluations=400
    )
    assert result.best_fitness == local.fun
    assert result.evaluations == local.nfev


# --- cancel and the wall-time limit -------------------------------------------------------------

SLOW_GENERATIONS = (  # about 2000 x 40401 point evaluations per population
    *("-p", "apr20.grid:=201", "-p", "population_size:=2000", "-p", "generations:=5"),
)


def test_cancel_ends_a_run_in_the_middle_of_a_generation(optimizer):
    node = optimizer(*SLOW_GENERATIONS)
    began = time.monotonic()
    reply = trigger(node, node.start)
    assert reply.success, reply.message
    assert spin_until(node, lambda: bool(node.reports), 300.0)
    first_population = time.monotonic() - began  # the initial population's evaluation
    stop = trigger(node, node.cancel)
    cancelled_at = time.monotonic()
    assert stop.success
    result = result_of(node, reply.message, timeout=300.0)
    latency = time.monotonic() - cancelled_at
    assert result.status == "cancelled", result.message
    assert result.generations == 0  # the best design of the initial population
    assert result.best_fitness == node.reports[0].best_fitness
    assert 2000 <= result.evaluations < 6000  # the population, and part of the next generation
    # a TLBO generation evaluates two populations; a cancel waits for one chunk (about 64 designs)
    assert latency < first_population / 4, (latency, first_population)


def test_a_wall_time_limit_ends_a_run_with_its_best_design(optimizer):
    node = optimizer(
        *("-p", "apr20.grid:=201", "-p", "population_size:=100", "-p", "generations:=100000"),
        *("-p", "wall_time_limit:=3.0"),
    )
    reply = trigger(node, node.start)
    assert reply.success, reply.message
    result = result_of(node, reply.message, timeout=120.0)
    assert result.status == "succeeded", result.message
    assert "wall-time limit of 3 s reached" in result.message
    assert 3.0 <= result.wall_time < 60.0
    # the limit ends it (on a loaded machine possibly right after its initial population)
    assert result.generations < 100000 and result.evaluations >= 100
    assert json.loads(result.settings)["run"]["wall_time_limit"] == 3.0


# --- start and goal at the same instant --------------------------------------------------------


def count_reports(node, run_id: str) -> int:
    return len([r for r in node.reports if r.run_id == run_id])


def race_start_and_goal(node, client, goal) -> None:
    """Send ~/start and a goal together: one runs, the other is refused with the reason; then
    another goal's cancel leaves the run alone, and the run's own cancel stops it."""
    from action_msgs.msg import GoalStatus
    from std_srvs.srv import Trigger

    node.reports.clear()
    started = node.start.call_async(Trigger.Request())
    sent = client.send_goal_async(goal)
    assert spin_until(node, lambda: started.done() and sent.done(), EVENT_TIMEOUT)
    handle = sent.result()
    assert handle.accepted
    finished = handle.get_result_async()
    start_won = started.result().success
    if start_won:
        run_id = started.result().message
        assert spin_until(node, finished.done, EVENT_TIMEOUT)
        assert finished.result().status == GoalStatus.STATUS_ABORTED
        refusal = finished.result().result.result
        assert refusal.status == "failed" and f"a run is going ({run_id})" in refusal.message
        assert refusal.error_code == BUSY and refusal.active_run_id == run_id
    else:
        assert not started.result().success
        # the goal's run: the first report on ~/generation after the start was refused
        assert spin_until(node, lambda: len(node.reports) > 0, EVENT_TIMEOUT)
        run_id = node.reports[0].run_id
        assert not any(r.run_id == run_id for r in node.results)
        assert spin_until(node, lambda: count_reports(node, run_id) > 0, EVENT_TIMEOUT)

    other = client.send_goal_async(goal)
    assert spin_until(node, other.done, EVENT_TIMEOUT)
    other_done = other.result().get_result_async()
    cancel_other = other.result().cancel_goal_async()
    assert spin_until(node, lambda: cancel_other.done() and other_done.done(), EVENT_TIMEOUT)
    assert other_done.result().result.result.status == "failed"
    assert other_done.result().result.result.error_code == BUSY
    assert other_done.result().result.result.active_run_id == run_id
    seen = count_reports(node, run_id)
    assert spin_until(node, lambda: count_reports(node, run_id) >= seen + 3, EVENT_TIMEOUT), (
        "the run stopped after another goal's cancel"
    )
    assert not any(r.run_id == run_id for r in node.results)

    if start_won:
        assert trigger(node, node.cancel).success
    else:
        cancelling = handle.cancel_goal_async()
        assert spin_until(node, cancelling.done, EVENT_TIMEOUT)
    stopped = result_of(node, run_id)
    assert stopped.status == "cancelled", stopped.message
    if not start_won:
        assert spin_until(node, finished.done, EVENT_TIMEOUT)
        assert finished.result().status == GoalStatus.STATUS_CANCELED


def test_start_and_goal_at_once_run_exactly_one_and_a_goal_cancels_only_its_own_run(
    optimizer,
) -> None:
    from balancing_interfaces.action import Optimize
    from rclpy.action import ActionClient

    node = optimizer("-p", "generations:=1000000", "-p", "population_size:=10")
    client = ActionClient(node, Optimize, "/balancing_optimizer/optimize")
    assert spin_until(node, client.server_is_ready, EVENT_TIMEOUT)
    goal = Optimize.Goal(population_size=10, generations=1_000_000, seed=4)
    for _ in range(6):
        race_start_and_goal(node, client, goal)
    assert node.server.poll() is None
    client.destroy()
