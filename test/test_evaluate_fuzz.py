"""Fuzz the evaluation request decoding and the core's validation with hypothesis.

Whatever a request holds, the reply is either success with valid numbers or a failure with a
message; no exception escapes (in-process on ModelService, and through a running model node).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from balancing_dev.waits import call, wait_for_service
from balancing_ros.service.model_service import ModelService, ModelSettings

MODEL_NAMES = st.sampled_from(
    ["apr20", "puma560", "urdf", "", "APR20", "puma", "apr20\x00", "../x"]
) | st.text(max_size=12)
CASES = st.integers(min_value=0, max_value=255)
N_VARIABLES = st.sampled_from([0, 1, 4, 11, 12, 13]) | st.integers(min_value=0, max_value=2**32 - 1)
VALUES = st.floats(allow_nan=True, allow_infinity=True, width=64) | st.floats(-1e3, 1e3)
DESIGNS = st.lists(VALUES, max_size=60)


def check_reply(reply) -> None:
    if reply.success:
        assert reply.message == ""
        assert reply.n_designs >= 1
        assert len(reply.objectives) == reply.n_designs * reply.n_objectives
        assert len(reply.violations) == reply.n_designs
        # a success carries numbers: no NaN or infinite objective, loads or violation
        assert all(math.isfinite(v) for v in reply.objectives), list(reply.objectives)
        assert all(math.isfinite(v) and v >= 0.0 for v in reply.violations)
        assert np.all(np.isfinite(np.asarray(reply.loads, dtype=np.float64)))
    else:
        assert reply.message
        assert len(reply.objectives) == 0


@pytest.fixture(scope="module")
def service() -> ModelService:
    return ModelService(ModelSettings(max_designs=50, max_load_values=5000))


@settings(
    max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(MODEL_NAMES, CASES, N_VARIABLES, DESIGNS, st.booleans())
def test_model_service_never_raises(service, model, case_id, n_variables, designs, loads) -> None:
    check_reply(service.evaluate(model, case_id, n_variables, designs, loads))


@settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    st.sampled_from([("apr20", 1, 12), ("apr20", 3, 12), ("puma560", 0, 4)]),
    st.integers(min_value=1, max_value=20),
    st.floats(-1e6, 1e6),
)
def test_finite_designs_of_the_right_shape_always_evaluate(service, target, n, scale) -> None:
    model, case_id, n_variables = target
    designs = np.random.default_rng(n).standard_normal(n * n_variables) * scale
    reply = service.evaluate(model, case_id, n_variables, designs)
    assert reply.success, reply.message
    check_reply(reply)


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    st.sampled_from([("apr20", 2, 12), ("puma560", 0, 4)]),
    st.integers(min_value=1, max_value=5),
    st.data(),
)
def test_right_shaped_designs_with_any_values(service, target, n, data) -> None:
    """Extreme finite values are refused with a message or give finite objectives."""
    model, case_id, n_variables = target
    designs = data.draw(st.lists(VALUES, min_size=n * n_variables, max_size=n * n_variables))
    reply = service.evaluate(model, case_id, n_variables, designs)
    check_reply(reply)
    if reply.success:
        assert np.all(np.isfinite(reply.objectives)) and np.all(np.isfinite(reply.violations))
    else:
        assert "finite" in reply.message or "within" in reply.message


def test_fuzzed_requests_through_a_running_model_node(module_processes, module_make_node) -> None:
    from balancing_interfaces.srv import EvaluateDesigns

    server = module_processes.start("balancing-model-node")
    node = module_make_node("fuzz_client")
    client = node.create_client(EvaluateDesigns, "/balancing_model/evaluate")
    wait_for_service(client, server)

    @settings(max_examples=60, deadline=None)
    @given(MODEL_NAMES, CASES, N_VARIABLES, DESIGNS, st.booleans())
    def fuzz(model, case_id, n_variables, designs, loads) -> None:
        request = EvaluateDesigns.Request(
            model=model,
            case_id=case_id,
            n_variables=n_variables,
            designs=designs,
            return_loads=loads,
        )
        check_reply(call(node, client, request, timeout=60.0))

    fuzz()
    assert server.poll() is None
