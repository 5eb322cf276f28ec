"""The model node in a real process: evaluation, description, bad input, parameters, signals."""

from __future__ import annotations

import math
import signal

import numpy as np
import pytest

from balancing_dev.model_clients import evaluate, model_client_node, random_designs
from balancing_dev.parameters import get_parameter, set_parameter
from balancing_dev.waits import call, wait_for_service
from balancing_ros.models import get_model


@pytest.fixture(scope="module")
def model_node(module_processes, module_make_node):
    """A running model node (small batch limits) and a client node with its service clients."""
    server = module_processes.start(
        "balancing-model-node",
        "--ros-args",
        "-p",
        "max_designs:=2000",
        "-p",
        "max_load_values:=100000",
    )
    return model_client_node(module_make_node, "model_test_client", server)


def assert_serves_correctly(node) -> None:
    """A good request still gets the right answer."""
    model = get_model("apr20", case=3)
    designs = random_designs(model, 4, seed=1)
    reply = evaluate(node, "apr20", 3, designs)
    assert reply.success, reply.message
    np.testing.assert_array_equal(reply.objectives, model.evaluate(designs).objectives.ravel())


@pytest.mark.parametrize(
    ("name", "case_id", "settings"),
    [
        ("apr20", 1, {"case": 1}),
        ("apr20", 2, {"case": 2}),
        ("apr20", 3, {"case": 3}),
        ("puma560", 0, {}),
    ],
)
def test_evaluate_and_describe_match_the_core(model_node, name, case_id, settings) -> None:
    from balancing_interfaces.srv import DescribeModel

    model = get_model(name, **settings)
    designs = random_designs(model, 7)
    reply = evaluate(model_node, name, case_id, designs, loads=True)
    assert reply.success, reply.message
    core = model.evaluate(designs, return_loads=True)
    assert reply.n_designs == 7 and reply.n_objectives == model.n_objectives
    np.testing.assert_array_equal(np.reshape(reply.objectives, (7, -1)), core.objectives)
    np.testing.assert_array_equal(reply.violations, core.violations)
    assert list(reply.loads_shape) == list(core.loads.shape)
    np.testing.assert_array_equal(np.reshape(reply.loads, core.loads.shape), core.loads)
    assert list(reply.load_names) == list(model.load_names)

    described = call(
        model_node, model_node.describe, DescribeModel.Request(model=name, case_id=case_id)
    )
    assert described.success, described.message
    assert list(described.variable_names) == list(model.variable_names)
    np.testing.assert_array_equal(described.lower_bounds, model.lower_bounds)
    np.testing.assert_array_equal(described.upper_bounds, model.upper_bounds)
    assert described.n_points == model.n_points
    described_fixed = zip(
        described.fixed_parameter_names, described.fixed_parameter_values, strict=True
    )
    assert dict(described_fixed) == model.fixed_parameters()


INVALID, TOO_LARGE = 1, 3  # EvaluateDesigns.Response.ERROR_INVALID_REQUEST, ERROR_TOO_LARGE
BAD_REQUESTS = {
    "unknown model": ("scara", 1, np.ones((1, 12)), None, "unknown model", INVALID),
    "unknown apr20 case": ("apr20", 4, np.ones((1, 12)), None, "case", INVALID),
    "puma560 case": ("puma560", 2, np.ones((1, 4)), None, "case", INVALID),
    "zero designs": ("apr20", 1, np.zeros((0, 12)), 12, "empty", INVALID),
    "length does not divide": ("apr20", 1, np.ones(13), 12, "multiple", INVALID),
    "length does not match model": ("apr20", 1, np.ones((2, 6)), 6, "12 design variables",
                                    INVALID),
    "zero n_variables": ("apr20", 1, np.ones(12), 0, "n_variables", INVALID),
    "nan": ("apr20", 1, np.full((1, 12), np.nan), None, "finite", INVALID),
    "inf": ("puma560", 0, np.array([[0.1, 0.1, np.inf, 1.0]]), None, "finite", INVALID),
    "too many designs": ("apr20", 1, np.ones((2001, 12)), None, "limit", TOO_LARGE),
}  # fmt: skip


@pytest.mark.parametrize("case", list(BAD_REQUESTS), ids=list(BAD_REQUESTS))
def test_bad_evaluate_requests_fail_clearly_and_the_node_keeps_serving(model_node, case) -> None:
    name, case_id, designs, n_variables, fragment, code = BAD_REQUESTS[case]
    reply = evaluate(model_node, name, case_id, designs, n_variables)
    assert not reply.success
    assert fragment in reply.message
    assert reply.error_code == code, reply.message
    assert len(reply.objectives) == 0
    assert_serves_correctly(model_node)


def test_loads_on_a_large_batch_are_refused_but_objectives_are_served(model_node) -> None:
    model = get_model("puma560")
    designs = random_designs(model, 200)
    refused = evaluate(model_node, "puma560", 0, designs, loads=True)
    assert not refused.success and "loads" in refused.message and "at most" in refused.message
    assert refused.error_code == TOO_LARGE
    served = evaluate(model_node, "puma560", 0, designs, loads=False)
    assert served.success and len(served.loads) == 0
    assert_serves_correctly(model_node)


