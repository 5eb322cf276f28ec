"""Optimiser clients for tests: run arguments, client nodes, starting runs, their results."""

from __future__ import annotations

from typing import Any

import pytest

from balancing_dev.waits import (
    EVENT_TIMEOUT,
    call,
    spin_until,
    subscriptions_matched,
    wait_for_service,
)


def start_run(node: Any, client: Any, tries: int = 4, per_try: float = 30.0) -> str:
    """Trigger an optimiser's ``~/start`` and return the run id it gives.

    A reply can be lost while the service's reply path is still being discovered, so the
    request is sent again (``per_try`` seconds per try). After a lost reply the optimiser's
    ``~/generation`` is watched: a retry that is refused takes the run whose reports arrive
    (the node runs one run at a time: the run of our own first request). Tests that need a
    refusal's code use the ``~/optimize`` action, whose RunResult carries it.
    """
    from balancing_interfaces.msg import GenerationReport
    from std_srvs.srv import Trigger

    from balancing_ros.nodes.qos import GENERATION_QOS

    live: list[str] = []
    watch = None
    try:
        for _ in range(tries):
            future = client.call_async(Trigger.Request())
            if spin_until(node, future.done, per_try):
                reply = future.result()
                if watch is not None and not reply.success:
                    assert spin_until(node, lambda: bool(live), per_try), reply.message
                    return live[0]
                assert reply.success, reply.message
                return reply.message
            client.remove_pending_request(future)
            if watch is None:  # from now on, a live run's reports name it
                topic = f"{client.srv_name.rsplit('/', 1)[0]}/generation"
                watch = node.create_subscription(
                    GenerationReport, topic, lambda m: live.append(m.run_id), GENERATION_QOS
                )
        pytest.fail(f"no reply from {client.srv_name} in {tries} tries of {per_try} s")
    finally:
        if watch is not None:
            node.destroy_subscription(watch)


def optimizer_starter(processes, make_node):
    """start(*params): a running optimiser node and a client node with its services and
    subscriptions."""

    def start(*params: str):
        server = processes.start("balancing-optimizer-node", *ros_args(*params))
        node = optimizer_client_node(make_node, f"fault_client_{len(processes.started)}")
        node.server = server
        wait_for_service(node.start, server)
        wait_for_service(node.set_params, server)
        assert spin_until(node, lambda: subscriptions_matched(node), EVENT_TIMEOUT)
        return node

    return start


def trigger(node, client):
    from std_srvs.srv import Trigger

    return call(node, client, Trigger.Request())


def result_of(node, run_id: str, timeout: float = 300.0):
    assert spin_until(node, lambda: any(r.run_id == run_id for r in node.results), timeout), (
        f"no result for {run_id}"
    )
    result = next(r for r in node.results if r.run_id == run_id)
    if result.reports_published:  # the topics arrive independently: wait for the last report
        spin_until(
            node,
            lambda: any(
                r.run_id == run_id and r.generation == result.generations for r in node.reports
            ),
            EVENT_TIMEOUT,
        )
    return result


def wait_for_model_nodes(node, servers: dict) -> None:
    """Wait until the model nodes serve (a run gives them only remote_timeout to answer)."""
    from balancing_interfaces.srv import EvaluateDesigns

    for name, proc in servers.items():
        wait_for_service(node.create_client(EvaluateDesigns, f"{name}/evaluate"), proc)


# A killed model node is dropped after remote_timeout: long enough for a live one to answer on a
# loaded machine.
REMOTE_RUN = ("-p", "evaluator:=remote", "-p", "remote_timeout:=30.0", "-p", "population_size:=20")


def ros_args(*params: str) -> list[str]:
    return ["--ros-args", *params]


def optimizer_client_node(make_node, name: str):
    """A client node subscribed to the optimiser's topics (reports, results), with clients of
    its services (start, cancel, set_params, get_params)."""
    from balancing_interfaces.msg import GenerationReport, RunResult
    from rcl_interfaces.srv import GetParameters, SetParameters
    from std_srvs.srv import Trigger

    from balancing_ros.nodes.qos import GENERATION_QOS, RESULT_QOS

    node = make_node(name)
    node.reports, node.results = [], []
    node.create_subscription(
        GenerationReport, "/balancing_optimizer/generation", node.reports.append, GENERATION_QOS
    )
    node.create_subscription(
        RunResult, "/balancing_optimizer/result", node.results.append, RESULT_QOS
    )
    node.start = node.create_client(Trigger, "/balancing_optimizer/start")
    node.cancel = node.create_client(Trigger, "/balancing_optimizer/cancel")
    node.set_params = node.create_client(SetParameters, "/balancing_optimizer/set_parameters")
    node.get_params = node.create_client(GetParameters, "/balancing_optimizer/get_parameters")
    return node


def run_complete(node, run_id: str) -> bool:
    """The run's result and its last generation report (the topics arrive independently)."""
    result = next((r for r in node.results if r.run_id == run_id), None)
    return result is not None and any(
        r.run_id == run_id and r.generation == result.generations for r in node.reports
    )
