"""A remote run checks the model nodes' model by its complete fingerprint (real processes)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from balancing_dev.parameters import set_parameters
from balancing_dev.runs import (
    REMOTE_RUN,
    optimizer_starter,
    result_of,
    trigger,
    wait_for_model_nodes,
)
from balancing_ros.service.model_identity import model_from_settings

ROOT = Path(__file__).resolve().parent.parent
PARAMS = ROOT / "config" / "urdf_puma560.yaml"
URDF = ("--params-file", str(PARAMS), "-p", f"urdf.file:={ROOT / 'config/puma560_two_link.urdf'}")
OTHER_COUNTERWEIGHTS = {
    "urdf.counterweight_mass_bounds": [0.0, 5.0, 0.0, 5.0],
    "urdf.counterweight_directions": [1.0, 0.0, 0.0, 1.0, 0.0, 0.0],
}


def test_a_model_node_with_other_counterweights_fails_the_run_at_its_start(
    processes, make_node
) -> None:
    from balancing_interfaces.msg import RunResult

    other = [a for k, v in OTHER_COUNTERWEIGHTS.items() for a in ("-p", f"{k}:={v}")]
    model = processes.start("balancing-model-node", "--ros-args", *URDF, *other)
    node = optimizer_starter(processes, make_node)(*URDF, *REMOTE_RUN, "-p", "generations:=3")
    wait_for_model_nodes(node, {"/balancing_model": model})
    reply = trigger(node, node.start)
    assert reply.success, reply.message
    result = result_of(node, reply.message)
    assert result.status == "failed" and result.generations == 0 and result.evaluations == 0
    assert result.error_code == RunResult.ERROR_MODEL_MISMATCH, result.message
    assert '"counterweights"' in result.message and "/balancing_model" in result.message

    # the same counterweights on the optimiser: the run succeeds, and its settings rebuild the
    # model the node evaluated
    changed = set_parameters(node, **OTHER_COUNTERWEIGHTS)
    assert all(r.successful for r in changed), [r.reason for r in changed]
    again = trigger(node, node.start)
    assert again.success, again.message
    done = result_of(node, again.message)
    assert done.status == "succeeded" and done.error_code == RunResult.ERROR_NONE, done.message
    rebuilt = model_from_settings(done.settings)
    objectives = rebuilt.evaluate(np.array(done.best_parameters)).objectives[0]
    np.testing.assert_allclose(objectives, done.best_objectives, rtol=1e-12, atol=0.0)
    assert model.poll() is None and node.server.poll() is None


def test_a_urdf_file_switched_during_a_remote_run_fails_it(processes, make_node, tmp_path) -> None:
    """The model node's urdf.file changes to a copy with a heavier link: "changed during the
    run", although the joints and their limits are the same."""
    from balancing_interfaces.msg import RunResult

    from balancing_dev.parameters import model_parameters_client, set_model_parameters
    from balancing_dev.waits import spin_until

    heavier = tmp_path / "heavier.urdf"
    text = (ROOT / "config" / "puma560_two_link.urdf").read_text()
    heavier.write_text(text.replace('<mass value="6"/>', '<mass value="7.5"/>'))
    model = processes.start("balancing-model-node", "--ros-args", *URDF)
    node = optimizer_starter(processes, make_node)(*URDF, *REMOTE_RUN, "-p", "generations:=1000000")
    wait_for_model_nodes(node, {"/balancing_model": model})
    reply = trigger(node, node.start)
    assert reply.success, reply.message
    assert spin_until(node, lambda: len(node.reports) >= 3, 60.0)
    client = model_parameters_client(node)
    (switched,) = set_model_parameters(node, client, **{"urdf.file": str(heavier)})
    assert switched.successful, switched.reason
    result = result_of(node, reply.message, timeout=60.0)
    assert result.status == "failed" and "changed during the run" in result.message
    assert result.error_code == RunResult.ERROR_MODEL_MISMATCH
    assert model.poll() is None and node.server.poll() is None
