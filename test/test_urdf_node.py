"""The urdf model through the nodes: config/urdf_puma560.yaml, bad inputs, /robot_description."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from balancing_dev.model_clients import evaluate, model_client_node, random_designs
from balancing_dev.parameters import get_parameter, set_parameter
from balancing_dev.processes import entry_point, publish_description
from balancing_dev.runs import start_run
from balancing_dev.waits import call, spin_until, until, wait_for_service
from balancing_ros.bag import read_runs
from balancing_ros.models import get_model
from balancing_ros.service.model_identity import model_from_settings

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / "config" / "urdf_puma560.yaml"
URDF = ROOT / "config" / "puma560_two_link.urdf"


@pytest.fixture(scope="module")
def urdf_node(module_processes, module_make_node):
    """A model node started with config/urdf_puma560.yaml (from the source tree's root)."""
    server = module_processes.start(
        "balancing-model-node", "--ros-args", "--params-file", str(PARAMS), cwd=ROOT
    )
    return model_client_node(module_make_node, "urdf_test_client", server)


def assert_serves_puma560(node, step_deg: float, n: int = 40, seed: int = 0) -> None:
    """urdf (case 0) gives puma560's objectives (variant exact) on random designs, 1e-9 rel."""
    model = get_model("puma560", step_deg=step_deg)
    designs = random_designs(model, n, seed)
    urdf = evaluate(node, "urdf", 0, designs)
    puma = evaluate(node, "puma560", 0, designs)
    assert urdf.success and puma.success, (urdf.message, puma.message)
    assert urdf.n_objectives == 4
    got = np.reshape(urdf.objectives, (n, 4))
    np.testing.assert_allclose(got, np.reshape(puma.objectives, (n, 4)), rtol=1e-9, atol=0)
    np.testing.assert_allclose(got, model.evaluate(designs).objectives, rtol=1e-9, atol=0)
    np.testing.assert_array_equal(urdf.violations, puma.violations)


@pytest.mark.parametrize("step_deg", [20.0, 1.0])
def test_urdf_of_the_puma560_config_gives_the_puma560_objectives(urdf_node, step_deg) -> None:
    for name in ("urdf.step_deg", "puma560.step_deg"):
        result = set_parameter(urdf_node, name, step_deg)
        assert result.successful, result.reason
    assert_serves_puma560(urdf_node, step_deg, seed=int(step_deg))


def test_urdf_is_described_with_its_variables_and_fixed_parameters(urdf_node) -> None:
    from balancing_interfaces.srv import DescribeModel

    described = call(urdf_node, urdf_node.describe, DescribeModel.Request(model="urdf", case_id=0))
    assert described.success, described.message
    assert list(described.variable_names) == [
        "x1x3_position",
        "x2x4_position",
        "x1x3_mass",
        "x2x4_mass",
    ]
    np.testing.assert_array_equal(described.upper_bounds, [0.2, 0.2, 35.0, 15.0])
    fixed = dict(
        zip(described.fixed_parameter_names, described.fixed_parameter_values, strict=True)
    )
    assert fixed["payload_mass"] == 2.0 and fixed["joint1.max_speed"] == 2.0


BAD_SETTINGS = [
    ("urdf.file", "config/no_such_arm.urdf", "does not exist"),
    ("urdf.balanced_joints", ["joint1", "elbow"], "unknown joint"),
    ("urdf.balanced_joints", ["joint1", "tool_joint"], "only revolute joints"),
    ("urdf.counterweight_links", ["link1", "forearm"], "unknown link"),
    ("urdf.counterweight_directions", [0.0, 0.0, 0.0, -1.0, 0.0, 0.0], "zero length"),
    ("urdf.counterweight_mass_bounds", [35.0, 0.0, 0.0, 15.0], "upside down"),
    ("urdf.counterweight_origins", [0.0, 0.0], "3 numbers per counterweight"),
    ("urdf.description", "<robot name='x'>", "give only one of urdf.file"),
    ("urdf.profile", "sinusoidal", "unknown profile"),
    ("urdf.gravity", ["down"], "urdf.gravity"),
    ("urdf.spring_links_a", ["base_link"], "spring_links_b has 0 entries"),
    ("urdf.spring_stiffness_bounds", [0.0, float("nan")], "spring_stiffness_bounds"),
]


@pytest.mark.parametrize(
    ("name", "value", "fragment"), BAD_SETTINGS, ids=[b[0] for b in BAD_SETTINGS]
)
def test_bad_urdf_settings_are_refused_with_the_reason(urdf_node, name, value, fragment) -> None:
    before = get_parameter(urdf_node, name)
    result = set_parameter(urdf_node, name, value)
    assert not result.successful, name
    assert fragment in result.reason, result.reason
    assert get_parameter(urdf_node, name) == before
    assert_serves_puma560(urdf_node, float(get_parameter(urdf_node, "urdf.step_deg")), n=5)


def test_integer_lists_are_numbers_too(urdf_node) -> None:
    """An integer list (INTEGER_ARRAY, as a params file may give it) is taken as doubles."""
    result = set_parameter(urdf_node, "urdf.counterweight_origins", [0, 0, 0, 0, 0, 0])
    assert result.successful, result.reason
    assert get_parameter(urdf_node, "urdf.counterweight_origins") == [0, 0, 0, 0, 0, 0]
    assert_serves_puma560(urdf_node, float(get_parameter(urdf_node, "urdf.step_deg")), n=5)


def model_node_with(processes, make_node, name: str, *args: str):
    server = processes.start("balancing-model-node", "--ros-args", *args, cwd=ROOT)
    return model_client_node(make_node, name, server), server


def test_an_unconfigured_urdf_model_fails_at_request_time_and_the_others_serve(
    processes, make_node
) -> None:
    node, server = model_node_with(processes, make_node, "plain_client")
    designs = np.full((2, 4), 0.1)
    reply = evaluate(node, "urdf", 0, designs)
    assert not reply.success and "not configured" in reply.message
    model = get_model("apr20", case=1)
    designs = random_designs(model, 3)
    served = evaluate(node, "apr20", 1, designs)
    assert served.success, served.message
    np.testing.assert_array_equal(served.objectives, model.evaluate(designs).objectives.ravel())
    # a URDF without inertials is refused when given, the node still serves
    bare = "<robot name='bare'><link name='a'/><link name='b'/><joint name='j' type='revolute'>"
    bare += "<parent link='a'/><child link='b'/><limit lower='0' upper='1' effort='1' "
    bare += "velocity='1'/></joint></robot>"
    result = set_parameter(node, "urdf.description", bare)
    assert not result.successful and "inertials" in result.reason
    result = set_parameter(node, "urdf.description", "<robot name='cut'><link name='a'>")
    assert not result.successful and "well-formed" in result.reason
    assert evaluate(node, "apr20", 1, designs).success
    assert server.poll() is None


def yaml_without_file(tmp_path: Path) -> Path:
    """config/urdf_puma560.yaml with the URDF taken from /robot_description instead of a file."""
    text = PARAMS.read_text().replace(
        "file: config/puma560_two_link.urdf", "description_topic: /robot_description"
    )
    assert "description_topic" in text
    path = tmp_path / "urdf_from_topic.yaml"
    path.write_text(text)
    return path


def test_the_robot_description_topic_of_another_process_is_picked_up(
    processes, make_node, tmp_path
) -> None:
    publisher = publish_description(processes, URDF)
    node, server = model_node_with(
        processes, make_node, "topic_client", "--params-file", str(yaml_without_file(tmp_path))
    )
    model = get_model("puma560")
    designs = random_designs(model, 10, seed=3)

    def served() -> bool:
        return evaluate(node, "urdf", 0, designs).success

    assert until(served, 60.0), evaluate(node, "urdf", 0, designs).message
    assert_serves_puma560(node, 20.0, n=10, seed=4)
    assert publisher.poll() is None and server.poll() is None
    # a file and a topic at once are refused
    result = set_parameter(node, "urdf.file", str(URDF))
    assert not result.successful and "give only one of urdf.file" in result.reason, result.reason
    assert evaluate(node, "urdf", 0, designs).success


def test_an_optimiser_runs_the_topic_fed_model_on_the_model_node(
    processes, make_node, tmp_path
) -> None:
    """evaluator remote: the optimiser takes the model from the model node, which has it from
    /robot_description; evaluator local is refused with the reason."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    from balancing_dev.runs import optimizer_client_node

    params = yaml_without_file(tmp_path)
    publish_description(processes, URDF)
    node, model_server = model_node_with(processes, make_node, "remote_client", "--params-file",
                                         str(params))  # fmt: skip
    model = get_model("puma560")
    designs = random_designs(model, 2)
    assert until(lambda: evaluate(node, "urdf", 0, designs).success, 60.0)
    optimizer = processes.start(
        "balancing-optimizer-node",
        "--ros-args",
        "--params-file",
        str(params),
        "-p",
        "evaluator:=remote",
        cwd=ROOT,
    )
    client = optimizer_client_node(make_node, "remote_optimizer_client")
    wait_for_service(client.start, optimizer)
    wait_for_service(client.set_params, optimizer)
    local = SetParameters.Request(
        parameters=[Parameter("evaluator", value="local").to_parameter_msg()]
    )
    refused = call(client, client.set_params, local).results[0]
    assert not refused.successful and "/robot_description" in refused.reason, refused.reason
    small = SetParameters.Request(
        parameters=[
            Parameter("generations", value=3).to_parameter_msg(),
            Parameter("population_size", value=8).to_parameter_msg(),
        ]
    )
    assert all(r.successful for r in call(client, client.set_params, small).results)
    run_id = start_run(client, client.start)
    assert spin_until(client, lambda: any(r.run_id == run_id for r in client.results), 120.0)
    result = next(r for r in client.results if r.run_id == run_id)
    assert result.status == "succeeded", result.message
    assert result.model == "urdf" and result.evaluations == 8 + 2 * 8 * 3
    expected = model.evaluate(np.array(result.best_parameters)).objectives[0]
    np.testing.assert_allclose(result.best_objectives, expected, rtol=1e-9)
    assert model_server.poll() is None


def test_a_bad_robot_description_fails_requests_and_the_node_keeps_serving(
    processes, make_node, tmp_path
) -> None:
    bad = tmp_path / "broken.urdf"
    bad.write_text("<robot name='broken'><link name='a'>")
    publish_description(processes, bad)
    node, server = model_node_with(
        processes, make_node, "bad_topic_client", "--params-file", str(yaml_without_file(tmp_path))
    )
    designs = np.full((1, 4), 0.1)

    def refused() -> bool:
        reply = evaluate(node, "urdf", 0, designs)
        return not reply.success and "well-formed" in reply.message

    assert until(refused, 60.0), evaluate(node, "urdf", 0, designs).message
    assert evaluate(node, "puma560", 0, designs).success
    assert server.poll() is None


def test_balancing_run_optimises_the_urdf_config_end_to_end(tmp_path, ros_env, monkeypatch) -> None:
    """balancing-run --launch --params-file config/urdf_puma560.yaml: nodes, run, bag."""
    bags = tmp_path / "bags"
    done = subprocess.run(
        [
            entry_point("balancing-run"),
            "--launch",
            "--params-file",
            str(PARAMS.relative_to(ROOT)),
            "--output-dir",
            str(bags),
            "--generations",
            "10",
            "--population-size",
            "10",
        ],
        cwd=ROOT,
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    lines = dict(line.split(None, 1) for line in done.stdout.splitlines() if " " in line.strip())
    assert lines["status"].startswith("succeeded")
    (run,) = read_runs(Path(lines["bag"].strip()))
    assert run.result.status == "succeeded"
    assert run.result.model == "urdf" and run.result.case_id == 0
    assert list(run.result.parameter_names) == [
        "x1x3_position",
        "x2x4_position",
        "x1x3_mass",
        "x2x4_mass",
    ]
    assert len(run.generations) == 11
    # the best design's objectives are the puma560 model's for the same design
    best = np.array(run.result.best_parameters)
    expected = get_model("puma560").evaluate(best).objectives[0]
    np.testing.assert_allclose(run.result.best_objectives, expected, rtol=1e-9)
    # the bag's settings rebuild the run's model (its file path is relative to the run's cwd)
    monkeypatch.chdir(ROOT)
    rebuilt = model_from_settings(run.result.settings)
    for report in (run.generations[0], run.generations[-1]):
        objectives = rebuilt.evaluate(np.array(report.best_parameters)).objectives[0]
        np.testing.assert_allclose(objectives, report.best_objectives, rtol=1e-12, atol=0.0)


def test_balancing_run_balances_the_spring_pendulum_and_records_a_complete_bag(
    tmp_path, ros_env
) -> None:
    """balancing-run --launch --params-file config/urdf_pendulum_spring.yaml: the optimiser
    finds k a b = m g r within the spring's deflection limits; the bag holds the whole run."""
    from balancing_ros.bag import check_bag

    done = subprocess.run(
        [entry_point("balancing-run"), "--launch", "--params-file",
         "config/urdf_pendulum_spring.yaml", "--output-dir", str(tmp_path / "bags")],
        cwd=ROOT, env=ros_env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    lines = dict(line.split(None, 1) for line in done.stdout.splitlines() if " " in line.strip())
    bag = Path(lines["bag"].strip())
    check = check_bag(bag)
    assert check.complete, check.describe()
    (run,) = read_runs(bag)
    assert run.result.status == "succeeded" and run.result.algorithm == "cg"
    assert list(run.result.parameter_names) == ["s1_stiffness", "s1_end_a", "s1_end_b"]
    assert run.result.best_fitness < 1e-6 and run.result.best_violation == 0.0
    k, a, b = run.result.best_parameters
    assert abs(k * a * b - 2.0 * 9.81 * 0.3) < 1e-6


def test_balancing_run_balances_a_ur5_with_springs_and_records_a_complete_bag(
    tmp_path, ros_env, monkeypatch
) -> None:
    """balancing-run --launch --params-file of the UR5 with a counterweight and two springs:
    a complete bag whose settings rebuild the model that gives the run's best objectives."""
    from balancing_dev.urdf_models import write_ur5_springs_params
    from balancing_ros.bag import check_bag

    optimizer = {"model": "urdf", "case_id": 0, "algorithm": "tlbo", "seed": 3,
                 "weights": [0.5, 0.5], "criterion": "minmax"}  # fmt: skip
    params = write_ur5_springs_params(tmp_path / "ur5_springs.yaml", optimizer)
    done = subprocess.run(
        [entry_point("balancing-run"), "--launch", "--params-file", str(params),
         "--output-dir", str(tmp_path / "bags"), "--generations", "8",
         "--population-size", "12"],
        cwd=ROOT, env=ros_env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    lines = dict(line.split(None, 1) for line in done.stdout.splitlines() if " " in line.strip())
    bag = Path(lines["bag"].strip())
    check = check_bag(bag)
    assert check.complete, check.describe()
    (run,) = read_runs(bag)
    assert run.result.status == "succeeded" and run.result.algorithm == "tlbo"
    assert list(run.result.parameter_names) == [
        "ua_position", "ua_mass", "sh_stiffness", "sh_end_a", "sh_end_b",
        "el_stiffness", "el_end_a", "el_end_b",
    ]  # fmt: skip
    assert len(run.generations) == 9
    monkeypatch.chdir(tmp_path)
    rebuilt = model_from_settings(run.result.settings)
    assert [s.name for s in rebuilt.springs] == ["sh", "el"]
    best = rebuilt.evaluate(np.array(run.result.best_parameters))
    np.testing.assert_allclose(best.objectives[0], run.result.best_objectives, rtol=1e-12)
    assert best.violations[0] == run.result.best_violation
    unbalanced = rebuilt.evaluate(rebuilt.lower_bounds)  # no mass, no stiffness
    assert np.all(best.objectives[0] <= unbalanced.objectives[0] * (1 + 1e-12))
    assert best.objectives[0][0] < 0.6 * unbalanced.objectives[0][0]  # the shoulder balanced
