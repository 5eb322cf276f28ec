"""Extreme parameter values, at start-up and at run time: refused with a reason, no node dies.

Every numeric parameter of both nodes (read from the running node's parameter services) is
set to huge, tiny, negative, NaN and infinite values by hypothesis, through the real parameter
services and as ``-p name:=value`` at start-up.
"""

from __future__ import annotations

import math
import time

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from balancing_dev.processes import log_of
from balancing_dev.runs import ros_args
from balancing_dev.waits import call, spin_until, wait_for_service

NODES = {
    "balancing-model-node": "/balancing_model",
    "balancing-optimizer-node": "/balancing_optimizer",
}

SPECIAL_FLOATS = [1e300, -1e300, 1e160, 1e-300, -1e-300, 5e-324, 0.0, -1.0, 1.7976931348623157e308]
FLOATS = st.sampled_from([*SPECIAL_FLOATS, math.nan, math.inf, -math.inf]) | st.floats()
INTEGERS = st.sampled_from([0, -1, 1, 2**63 - 1, -(2**63), 10**12]) | st.integers(
    -(2**63), 2**63 - 1
)


class ParameterClient:
    """Clients of one node's parameter services, on the test's node."""

    def __init__(self, node, server: str) -> None:
        from rcl_interfaces.srv import (
            DescribeParameters,
            GetParameters,
            ListParameters,
            SetParameters,
        )

        self.node = node
        self.list = node.create_client(ListParameters, f"{server}/list_parameters")
        self.describe = node.create_client(DescribeParameters, f"{server}/describe_parameters")
        self.get = node.create_client(GetParameters, f"{server}/get_parameters")
        self.set = node.create_client(SetParameters, f"{server}/set_parameters")

    def wait(self, proc) -> None:
        for client in (self.list, self.describe, self.get, self.set):
            wait_for_service(client, proc)

    def numeric(self) -> dict[str, int]:
        """Name -> ParameterType of every integer, double and double-array parameter."""
        from rcl_interfaces.msg import ParameterType
        from rcl_interfaces.srv import DescribeParameters, ListParameters

        names = call(self.node, self.list, ListParameters.Request()).result.names
        described = call(self.node, self.describe, DescribeParameters.Request(names=names))
        numeric = (
            ParameterType.PARAMETER_INTEGER,
            ParameterType.PARAMETER_DOUBLE,
            ParameterType.PARAMETER_DOUBLE_ARRAY,
        )
        return {d.name: d.type for d in described.descriptors if d.type in numeric}

    def value(self, name: str) -> object:
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        reply = call(self.node, self.get, GetParameters.Request(names=[name]), timeout=30.0)
        return parameter_value_to_python(reply.values[0])

    def set_value(self, name: str, value: object) -> object:
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        request = SetParameters.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg()]
        )
        (result,) = call(self.node, self.set, request, timeout=30.0).results
        return result


def values_of(kind: int) -> st.SearchStrategy:
    from rcl_interfaces.msg import ParameterType

    if kind == ParameterType.PARAMETER_INTEGER:
        return INTEGERS
    if kind == ParameterType.PARAMETER_DOUBLE:
        return FLOATS
    return st.lists(FLOATS, max_size=6)


def same(a: object, b: object) -> bool:
    """Equal, with NaN equal to NaN (also inside lists)."""
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


@pytest.mark.parametrize("entry_point", list(NODES))
def test_the_papers_overflow_is_refused_at_run_time_and_start_up(entry_point, processes, make_node):
    server = processes.start(entry_point)
    params = ParameterClient(make_node("overflow_client"), NODES[entry_point])
    params.wait(server)
    before = params.value("puma560.params.l1")
    refused = params.set_value("puma560.params.l1", 1e300)
    assert not refused.successful
    assert "puma560" in refused.reason and "OverflowError" in refused.reason, refused.reason
    assert params.value("puma560.params.l1") == before
    assert server.poll() is None

    started = processes.start(entry_point, *ros_args("-p", "puma560.params.l1:=1e300"))
    assert started.wait(60) == 2
    out = log_of(started)
    assert out.startswith("error: invalid ") and "OverflowError" in out
    assert len(out.strip().splitlines()) == 1 and "Traceback" not in out


