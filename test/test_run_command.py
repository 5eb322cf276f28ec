"""``balancing-run``: in process (the params file's run and model settings, no ROS), and its
refusal by a busy optimiser."""

from __future__ import annotations

import subprocess

import pytest

from balancing_dev.processes import entry_point
from balancing_ros.models import get_model
from balancing_ros.optimizers import minimize

PARAMS = """\
balancing_model:
  ros__parameters:
    apr20:
      grid: 9                 # the model node's: not the optimiser's
balancing_optimizer:
  ros__parameters:
    model: apr20
    case_id: 2
    algorithm: tlbo
    population_size: 10
    generations: 3
    seed: 5
    apr20:
      grid: 4
      params:
        m8: 6.0
"""


def run_in_process(tmp_path, *args: str) -> dict[str, str]:
    params = tmp_path / "params.yaml"
    params.write_text(PARAMS)
    done = subprocess.run(
        [entry_point("balancing-run"), "--in-process", "--params-file", str(params), *args],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    return dict(line.split(None, 1) for line in done.stdout.splitlines() if " " in line.strip())


@pytest.mark.processes
def test_in_process_runs_take_the_optimisers_model_settings(tmp_path) -> None:
    lines = run_in_process(tmp_path)
    assert lines["status"].startswith("succeeded")
    assert lines["model"].startswith("apr20 case 2, tlbo, seed 5")
    best = float(lines["best"].split()[0])
    model = get_model("apr20", case=2, grid=4, params=get_model("apr20").params.for_case(2, m8=6.0))
    expected = minimize(model, "tlbo", seed=5, population_size=10, generations=3)
    assert best == pytest.approx(expected.fun, rel=1e-5)
    default = minimize(
        get_model("apr20", case=2), "tlbo", seed=5, population_size=10, generations=3
    )
    assert best != pytest.approx(default.fun, rel=1e-5)


@pytest.mark.processes
def test_in_process_command_line_options_override_the_file(tmp_path) -> None:
    lines = run_in_process(tmp_path, "--seed", "6", "--generations", "2")
    assert lines["model"].startswith("apr20 case 2, tlbo, seed 6")
    assert lines["budget"].startswith("50 evaluations, 2 generations")


@pytest.mark.processes
def test_in_process_refuses_a_bad_model_setting(tmp_path) -> None:
    params = tmp_path / "bad.yaml"
    params.write_text(PARAMS.replace("grid: 4", "grid: fine"))
    done = subprocess.run(
        [entry_point("balancing-run"), "--in-process", "--params-file", str(params)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert "apr20.grid must be an integer" in done.stderr


def test_a_busy_optimiser_refuses_the_command_by_its_code_and_keeps_its_run(
    processes, make_node, ros_env, tmp_path
) -> None:
    """balancing-run against a node whose run (of another client) is going: exit 2, the run
    goes on; the refusal is ERROR_BUSY naming that run."""
    from balancing_interfaces.action import Optimize
    from balancing_interfaces.msg import RunResult
    from rclpy.action import ActionClient
    from std_srvs.srv import Trigger

    from balancing_dev.runs import start_run
    from balancing_dev.waits import EVENT_TIMEOUT, call, spin_until, wait_for_service

    server = processes.start(
        "balancing-optimizer-node", "--ros-args", "-p", "generations:=10000000"
    )
    node = make_node("busy_test_client")
    start = node.create_client(Trigger, "/balancing_optimizer/start")
    wait_for_service(start, server)
    run_id = start_run(node, start)
    done = subprocess.run(
        [entry_point("balancing-run"), "--no-recorder", "--generations", "5"],
        capture_output=True, text=True, timeout=180, env=ros_env, cwd=tmp_path,
    )  # fmt: skip
    assert done.returncode == 2, done.stdout + done.stderr
    assert "refused to start" in done.stderr and "started run" not in done.stdout
    action = ActionClient(node, Optimize, "/balancing_optimizer/optimize")
    assert spin_until(node, action.server_is_ready, EVENT_TIMEOUT)
    sent = action.send_goal_async(Optimize.Goal(generations=5))
    assert spin_until(node, sent.done, EVENT_TIMEOUT)
    result = sent.result().get_result_async()
    assert spin_until(node, result.done, EVENT_TIMEOUT)
    refused = result.result().result.result
    assert refused.error_code == RunResult.ERROR_BUSY and refused.active_run_id == run_id
    cancel = node.create_client(Trigger, "/balancing_optimizer/cancel")
    wait_for_service(cancel, server)
    assert call(node, cancel, Trigger.Request()).success  # the first run was still going
    action.destroy()
