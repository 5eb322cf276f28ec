"""Parameter files as a ROS user makes them: dump, load and --params-file (real processes).

``ros2 param dump`` reads every parameter through ListParameters and GetParameters and writes
``{/node: {ros__parameters: {...}}}`` with yaml.dump; ``ros2 param load`` reads the file with
rclpy's parameter_dict_from_yaml_file and sets each parameter. The tests do exactly that through
the parameter services, then start a second node from the file and compare.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from balancing_dev.processes import log_of
from balancing_dev.runs import ros_args
from balancing_dev.waits import spin_until

TIMEOUT = 60.0
READ_ONLY_REFUSAL = "Trying to set a read-only parameter"


def parameter_client(node, target: str, proc):
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(node, target)
    deadline_ok = spin_until(
        node, lambda: client.services_are_ready() or proc.poll() is not None, TIMEOUT
    )
    assert deadline_ok and proc.poll() is None, log_of(proc)
    return client


def result_of(node, future):
    assert spin_until(node, future.done, TIMEOUT), "no reply from the parameter services"
    return future.result()


def dump(node, client, full_name: str) -> dict:
    """The node's parameters in ros2 param dump's layout: nested at the '.' separators."""
    from rclpy.parameter import parameter_value_to_python

    names = sorted(result_of(node, client.list_parameters()).result.names)
    values = result_of(node, client.get_parameters(names)).values
    tree: dict = {}
    for name, value in zip(names, values, strict=True):
        *groups, leaf = name.split(".")
        branch = tree
        for group in groups:
            branch = branch.setdefault(group, {})
        branch[leaf] = parameter_value_to_python(value)
    return {full_name: {"ros__parameters": tree}}


def write_dump(content: dict, path: Path) -> Path:
    path.write_text(yaml.dump(content, default_flow_style=False))
    return path


def load(node, client, path: Path) -> dict[str, str]:
    """Load a parameter file as ros2 param load does; the refused parameters and the reasons."""
    from rclpy.parameter import parameter_dict_from_yaml_file

    names = list(parameter_dict_from_yaml_file(str(path)))
    results = result_of(node, client.load_parameter_file(str(path))).results
    assert len(results) == len(names)
    return {n: r.reason for n, r in zip(names, results, strict=True) if not r.successful}


def read_only_names(node, client, names: list[str]) -> set[str]:
    descriptors = result_of(node, client.describe_parameters(names)).descriptors
    return {d.name for d in descriptors if d.read_only}


def flat_names(content: dict) -> list[str]:
    def walk(prefix: str, tree: dict):
        for key, value in tree.items():
            if isinstance(value, dict):
                yield from walk(f"{prefix}{key}.", value)
            else:
                yield f"{prefix}{key}"

    (node_params,) = content.values()
    return list(walk("", node_params["ros__parameters"]))


def round_trip(processes, make_node, tmp_path: Path, script: str, full_name: str, *params: str):
    """Dump a node started with params, load the dump back, restart from it; both dumps."""
    client_node = make_node(f"dump_client_{len(processes.started)}")
    first = processes.start(script, *ros_args(*params))
    client = parameter_client(client_node, full_name, first)
    dumped = dump(client_node, client, full_name)
    path = write_dump(dumped, tmp_path / f"{full_name.strip('/')}.yaml")

    refused = load(client_node, client, path)
    read_only = read_only_names(client_node, client, flat_names(dumped))
    assert set(refused) == read_only, refused  # ROS refuses to set read-only parameters only
    assert all(reason.startswith(READ_ONLY_REFUSAL) for reason in refused.values()), refused
    assert dump(client_node, client, full_name) == dumped
    assert processes.stop(first) == 0, log_of(first)

    second = processes.start(script, *ros_args("--params-file", str(path)))
    again = dump(client_node, parameter_client(client_node, full_name, second), full_name)
    return dumped, again


def test_the_model_nodes_dump_loads_back_and_starts_a_node_with_the_same_parameters(
    processes, make_node, tmp_path
) -> None:
    from balancing_interfaces.srv import DescribeModel

    from balancing_dev.urdf_models import ur5_springs_parameters, write_ur5_springs_params
    from balancing_dev.waits import call

    springs = write_ur5_springs_params(tmp_path / "ur5_springs.yaml")
    dumped, again = round_trip(
        processes,
        make_node,
        tmp_path,
        "balancing-model-node",
        "/balancing_model",
        *("--params-file", str(springs)),
        *("-p", "apr20.params.d:=0.3", "-p", "puma560.variant:=koski1990"),
        *("-p", "apr20.grid:=3", "-p", "puma560.params.m3:=2.5"),
    )
    params = dumped["/balancing_model"]["ros__parameters"]
    assert params["apr20"]["params"]["d"] == 0.3
    assert params["apr20"]["params"]["m7"] == "case"  # from the case, as a string that survives
    assert params["puma560"]["variant"] == "koski1990"
    for key, value in ur5_springs_parameters().items():  # every spring setting, as given
        assert params["urdf"][key] == value, key
    assert again == dumped
    # the node started from the dump serves the UR5 with its springs
    node = make_node("dump_describe_client")
    describe = node.create_client(DescribeModel, "/balancing_model/describe")
    reply = call(node, describe, DescribeModel.Request(model="urdf", case_id=0))
    assert reply.success, reply.message
    assert list(reply.variable_names) == [
        "ua_position", "ua_mass", "sh_stiffness", "sh_end_a", "sh_end_b",
        "el_stiffness", "el_end_a", "el_end_b",
    ]  # fmt: skip
    assert list(reply.units) == ["m", "kg", "N/m", "m", "m", "N/m", "m", "m"]
    assert list(reply.lower_bounds) == [0.0, 0.0, 0.0, 0.0, 0.05, 0.0, 0.0, 0.05]
    assert list(reply.upper_bounds) == [0.3, 30.0, 5000.0, 0.15, 0.35, 5000.0, 0.2, 0.3]


def test_the_optimisers_dump_loads_back_and_starts_a_node_with_the_same_parameters(
    processes, make_node, tmp_path
) -> None:
    dumped, again = round_trip(
        processes,
        make_node,
        tmp_path,
        "balancing-optimizer-node",
        "/balancing_optimizer",
        *("-p", "model:=puma560", "-p", "case_id:=0", "-p", "algorithm:=minmax_ga"),
        *("-p", "weights:=[0.4, 0.3, 0.2, 0.1]", "-p", "criterion:=minmax"),
        *("-p", 'model_nodes:=["/a", "/b"]', "-p", "apr20.params.m7:=60.0"),
    )
    params = dumped["/balancing_optimizer"]["ros__parameters"]
    assert params["model"] == "puma560" and params["case_id"] == 0
    assert params["weights"] == [0.4, 0.3, 0.2, 0.1]
    assert params["apr20"]["params"] == {**params["apr20"]["params"], "m7": 60.0, "d": "case"}
    assert again == dumped


def test_the_recorders_dump_starts_a_recorder_with_the_same_parameters(
    processes, make_node, tmp_path
) -> None:
    bags = tmp_path / "bags"
    bags.mkdir()
    dumped, again = round_trip(
        processes,
        make_node,
        tmp_path,
        "balancing-recorder",
        "/balancing_recorder",
        *("-p", f"output_dir:={bags}", "-p", "storage:=sqlite3", "-p", "idle_timeout:=30.0"),
    )
    params = dumped["/balancing_recorder"]["ros__parameters"]
    assert params["output_dir"] == str(bags) and params["storage"] == "sqlite3"
    assert again == dumped


@pytest.mark.parametrize("old", [".nan", "nan"], ids=["nan-double", "nan-string"])
def test_the_older_nan_form_still_means_from_the_case(processes, make_node, tmp_path, old):
    from balancing_interfaces.srv import DescribeModel

    from balancing_dev.waits import call

    text = f"/balancing_model:\n  ros__parameters:\n    apr20:\n      params:\n        d: {old}\n"
    path = tmp_path / "old.yaml"
    path.write_text(text)
    node = make_node("old_form_client")
    proc = processes.start("balancing-model-node", *ros_args("--params-file", str(path)))
    client = parameter_client(node, "/balancing_model", proc)
    assert load(node, client, path) == {}
    describe = node.create_client(DescribeModel, "/balancing_model/describe")
    for case_id, d in ((1, 0.2225), (2, 0.0)):
        reply = call(node, describe, DescribeModel.Request(model="apr20", case_id=case_id))
        fixed = dict(zip(reply.fixed_parameter_names, reply.fixed_parameter_values, strict=True))
        assert reply.success and fixed["d"] == d, (reply.message, fixed)