def test_a_model_that_is_not_configured_is_unavailable_and_the_node_keeps_serving(
    model_node,
) -> None:
    from balancing_interfaces.srv import DescribeModel

    unavailable = 4  # ERROR_MODEL_UNAVAILABLE of EvaluateDesigns and DescribeModel
    described = call(
        model_node, model_node.describe, DescribeModel.Request(model="urdf", case_id=0)
    )
    assert not described.success and described.error_code == unavailable, described.message
    reply = evaluate(model_node, "urdf", 0, np.ones((1, 4)), 4)
    assert not reply.success and reply.error_code == unavailable, reply.message
    assert_serves_correctly(model_node)


def test_designs_outside_the_bounds_are_evaluated_with_a_violation(model_node) -> None:
    model = get_model("apr20", case=1)
    designs = random_designs(model, 2)
    designs[1, 0] = model.upper_bounds[0] * 10.0
    reply = evaluate(model_node, "apr20", 1, designs)
    assert reply.success
    assert reply.violations[1] > reply.violations[0]
    assert math.isfinite(reply.objectives[1])


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("apr20.grid", 1),
        ("apr20.constraints", "springs-only"),
        ("puma560.variant", "guess"),
        ("puma560.engine", "fortran"),
        ("puma560.step_deg", 0.0),
        ("apr20.params.m5", -3.0),
        ("puma560.params.m1", -1.0),
        ("max_designs", 0),
    ],
)
def test_invalid_parameter_updates_are_refused_and_the_old_value_stays(
    model_node, name, value
) -> None:
    before = get_parameter(model_node, name)
    result = set_parameter(model_node, name, value)
    assert not result.successful
    assert result.reason
    assert get_parameter(model_node, name) == before
    assert_serves_correctly(model_node)


def test_a_valid_parameter_update_changes_the_served_model(model_node) -> None:
    from balancing_interfaces.srv import DescribeModel

    assert set_parameter(model_node, "apr20.grid", 5).successful
    described = call(
        model_node, model_node.describe, DescribeModel.Request(model="apr20", case_id=1)
    )
    assert described.n_points == 25
    model = get_model("apr20", case=1, grid=5)
    designs = random_designs(model, 3)
    reply = evaluate(model_node, "apr20", 1, designs)
    np.testing.assert_array_equal(reply.objectives, model.evaluate(designs).objectives.ravel())


def test_the_puma560_engine_is_a_parameter_and_chooses_the_kernel(model_node) -> None:
    assert get_parameter(model_node, "puma560.engine") == "auto"
    assert get_model("puma560", engine="numpy").engine == "numpy"
    designs = random_designs(get_model("puma560"), 5, seed=2)
    try:
        for engine in ("numpy", "numba"):
            assert set_parameter(model_node, "puma560.engine", engine).successful
            assert get_parameter(model_node, "puma560.engine") == engine
            reply = evaluate(model_node, "puma560", 0, designs)
            assert reply.success, reply.message
            core = get_model("puma560", engine=engine).evaluate(designs).objectives.ravel()
            np.testing.assert_allclose(reply.objectives, core, rtol=1e-12)
    finally:
        set_parameter(model_node, "puma560.engine", "auto")


def test_balanced_description_builds_a_design_into_the_robot(model_node) -> None:
    from balancing_interfaces.srv import BalancedDescription

    from balancing_ros.export.balanced_urdf import describe_design

    client = model_node.create_client(BalancedDescription, "/balancing_model/balanced_description")
    wait_for_service(client, model_node.server)
    design = [0.1, 0.12, 18.0, 5.0]
    assert set_parameter(model_node, "counterweight_density", 2700.0).successful
    try:
        reply = call(
            model_node, client, BalancedDescription.Request(model="puma560", design=design)
        )
    finally:
        set_parameter(model_node, "counterweight_density", 7850.0)
    assert reply.success, reply.message
    assert reply.urdf == describe_design(get_model("puma560"), design, density=2700.0).urdf
    assert reply.springs_yaml == "" and reply.settings_hash
    wrong = BalancedDescription.Request(model="puma560", design=design[:3])
    refused = call(model_node, client, wrong)
    assert (refused.success, refused.error_code, refused.urdf) == (False, 1, "")
    assert "3 values" in refused.message
    again = call(model_node, client, BalancedDescription.Request(model="puma560", design=design))
    assert again.success and again.urdf == describe_design(get_model("puma560"), design).urdf


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signals_shut_the_model_node_down_cleanly(processes, make_node, sig) -> None:
    from balancing_interfaces.srv import EvaluateDesigns

    server = processes.start("balancing-model-node")
    node = make_node("signal_client")
    wait_for_service(node.create_client(EvaluateDesigns, "/balancing_model/evaluate"), server)
    assert processes.stop(server, sig) == 0
