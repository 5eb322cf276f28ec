"""The optimiser node under bad configurations, dying model nodes and signals (real processes)."""

from __future__ import annotations

import math
import signal

import numpy as np
import pytest

from balancing_dev.parameters import get_parameter, set_parameters
from balancing_dev.runs import (
    optimizer_starter,
    result_of,
    ros_args,
    trigger,
    wait_for_model_nodes,
)
from balancing_dev.waits import (
    EVENT_TIMEOUT,
    spin_until,
)


@pytest.fixture
def optimizer(processes, make_node):
    return optimizer_starter(processes, make_node)


def reports_of(node, run_id: str) -> list:
    """The reports of one run (the test ignores any other traffic)."""
    return [r for r in node.reports if r.run_id == run_id]


BAD_PARAMETERS = [
    ("algorithm", "simulated_annealing", "unknown method"),
    ("population_size", 1, "population"),
    ("generations", -5, ""),
    ("model", "scara", "unknown model"),
    ("case_id", 7, ""),
    ("weights", [0.5, 0.5, 0.5, -0.5], "weights"),
    ("weights", [math.nan, 0.25, 0.25, 0.25], "weights"),
    ("weights", [0.1, 0.1, 0.1, 0.1], "sum to 1"),
    ("criterion", "lexicographic", "criterion"),
    ("evaluator", "cloud", "evaluator"),
]


def test_invalid_parameters_are_refused_with_a_reason_and_runs_use_the_old_values(
    optimizer,
) -> None:
    node = optimizer("-p", "population_size:=6", "-p", "generations:=2")
    for name, value, fragment in BAD_PARAMETERS:
        before = get_parameter(node, name)
        (result,) = set_parameters(node, **{name: value})
        assert not result.successful, name
        assert fragment in result.reason, (name, result.reason)
        assert get_parameter(node, name) == before, name
    # zero generations alone is fine with an evaluation budget, refused without one
    (zero,) = set_parameters(node, generations=0)
    assert not zero.successful and "budget" in zero.reason
    ok = set_parameters(node, max_evaluations=30, generations=0)
    assert all(r.successful for r in ok), [r.reason for r in ok]
    reply = trigger(node, node.start)
    assert reply.success, reply.message
    result = result_of(node, reply.message)
    assert result.status == "succeeded" and result.evaluations <= 30
    assert node.server.poll() is None


INVALID, TOO_LARGE = 1, 3  # RunResult.ERROR_INVALID_REQUEST, RunResult.ERROR_TOO_LARGE
BAD_GOALS = [
    (dict(population_size=1, generations=3), "population", INVALID),
    (dict(case_id=9, generations=3), "case", INVALID),
    (dict(model="nope", generations=3), "unknown model", INVALID),
    (dict(model="puma560", algorithm="minmax_ga", generations=3, weights=[1.0, 1.0]), "weights",
     INVALID),
    (
        dict(model="puma560", algorithm="ga", generations=3, weights=[0.7, 0.7, -0.4, 0.0]),
        "weights",
        INVALID,
    ),
    (dict(algorithm="no_such_method", generations=3), "unknown method", INVALID),
    (dict(generations=0, max_evaluations=0), "budget", INVALID),
    (dict(population_size=4_000_000_000, generations=1), "population_size", INVALID),
    (dict(generations=4_000_000_000), "generations", INVALID),
    (dict(generations=3, wall_time_limit=-1.0), "wall_time_limit", INVALID),
    (dict(generations=3, wall_time_limit=math.nan), "wall_time_limit", INVALID),
    (dict(algorithm="de", population_size=1_000_000, generations=1), "memory", TOO_LARGE),
]  # fmt: skip


def send_goal(node, client, goal, timeout: float = 60.0):
    """Send a goal; return (goal status, RunResult) once its result arrived."""
    future = client.send_goal_async(goal)
    assert spin_until(node, future.done, EVENT_TIMEOUT)
    assert future.result().accepted, goal
    result = future.result().get_result_async()
    assert spin_until(node, result.done, timeout)
    return result.result().status, result.result().result.result