@pytest.mark.parametrize("entry_point", list(NODES))
def test_fuzzed_parameters_at_run_time_are_set_or_refused_and_the_node_serves(
    entry_point, processes, make_node
):
    server = processes.start(entry_point)
    params = ParameterClient(make_node("fuzz_client"), NODES[entry_point])
    params.wait(server)
    numeric = params.numeric()
    assert "puma560.params.l1" in numeric and "apr20.grid" in numeric

    @settings(
        max_examples=120,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(data=st.data())
    def set_one(data) -> None:
        name = data.draw(st.sampled_from(sorted(numeric)))
        value = data.draw(values_of(numeric[name]))
        before = params.value(name)
        result = params.set_value(name, value)
        after = params.value(name)
        if result.successful:
            assert same(after, value), (name, value, after)
        else:
            assert result.reason, (name, value)
            assert same(after, before), (name, value, before, after)
        assert server.poll() is None, log_of(server)

    set_one()
    assert server.poll() is None
    assert_still_serves(entry_point, params)


def assert_still_serves(entry_point: str, params: ParameterClient) -> None:
    """The node answers its own services after the fuzz."""
    node = params.node
    if entry_point == "balancing-model-node":
        from balancing_interfaces.srv import DescribeModel

        describe = node.create_client(DescribeModel, "/balancing_model/describe")
        reply = call(node, describe, DescribeModel.Request(model="apr20", case_id=1))
        assert reply.success, reply.message
        return
    from std_srvs.srv import Trigger

    start = node.create_client(Trigger, "/balancing_optimizer/start")
    reply = call(node, start, Trigger.Request())
    assert reply.message  # a run id, or why the fuzzed configuration cannot run
    if reply.success:
        cancel = node.create_client(Trigger, "/balancing_optimizer/cancel")
        call(node, cancel, Trigger.Request())


def parameter_text(value: object) -> str:
    """A value as ``-p name:=TEXT`` gives it (YAML)."""
    if isinstance(value, list):
        return "[" + ", ".join(parameter_text(v) for v in value) + "]"
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        text = repr(value)
        return text if any(c in text for c in ".en") else text + ".0"
    return str(value)


def up_or_exited(proc, params: ParameterClient, timeout: float = 60.0) -> bool:
    """Wait until the process answers on its parameter service (True) or has exited (False).

    Seeing the service is not enough: under load the graph can still show the service of the
    node the test stopped before, which never answers; only an answer counts.
    """
    from rcl_interfaces.srv import ListParameters

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            return False
        if params.list.wait_for_service(timeout_sec=0.2):
            future = params.list.call_async(ListParameters.Request())
            if spin_until(params.node, future.done, 2.0):
                return True
            params.list.remove_pending_request(future)
    pytest.fail(f"neither up nor exited after {timeout} s:\n{log_of(proc)}")


@pytest.mark.parametrize("entry_point", list(NODES))
def test_fuzzed_parameters_at_start_up_start_the_node_or_exit_2_with_a_reason(
    entry_point, processes, make_node
):
    first = processes.start(entry_point)
    params = ParameterClient(make_node("startup_client"), NODES[entry_point])
    params.wait(first)
    numeric = params.numeric()
    processes.stop(first)
    spin_until(params.node, lambda: not params.list.service_is_ready(), 10.0)

    @settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(data=st.data())
    @example(data=None)
    def start_with(data) -> None:
        if data is None:
            chosen = {"puma560.params.l1": 1e300}
        else:
            names = data.draw(st.lists(st.sampled_from(sorted(numeric)), min_size=1, max_size=3))
            chosen = {name: data.draw(values_of(numeric[name])) for name in names}
        args = [a for n, v in chosen.items() for a in ("-p", f"{n}:={parameter_text(v)}")]
        proc = processes.start(entry_point, *ros_args(*args))
        if up_or_exited(proc, params):
            assert processes.stop(proc) == 0, log_of(proc)
            spin_until(params.node, lambda: not params.list.service_is_ready(), 10.0)
        else:
            out = log_of(proc)
            assert proc.returncode == 2, (chosen, out)
            # a list rcl itself cannot parse (a subnormal among numbers reads as text) also gets
            # rcl's own log line before the node's
            lines = out.strip().splitlines()
            if len(lines) == 2 and "[rcl]: Failed to parse global arguments" in lines[0]:
                lines = lines[1:]
            assert len(lines) == 1 and lines[0].startswith("error: invalid"), (chosen, out)
            assert "Traceback" not in out, out

    start_with()
