"""The optimiser node in a real process: start/cancel, topics, the action, remote evaluation."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from balancing_dev.runs import optimizer_client_node, ros_args, run_complete, start_run
from balancing_dev.waits import (
    EVENT_TIMEOUT,
    call,
    spin_until,
    subscriptions_matched,
    wait_for_service,
)

SMALL_RUN = ["-p", "population_size:=10", "-p", "generations:=8", "-p", "seed:=7"]


@pytest.fixture
def optimizer_client(make_node):
    return optimizer_client_node(make_node, "optimizer_test_client")


def run_once(node, server, timeout: float = 300.0):

    wait_for_service(node.start, server)
    assert spin_until(node, lambda: subscriptions_matched(node), EVENT_TIMEOUT)
    run_id = start_run(node, node.start)
    assert spin_until(node, lambda: run_complete(node, run_id), timeout)
    result = next(r for r in node.results if r.run_id == run_id)
    reports = [r for r in node.reports if r.run_id == run_id]
    return run_id, reports, result


def test_a_run_publishes_one_report_per_generation_then_the_result(processes, optimizer_client):
    from balancing_ros.models import get_model
    from balancing_ros.optimizers import minimize

    server = processes.start("balancing-optimizer-node", *ros_args(*SMALL_RUN))
    _, reports, result = run_once(optimizer_client, server)

    assert result.status == "succeeded", result.message
    assert [r.generation for r in reports] == list(range(len(reports)))
    assert len(reports) == 9  # the initial population and 8 generations
    # The best design only improves under Deb's rules: violation never grows, and once
    # feasible the fitness never grows.
    for before, after in itertools.pairwise(reports):
        assert after.best_violation <= before.best_violation
        if before.best_violation == 0.0:
            assert after.best_fitness <= before.best_fitness
    assert np.all(np.diff([r.evaluations for r in reports]) > 0)
    last = reports[-1]
    assert result.best_fitness == last.best_fitness
    assert list(result.best_parameters) == list(last.best_parameters)
    assert result.evaluations == last.evaluations
    assert result.seed == 7 and result.model == "apr20" and result.case_id == 1
    assert list(result.parameter_names)[:2] == ["k1", "l01"]

    local = minimize(get_model("apr20", case=1), "tlbo", seed=7, population_size=10, generations=8)
    assert result.best_fitness == local.fun
    np.testing.assert_array_equal(np.asarray(result.best_parameters), local.x)
    assert result.evaluations == local.nfev


def test_start_refuses_while_running_and_cancel_stops_the_run(processes, optimizer_client):
    from std_srvs.srv import Trigger

    node = optimizer_client
    server = processes.start(
        "balancing-optimizer-node", *ros_args("-p", "generations:=100000", "-p", "seed:=3")
    )
    wait_for_service(node.cancel, server)
    idle = call(node, node.cancel, Trigger.Request())
    assert not idle.success and "no run" in idle.message

    first = call(node, node.start, Trigger.Request())
    assert first.success
    second = call(node, node.start, Trigger.Request())
    assert not second.success and first.message in second.message

    run_id = first.message
    assert spin_until(
        node, lambda: sum(r.run_id == run_id for r in node.reports) >= 3, EVENT_TIMEOUT
    )
    stop = call(node, node.cancel, Trigger.Request())
    assert stop.success
    assert spin_until(node, lambda: any(r.run_id == run_id for r in node.results), EVENT_TIMEOUT)
    result = next(r for r in node.results if r.run_id == run_id)
    assert result.status == "cancelled"
    assert 0 < result.generations < 100000

    again = call(node, node.start, Trigger.Request())
    assert again.success, again.message
    call(node, node.cancel, Trigger.Request())


def run_goal(node, client, goal) -> tuple:
    """Send an accepted goal and wait for its end: (its RunResult, the feedback received)."""
    feedback = []
    future = client.send_goal_async(goal, feedback_callback=lambda f: feedback.append(f.feedback))
    assert spin_until(node, future.done, EVENT_TIMEOUT)
    handle = future.result()
    assert handle.accepted
    result_future = handle.get_result_async()
    assert spin_until(node, result_future.done, 300.0)
    return result_future.result().result.result, feedback


def test_action_runs_the_goal_configuration_and_refuses_bad_goals_with_a_reason(
    processes, make_node
):
    from action_msgs.msg import GoalStatus
    from balancing_interfaces.action import Optimize
    from rclpy.action import ActionClient

    server = processes.start("balancing-optimizer-node", *ros_args("-p", "feedback_period:=0.0"))
    node = make_node("action_client")
    client = ActionClient(node, Optimize, "/balancing_optimizer/optimize")
    assert spin_until(node, lambda: client.server_is_ready(), EVENT_TIMEOUT), "no action server"

    goal = Optimize.Goal(
        model="apr20", case_id=2, algorithm="tlbo", population_size=8, generations=5, seed=11
    )
    result, feedback = run_goal(node, client, goal)
    assert result.status == "succeeded" and result.case_id == 2 and result.seed == 11
    assert [f.report.generation for f in feedback] == list(range(6))
    assert feedback[-1].report.best_fitness == result.best_fitness

    bad = Optimize.Goal(model="apr20", case_id=1, algorithm="no_such_method", generations=5)
    future = client.send_goal_async(bad)
    assert spin_until(node, future.done, EVENT_TIMEOUT)
    refused = future.result().get_result_async()
    assert spin_until(node, refused.done, EVENT_TIMEOUT)
    assert refused.result().status == GoalStatus.STATUS_ABORTED
    assert refused.result().result.result.status == "failed"
    assert "unknown method 'no_such_method'" in refused.result().result.result.message
    assert refused.result().result.result.error_code == 1  # ERROR_INVALID_REQUEST
    assert server.poll() is None
    client.destroy()


def test_action_feedback_is_at_most_one_per_period_and_ends_with_the_last_report(
    processes, make_node
):
    from balancing_interfaces.action import Optimize
    from rclpy.action import ActionClient

    processes.start("balancing-optimizer-node", *ros_args("-p", "feedback_period:=0.2"))
    node = make_node("throttled_action_client")
    client = ActionClient(node, Optimize, "/balancing_optimizer/optimize")
    assert spin_until(node, lambda: client.server_is_ready(), EVENT_TIMEOUT), "no action server"
    goal = Optimize.Goal(
        model="apr20", case_id=1, algorithm="tlbo", population_size=4, generations=3000, seed=3
    )
    result, feedback = run_goal(node, client, goal)
    assert result.status == "succeeded" and result.reports_published == 3001
    generations = [f.report.generation for f in feedback]
    assert generations == sorted(set(generations))
    assert generations[-1] == 3000 and feedback[-1].report.best_fitness == result.best_fitness
    # one per 0.2 s of the run, the first at once, and the last
    assert len(generations) <= result.wall_time / 0.2 + 2


def test_remote_evaluation_on_two_model_nodes_equals_local(processes, optimizer_client):
    remote = ros_args(
        *SMALL_RUN,
        "-p",
        "evaluator:=remote",
        "-p",
        'model_nodes:=["/model_a", "/model_b"]',
    )
    model_a = processes.start("balancing-model-node", *ros_args("-r", "__node:=model_a"))
    model_b = processes.start("balancing-model-node", *ros_args("-r", "__node:=model_b"))
    server = processes.start("balancing-optimizer-node", *remote)
    _, _, remote_result = run_once(optimizer_client, server)
    assert remote_result.status == "succeeded", remote_result.message
    assert model_a.poll() is None and model_b.poll() is None

    processes.stop(server)
    optimizer_client.results.clear()
    local = processes.start("balancing-optimizer-node", *ros_args(*SMALL_RUN))
    _, _, local_result = run_once(optimizer_client, local)
    assert remote_result.best_fitness == local_result.best_fitness
    assert list(remote_result.best_parameters) == list(local_result.best_parameters)
    assert remote_result.evaluations == local_result.evaluations


# --- goal parameters and error codes ----------------------------------------------------------


@pytest.fixture
def action_node(processes, make_node):
    """An optimiser process (feedback for every report) and a client node with its action
    client (``node.action``) and parameter clients."""
    from balancing_interfaces.action import Optimize
    from rclpy.action import ActionClient

    node = optimizer_client_node(make_node, "goal_parameters_client")
    node.server = processes.start(
        "balancing-optimizer-node", *ros_args("-p", "feedback_period:=0.0")
    )
    node.action = ActionClient(node, Optimize, "/balancing_optimizer/optimize")
    assert spin_until(node, node.action.server_is_ready, EVENT_TIMEOUT), "no action server"
    wait_for_service(node.get_params, node.server)
    yield node
    node.action.destroy()


def parameters_of(node, names: list[str]) -> list:
    from rcl_interfaces.srv import GetParameters

    from balancing_ros.nodes.parameters import plain

    reply = call(node, node.get_params, GetParameters.Request(names=names))
    return [plain(v.string_value or v.double_value or v.integer_value) for v in reply.values]


def test_a_goal_runs_with_its_parameters_and_leaves_the_nodes_parameters_as_they_were(
    action_node,
):
    import json

    from balancing_interfaces.action import Optimize
    from balancing_interfaces.msg import RunResult

    from balancing_ros.models import get_model
    from balancing_ros.optimizers import minimize

    node = action_node
    names = ["puma560.step_deg", "publish_every", "evaluator"]
    before = parameters_of(node, names)
    assert before[1:] == [1, "local"] and before[0] != 30.0
    goal = Optimize.Goal(
        model="puma560",
        population_size=6,
        generations=4,
        seed=5,
        parameters=json.dumps({"puma560.step_deg": 30.0, "publish_every": 2}),
    )
    result, feedback = run_goal(node, node.action, goal)
    assert result.status == "succeeded", result.message
    assert result.error_code == RunResult.ERROR_NONE
    assert result.reports_published == 3  # generations 0, 2 and 4
    assert [f.report.generation for f in feedback] == [0, 2, 4]
    assert json.loads(result.settings)["publish_every"] == 2
    coarse = minimize(get_model("puma560", step_deg=30.0), "tlbo", seed=5, population_size=6,
                      generations=4)  # fmt: skip
    assert result.best_fitness == coarse.fun
    np.testing.assert_array_equal(np.asarray(result.best_parameters), coarse.x)
    assert parameters_of(node, names) == before

    plain_goal = Optimize.Goal(model="puma560", population_size=6, generations=4, seed=5)
    again, _ = run_goal(node, node.action, plain_goal)
    assert again.status == "succeeded" and again.reports_published == 5
    assert again.best_fitness != result.best_fitness  # the node's own grid


def test_a_second_goal_while_one_runs_is_refused_busy_naming_the_run(action_node):
    from action_msgs.msg import GoalStatus
    from balancing_interfaces.action import Optimize
    from balancing_interfaces.msg import RunResult

    node = action_node
    feedback = []
    long_goal = Optimize.Goal(population_size=10, generations=1_000_000, seed=2)
    sent = node.action.send_goal_async(long_goal, feedback_callback=feedback.append)
    assert spin_until(node, lambda: sent.done() and feedback, EVENT_TIMEOUT)
    running = feedback[0].feedback.report.run_id

    second = Optimize.Goal(population_size=10, generations=5, seed=3)
    refused, _ = run_goal(node, node.action, second)
    assert refused.status == "failed" and refused.error_code == RunResult.ERROR_BUSY
    assert refused.active_run_id == running and running in refused.message

    first = sent.result()
    finished = first.get_result_async()
    cancelling = first.cancel_goal_async()
    assert spin_until(node, lambda: cancelling.done() and finished.done(), EVENT_TIMEOUT)
    assert finished.result().status == GoalStatus.STATUS_CANCELED
    stopped = finished.result().result.result
    assert stopped.run_id == running and stopped.status == "cancelled"
    assert stopped.error_code == RunResult.ERROR_NONE and stopped.active_run_id == ""


BAD_PARAMETERS = [
    "{not json",
    "[1, 2]",
    '{"no_such_parameter": 1}',
    '{"generations": 5}',
    '{"puma560.step_deg": "fine"}',
    '{"publish_every": 0}',
    '{"evaluator": "elsewhere"}',
]


def test_bad_goal_parameters_are_refused_invalid_and_the_node_keeps_serving(action_node):
    from action_msgs.msg import GoalStatus
    from balancing_interfaces.action import Optimize
    from balancing_interfaces.msg import RunResult

    node = action_node
    for text in BAD_PARAMETERS:
        goal = Optimize.Goal(model="puma560", population_size=6, generations=2, parameters=text)
        future = node.action.send_goal_async(goal)
        assert spin_until(node, future.done, EVENT_TIMEOUT)
        ended = future.result().get_result_async()
        assert spin_until(node, ended.done, EVENT_TIMEOUT)
        assert ended.result().status == GoalStatus.STATUS_ABORTED, text
        refused = ended.result().result.result
        assert refused.status == "failed", text
        assert refused.error_code == RunResult.ERROR_INVALID_REQUEST, (text, refused.message)
        assert refused.message and refused.run_id == "", text
    assert node.server.poll() is None
    good = Optimize.Goal(model="puma560", population_size=6, generations=2, seed=1)
    result, _ = run_goal(node, node.action, good)
    assert result.status == "succeeded" and result.error_code == RunResult.ERROR_NONE