def test_bad_goals_are_refused_with_the_reason_in_the_result(optimizer) -> None:
    from action_msgs.msg import GoalStatus
    from balancing_interfaces.action import Optimize
    from rclpy.action import ActionClient

    node = optimizer()
    client = ActionClient(node, Optimize, "/balancing_optimizer/optimize")
    assert spin_until(node, client.server_is_ready, EVENT_TIMEOUT)
    for fields, fragment, code in BAD_GOALS:
        goal = Optimize.Goal(**{"model": "apr20", "algorithm": "tlbo", **fields})
        status, result = send_goal(node, client, goal)
        assert status == GoalStatus.STATUS_ABORTED, fields
        assert result.status == "failed", fields
        assert fragment in result.message, (fields, result.message)
        assert result.error_code == code, (fields, result.message)
        assert result.run_id == "", fields
    status, result = send_goal(
        node, client, Optimize.Goal(population_size=6, generations=2, seed=5)
    )
    assert status == GoalStatus.STATUS_SUCCEEDED
    assert result.status == "succeeded"
    assert node.server.poll() is None
    client.destroy()


# A killed model node is given up after remote_timeout: a short one where the kill is the point
# (an APR 20 batch of 20 designs takes milliseconds to evaluate)
LOSING_RUN = ("-p", "evaluator:=remote", "-p", "remote_timeout:=8.0", "-p", "population_size:=20")


def test_a_killed_model_node_fails_the_run_clearly_and_the_next_start_is_served(
    processes, optimizer
) -> None:
    model = processes.start("balancing-model-node")
    node = optimizer(*LOSING_RUN, "-p", "generations:=1000000")
    wait_for_model_nodes(node, {"/balancing_model": model})
    reply = trigger(node, node.start)
    assert reply.success, reply.message
    assert spin_until(node, lambda: len(reports_of(node, reply.message)) >= 5, EVENT_TIMEOUT)
    model.kill()
    model.wait()
    result = result_of(node, reply.message)
    assert result.status == "failed" and result.error_code == result.ERROR_RUN_FAILED
    assert "/balancing_model" in result.message and "answer" in result.message
    assert node.server.poll() is None

    restarted = processes.start("balancing-model-node")
    wait_for_model_nodes(node, {"/balancing_model": restarted})
    (ok,) = set_parameters(node, generations=3)
    assert ok.successful
    for _ in range(5):  # the optimiser may see the new model node a moment after the test
        again = trigger(node, node.start)
        assert again.success, again.message
        result = result_of(node, again.message)
        if result.status == "succeeded":
            break
        spin_until(node, lambda: False, 0.5)
    assert result.status == "succeeded", result.message


def test_a_run_survives_losing_one_of_two_model_nodes_with_the_same_result(
    processes, optimizer
) -> None:
    from balancing_ros.models import get_model
    from balancing_ros.optimizers import minimize

    first = processes.start("balancing-model-node", *ros_args("-r", "__node:=model_a"))
    second = processes.start("balancing-model-node", *ros_args("-r", "__node:=model_b"))
    node = optimizer(
        *LOSING_RUN,
        "-p",
        'model_nodes:=["/model_a", "/model_b"]',
        "-p",
        "generations:=300",
        "-p",
        "seed:=21",
    )
    wait_for_model_nodes(node, {"/model_a": first, "/model_b": second})
    reply = trigger(node, node.start)
    assert reply.success, reply.message
    assert spin_until(node, lambda: len(reports_of(node, reply.message)) >= 10, EVENT_TIMEOUT)
    first.kill()
    first.wait()
    result = result_of(node, reply.message)
    assert result.status == "succeeded", result.message
    assert result.generations == 300

    local = minimize(
        get_model("apr20", case=1), "tlbo", seed=21, population_size=20, generations=300
    )
    assert result.best_fitness == local.fun
    np.testing.assert_array_equal(np.asarray(result.best_parameters), local.x)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signals_during_a_run_shut_the_optimiser_down_cleanly(optimizer, processes, sig) -> None:
    node = optimizer("-p", "generations:=1000000")
    reply = trigger(node, node.start)
    assert reply.success
    assert spin_until(node, lambda: len(reports_of(node, reply.message)) >= 3, EVENT_TIMEOUT)
    assert processes.stop(node.server, sig) == 0
