"""One case rule everywhere: APR 20 has cases 1-3, PUMA-560 one case, 0, also named 1."""

from __future__ import annotations

import numpy as np
import pytest

from balancing_dev.parameters import get_parameter, set_parameters
from balancing_dev.runs import optimizer_client_node, result_of, ros_args, trigger
from balancing_dev.waits import call, spin_until, wait_for_service
from balancing_ros.models import ModelInputError, get_model
from balancing_ros.service.model_service import ModelService, canonical_case
from balancing_ros.service.runs import RunConfig


@pytest.mark.parametrize(
    ("model", "case_id", "case"),
    [("apr20", 1, 1), ("apr20", 3, 3), ("puma560", 0, 0), ("puma560", 1, 0)],
)
def test_a_known_case_names_its_case(model, case_id, case) -> None:
    assert canonical_case(model, case_id) == case
    assert RunConfig(model=model, case_id=case_id).effective_case == case


@pytest.mark.parametrize(("model", "case_id"), [("apr20", 0), ("apr20", 4), ("puma560", 2)])
def test_an_unknown_case_is_refused_with_the_rule(model, case_id) -> None:
    with pytest.raises(ModelInputError, match="puma560: case_id 0 \\(1 names the same case\\)"):
        canonical_case(model, case_id)
    reply = ModelService().describe(model, case_id)
    assert not reply.success and f"no case_id {case_id}" in reply.message


def test_the_model_node_serves_puma560_as_case_0_and_1(processes, make_node) -> None:
    from balancing_interfaces.srv import EvaluateDesigns

    server = processes.start("balancing-model-node")
    node = make_node("case_client")
    client = node.create_client(EvaluateDesigns, "/balancing_model/evaluate")
    wait_for_service(client, server)
    model = get_model("puma560")
    designs = np.random.default_rng(3).uniform(model.lower_bounds, model.upper_bounds, (5, 4))
    expected = model.evaluate(designs).objectives.ravel()
    for case_id in (0, 1):
        request = EvaluateDesigns.Request(
            model="puma560", case_id=case_id, n_variables=4, designs=designs.ravel().tolist()
        )
        reply = call(node, client, request)
        assert reply.success, reply.message
        np.testing.assert_array_equal(reply.objectives, expected)
    refused = call(node, client, EvaluateDesigns.Request(model="puma560", case_id=2, n_variables=4))
    assert not refused.success and "1 names the same case" in refused.message


def test_the_optimiser_takes_puma560s_case_0_as_a_ros_user_sets_it(processes, make_node) -> None:
    server = processes.start(
        "balancing-optimizer-node",
        *ros_args("-p", "population_size:=6", "-p", "generations:=2", "-p", "algorithm:=ga"),
    )
    node = optimizer_client_node(make_node, "case_rule_client")
    wait_for_service(node.set_params, server)
    wait_for_service(node.start, server)
    # one parameter at a time, as `ros2 param set` does: apr20 case 1 -> puma560 -> case 0
    (model,) = set_parameters(node, model="puma560")
    assert model.successful, model.reason
    (case,) = set_parameters(node, case_id=0)
    assert case.successful, case.reason
    (back,) = set_parameters(node, model="apr20")
    assert not back.successful and "apr20 has no case_id 0" in back.reason
    (other,) = set_parameters(node, case_id=2)
    assert not other.successful and "puma560 has no case_id 2" in other.reason
    assert get_parameter(node, "model") == "puma560" and get_parameter(node, "case_id") == 0

    spin_until(node, lambda: False, 0.5)  # let the result subscription match
    reply = trigger(node, node.start)
    assert reply.success, reply.message
    result = result_of(node, reply.message)
    assert result.status == "succeeded" and result.model == "puma560" and result.case_id == 0
    (one,) = set_parameters(node, case_id=1)
    (apr20,) = set_parameters(node, model="apr20")
    assert one.successful and apr20.successful, (one.reason, apr20.reason)
