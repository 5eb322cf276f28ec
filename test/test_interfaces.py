"""The interfaces build from msg_defs, import, and round-trip across processes."""

from __future__ import annotations

import array
import subprocess
import sys

import numpy as np
import pytest

from balancing_dev.waits import call, wait_for_service


def test_interfaces_import_with_their_fields() -> None:
    from balancing_interfaces.action import Optimize
    from balancing_interfaces.msg import GenerationReport, RunResult
    from balancing_interfaces.srv import DescribeModel, EvaluateDesigns

    report = GenerationReport()
    for name in [
        "header",
        "run_id",
        "model",
        "case_id",
        "algorithm",
        "generation",
        "evaluations",
        "best_fitness",
        "mean_fitness",
        "best_violation",
        "best_parameters",
        "parameter_names",
        "best_objectives",
    ]:
        assert hasattr(report, name), name
    result = RunResult()
    for name in [
        "header",
        "run_id",
        "model",
        "case_id",
        "algorithm",
        "seed",
        "status",
        "message",
        "best_fitness",
        "best_parameters",
        "parameter_names",
        "best_objectives",
        "evaluations",
        "generations",
        "wall_time",
    ]:
        assert hasattr(result, name), name
    request = EvaluateDesigns.Request(model="apr20", case_id=1, n_variables=2, designs=[1.0, 2.0])
    assert list(request.designs) == [1.0, 2.0]
    response = EvaluateDesigns.Response()
    for name in [
        "success",
        "message",
        "n_objectives",
        "objectives",
        "objective_names",
        "violations",
        "loads",
    ]:
        assert hasattr(response, name), name
    assert hasattr(response, "loads_shape")
    assert hasattr(DescribeModel.Response(), "fixed_parameter_values")
    assert hasattr(Optimize.Goal(), "weights")
    assert hasattr(Optimize.Feedback(), "report")
    assert hasattr(Optimize.Result(), "result")


@pytest.mark.processes
def test_messages_serialise_and_deserialise_in_another_process() -> None:
    from balancing_interfaces.msg import GenerationReport
    from rclpy.serialization import serialize_message

    msg = GenerationReport(run_id="r1", generation=7, best_fitness=1.25)
    msg.best_parameters = array.array("d", [0.5, -1.5])
    blob = serialize_message(msg)
    code = (
        "import sys; from rclpy.serialization import deserialize_message;"
        "from balancing_interfaces.msg import GenerationReport as G;"
        "m = deserialize_message(sys.stdin.buffer.read(), G);"
        "print(m.run_id, m.generation, m.best_fitness, list(m.best_parameters))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], input=blob, capture_output=True, check=True
    ).stdout
    assert out.decode().split() == ["r1", "7", "1.25", "[0.5,", "-1.5]"]


def test_evaluate_designs_service_round_trip_across_processes(processes, make_node) -> None:
    from balancing_interfaces.srv import EvaluateDesigns

    server = processes.start("balancing-model-node")
    node = make_node("interface_client")
    client = node.create_client(EvaluateDesigns, "/balancing_model/evaluate")
    wait_for_service(client, server)

    bad = call(node, client, EvaluateDesigns.Request(model="no_such_robot", n_variables=1))
    assert not bad.success
    assert "no_such_robot" in bad.message

    rng = np.random.default_rng(0)
    from balancing_ros.models import get_model

    model = get_model("apr20", case=1)
    designs = rng.uniform(model.lower_bounds, model.upper_bounds, size=(5, model.n_variables))
    request = EvaluateDesigns.Request(
        model="apr20", case_id=1, n_variables=model.n_variables, designs=designs.ravel().tolist()
    )
    reply = call(node, client, request)
    assert reply.success, reply.message
    expected = model.evaluate(designs).objectives.ravel()
    np.testing.assert_array_equal(np.asarray(reply.objectives), expected)
    assert reply.n_designs == 5
    assert server.poll() is None


def test_run_status_strings_are_the_messages_constants() -> None:
    from balancing_interfaces.msg import RunResult

    from balancing_ros.bag.types import GENERATION_TYPE, RESULT_TYPE
    from balancing_ros.nodes.qos import GENERATION, RESULT
    from balancing_ros.service import runs

    assert runs.STATUS_SUCCEEDED == RunResult.STATUS_SUCCEEDED
    assert runs.STATUS_CANCELLED == RunResult.STATUS_CANCELLED
    assert runs.STATUS_FAILED == RunResult.STATUS_FAILED
    assert (GENERATION.type_name, RESULT.type_name) == (GENERATION_TYPE, RESULT_TYPE)
