"""The README's colcon workspace: build with colcon, start a node from install/, call it."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from balancing_dev.processes import log_of
from balancing_dev.waits import call, wait_for_service
from balancing_ros.models import get_model

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
# The README's command, run in the workspace folder with this repository in src/balancing_ros.
COLCON_BUILD = ["build", "--base-paths", "src", "src/balancing_ros/msg_defs"]
NOT_SOURCES = (".*", "build", "install", "log", "bags", "__pycache__", "*.egg-info")


def colcon_env(ros_env: dict[str, str]) -> dict[str, str]:
    """The environment of a sourced ROS 2 installation: this venv's ROS packages."""
    env = dict(ros_env)
    env["AMENT_PREFIX_PATH"] = sys.prefix
    env["PATH"] = f"{BIN}:{env.get('PATH', '')}"
    env.pop("PYTHONPATH", None)
    return env


def test_a_colcon_workspace_builds_both_packages_and_serves_from_install(
    tmp_path, ros_env, processes, make_node
) -> None:
    from balancing_interfaces.srv import DescribeModel

    workspace = tmp_path / "ws"
    source = workspace / "src" / "balancing_ros"
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(*NOT_SOURCES))
    env = colcon_env(ros_env)
    build = subprocess.run(
        [str(BIN / "colcon"), *COLCON_BUILD],
        cwd=workspace,
        env=env,
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert build.returncode == 0, build.stdout + build.stderr
    assert "2 packages finished" in build.stdout, build.stdout

    sourced = f"source {workspace / 'install' / 'local_setup.bash'} && "
    where = subprocess.run(
        [
            "bash",
            "-c",
            sourced + "python -c 'import balancing_interfaces as i, balancing_ros as r;"
            " print(i.__file__); print(r.__file__)'",
        ],
        cwd=workspace,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert where.returncode == 0, where.stderr
    for module_file in where.stdout.split():
        assert Path(module_file).is_relative_to(workspace / "install"), where.stdout

    script = (
        workspace / "install" / "balancing_ros" / "lib" / "balancing_ros" / "balancing-model-node"
    )
    log = (tmp_path / "model-node.log").open("w")
    server = subprocess.Popen(
        ["bash", "-c", f"{sourced}exec {script}"],
        cwd=workspace,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    server.log_path = tmp_path / "model-node.log"
    processes.started.append(server)  # stopped (SIGINT, then SIGKILL) at teardown
    node = make_node("colcon_client")
    describe = node.create_client(DescribeModel, "/balancing_model/describe")
    wait_for_service(describe, server, timeout=120.0)
    reply = call(node, describe, DescribeModel.Request(model="puma560", case_id=0))
    assert reply.success, reply.message
    assert list(reply.variable_names) == list(get_model("puma560").variable_names)
    assert processes.stop(server) == 0, log_of(server)
