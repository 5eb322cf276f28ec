"""No URDF kills a node and no grid wedges it: the model and optimiser nodes in real processes.

Before the check, ``urdf.file`` naming the UR5 with a loop made the node die with SIGSEGV,
``/dev/zero`` grew it until the kernel killed it, a FIFO blocked it, and ``urdf.step_deg`` 0.01
held it (and a puma560 request sent meanwhile) for 36 s.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from balancing_dev.model_clients import evaluate, model_client_node
from balancing_dev.parameters import get_parameter
from balancing_dev.processes import log_of, publish_description
from balancing_dev.runs import start_run
from balancing_dev.urdf_texts import (
    LOOP,
    NAN_MASS,
    SECOND_PARENT,
    UR5,
    UR5_DESIGNS,
    UR5_PARAMETERS,
    example_robot_urdf,
    forearm,
)
from balancing_dev.waits import call, spin_until, until, wait_for_service
from balancing_ros.models import get_model
from balancing_ros.models.urdf import settings_from_parameters

UR5_FILE = example_robot_urdf("ur5_robot.urdf")
BAD_TEXTS = {
    "loop": (LOOP, "the joints form a loop"),
    "second_parent": (SECOND_PARENT, "link 'forearm_link' has 2 parents"),
    "nan_mass": (NAN_MASS, "link 'forearm_link': the mass must be a finite number"),
    "negative_mass": (forearm(mass="-3"), "link 'forearm_link': mass -3 kg is not physical"),
}


def params_file(folder: Path, **urdf: object) -> Path:
    """A params file of the UR5 problem (``urdf.*``) with these settings added."""
    path = folder / "ur5.yaml"
    document = {"/**": {"ros__parameters": {"urdf": UR5_PARAMETERS | urdf}}}
    path.write_text(yaml.safe_dump(document))
    return path


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory) -> dict[str, tuple[str, str]]:
    """Name -> (path, what the refusal says) of URDF files no node may be hurt by."""
    folder = tmp_path_factory.mktemp("bad_urdfs")
    out = {}
    for name, (text, fragment) in BAD_TEXTS.items():
        (folder / f"{name}.urdf").write_text(text)
        out[name] = (str(folder / f"{name}.urdf"), fragment)
    os.mkfifo(folder / "fifo.urdf")
    out["fifo"] = (str(folder / "fifo.urdf"), "is a FIFO")
    out["dev_zero"] = ("/dev/zero", "is a device")
    return out


@pytest.fixture(scope="module")
def ur5_node(module_processes, module_make_node, tmp_path_factory):
    """A model node serving the UR5 problem from its file."""
    folder = tmp_path_factory.mktemp("ur5_model")
    server = module_processes.start(
        "balancing-model-node",
        "--ros-args",
        "--params-file",
        str(params_file(folder, file=str(UR5_FILE))),
    )
    return model_client_node(module_make_node, "ur5_guard_client", server)


def ur5_objectives(xml: str = UR5) -> np.ndarray:
    model = get_model("urdf", description=xml, **settings_from_parameters(UR5_PARAMETERS))
    return model.evaluate(np.array(UR5_DESIGNS)).objectives


def assert_serves_ur5(node, xml: str = UR5) -> None:
    reply = evaluate(node, "urdf", 0, np.array(UR5_DESIGNS))
    assert reply.success, reply.message
    got = np.reshape(reply.objectives, (len(UR5_DESIGNS), -1))
    np.testing.assert_allclose(got, ur5_objectives(xml), rtol=1e-12)
    assert node.server.poll() is None


def set_parameters(node, **values: object):
    """Set parameters at once (one update); the results, one per parameter."""
    from rcl_interfaces.srv import SetParametersAtomically
    from rclpy.parameter import Parameter

    params = [Parameter(name, value=value).to_parameter_msg() for name, value in values.items()]
    if not hasattr(node, "set_atomically"):
        service = node.set_params.srv_name.replace("set_parameters", "set_parameters_atomically")
        node.set_atomically = node.create_client(SetParametersAtomically, service)
        wait_for_service(node.set_atomically)
    return call(
        node, node.set_atomically, SetParametersAtomically.Request(parameters=params)
    ).result


@pytest.mark.parametrize("name", [*BAD_TEXTS, "fifo", "dev_zero"])
def test_the_model_node_refuses_a_bad_urdf_file_and_keeps_serving(ur5_node, bad_files, name):
    path, fragment = bad_files[name]
    result = set_parameters(ur5_node, **{"urdf.file": path})
    assert not result.successful and fragment in result.reason, result.reason
    assert get_parameter(ur5_node, "urdf.file") == str(UR5_FILE)
    assert_serves_ur5(ur5_node)


def test_the_model_node_refuses_a_bad_urdf_description(ur5_node) -> None:
    result = set_parameters(ur5_node, **{"urdf.file": "", "urdf.description": LOOP})
    assert not result.successful and "the joints form a loop" in result.reason, result.reason
    assert get_parameter(ur5_node, "urdf.description") == ""
    assert_serves_ur5(ur5_node)


def test_a_huge_grid_is_refused_at_once_and_puma560_is_served_meanwhile(ur5_node) -> None:
    """urdf.step_deg 0.01: 18001 x 36001 grid points over 2 joints, refused with the number."""
    from balancing_interfaces.srv import EvaluateDesigns
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    started = time.monotonic()
    fine = [Parameter("urdf.step_deg", value=0.01).to_parameter_msg()]
    refusal = ur5_node.set_params.call_async(SetParameters.Request(parameters=fine))
    puma = ur5_node.evaluate.call_async(
        EvaluateDesigns.Request(model="puma560", case_id=0, n_variables=4, designs=[0.1] * 4)
    )
    answered: dict[str, float] = {}

    def both() -> bool:
        for name, future in (("refusal", refusal), ("puma", puma)):
            if future.done() and name not in answered:
                answered[name] = time.monotonic() - started
        return len(answered) == 2

    assert spin_until(ur5_node, both, 120.0)
    result = refusal.result().results[0]
    assert not result.successful
    assert "18001 x 36001 = 6.48e+08 grid points over 2 joints" in result.reason, result.reason
    assert puma.result().success, puma.result().message
    assert answered["refusal"] < 15.0 and answered["puma"] < 15.0, answered  # 36 s before
    assert get_parameter(ur5_node, "urdf.step_deg") == 15.0
    assert_serves_ur5(ur5_node)


def test_a_bad_robot_description_keeps_the_last_good_one(processes, make_node, tmp_path) -> None:
    """Each bad text on /robot_description is an error in the log; the model stays the UR5."""
    good = tmp_path / "ur5.urdf"
    good.write_text(UR5)
    publisher = publish_description(processes, good)
    params = params_file(tmp_path, description_topic="/robot_description")
    server = processes.start("balancing-model-node", "--ros-args", "--params-file", str(params))
    node = model_client_node(make_node, "ur5_topic_client", server)
    assert until(lambda: evaluate(node, "urdf", 0, np.array(UR5_DESIGNS)).success, 60.0)
    assert_serves_ur5(node)
    for count, (name, (text, fragment)) in enumerate(BAD_TEXTS.items(), 1):
        processes.stop(publisher)
        bad = tmp_path / f"{name}.urdf"
        bad.write_text(text)
        publisher = publish_description(processes, bad)

        def logged(count: int = count, fragment: str = fragment) -> bool:
            lines = [line for line in log_of(server).splitlines() if "the last good one" in line]
            return len(lines) == count and fragment in lines[-1]

        assert until(logged, 60.0), log_of(server)[-2000:]
        assert_serves_ur5(node)
    processes.stop(publisher)
    heavier = tmp_path / "heavier.urdf"
    heavier.write_text(forearm(mass="3.0"))
    publish_description(processes, heavier)
    designs = np.array(UR5_DESIGNS)

    def heavier_served() -> bool:
        reply = evaluate(node, "urdf", 0, designs)
        got = np.reshape(reply.objectives, (len(designs), -1))
        return reply.success and np.allclose(got, ur5_objectives(forearm(mass="3.0")), rtol=1e-12)

    assert until(heavier_served, 60.0)
    assert server.poll() is None


def test_the_optimiser_refuses_bad_urdfs_and_huge_grids_and_keeps_running(
    processes, make_node, tmp_path, bad_files
) -> None:
    from balancing_dev.runs import optimizer_client_node

    params = params_file(tmp_path, file=str(UR5_FILE))
    optimizer = processes.start(
        "balancing-optimizer-node",
        "--ros-args",
        "--params-file",
        str(params),
        "-p",
        "model:=urdf",
        "-p",
        "generations:=2",
        "-p",
        "population_size:=8",
        "-p",
        "weights:=[0.5, 0.5]",
    )
    client = optimizer_client_node(make_node, "ur5_optimizer_client")
    wait_for_service(client.set_params, optimizer)
    wait_for_service(client.start, optimizer)
    for name in ("loop", "second_parent", "nan_mass", "fifo", "dev_zero"):
        path, fragment = bad_files[name]
        result = set_parameters(client, **{"urdf.file": path})
        assert not result.successful and fragment in result.reason, (name, result.reason)
    result = set_parameters(client, **{"urdf.file": "", "urdf.description": LOOP})
    assert not result.successful and "the joints form a loop" in result.reason, result.reason
    started = time.monotonic()
    result = set_parameters(client, **{"urdf.step_deg": 0.01})
    assert not result.successful and "6.48e+08 grid points" in result.reason, result.reason
    assert time.monotonic() - started < 15.0
    assert optimizer.poll() is None
    run_id = start_run(client, client.start)
    assert spin_until(client, lambda: any(r.run_id == run_id for r in client.results), 120.0)
    outcome = next(r for r in client.results if r.run_id == run_id)
    assert outcome.status == "succeeded", outcome.message
    assert outcome.model == "urdf" and list(outcome.parameter_names) == [
        "ua_position",
        "fa_position",
        "ua_mass",
        "fa_mass",
    ]
    best = get_model("urdf", file=str(UR5_FILE), **settings_from_parameters(UR5_PARAMETERS))
    expected = best.evaluate(np.array(outcome.best_parameters)).objectives[0]
    np.testing.assert_allclose(outcome.best_objectives, expected, rtol=1e-9)
    assert optimizer.poll() is None
