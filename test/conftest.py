"""Fixtures for tests that run real ROS 2 nodes in real processes over DDS.

Every test gets its own ROS_DOMAIN_ID and localhost-only discovery, so tests never see each
other or other machines. At teardown a test fails when a process it started (or one of theirs)
is still alive, or when the log of a process it started holds a Python traceback. SIGTERM or
SIGHUP to pytest stops every process the run started (balancing_dev/session_cleanup.py).
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

# the helpers' asserts explain their failures as the tests' own do
pytest.register_assert_rewrite("balancing_dev")

from balancing_dev.commands import Command  # noqa: E402
from balancing_dev.processes import Processes, entry_point, marked_env, stop_and_check  # noqa: E402
from balancing_dev.ros_env import node_factory, rclpy_context, reserve_domain  # noqa: E402

pytest_plugins = ["balancing_dev.tiers", "balancing_dev.session_cleanup", "balancing_dev.hosts"]


def pytest_configure(config: pytest.Config) -> None:
    """The processes the tests start get SIGINT at its default, as from a terminal, also when
    pytest itself was started in the background of a script (``make test &``), where the shell
    ignores SIGINT and every process started from it would inherit that: a node started so
    loses a SIGINT that comes before its first line runs (README, "stopping"), and the stop
    tests would measure that instead of the node. (test_stops starts such a node on purpose.)"""
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        with contextlib.suppress(ValueError):  # not the main thread: nothing to change
            signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def ros_env() -> Iterator[dict[str, str]]:
    """A ROS domain of the test's own: reserved, and unused by any other participant."""
    with reserve_domain() as reservation, marked_env(reservation.domain) as env:
        yield env


@pytest.fixture
def ros_context(ros_env: dict[str, str]) -> Iterator[object]:
    with rclpy_context(ros_env) as context:
        yield context


@pytest.fixture
def make_node(ros_context: object) -> Iterator[Callable[[str], object]]:
    """Create client nodes in the test's context; destroyed at teardown."""
    with node_factory(ros_context) as make:
        yield make


@pytest.fixture(scope="module")
def module_ros_env() -> Iterator[dict[str, str]]:
    """A ROS domain shared by the tests of one module (for a server they all use)."""
    with reserve_domain() as reservation, marked_env(reservation.domain) as env:
        yield env


@pytest.fixture(scope="module")
def module_make_node(module_ros_env: dict[str, str]) -> Iterator[Callable[[str], object]]:
    with rclpy_context(module_ros_env) as context, node_factory(context) as make:
        yield make


@pytest.fixture(scope="module")
def module_processes(
    module_ros_env: dict[str, str], tmp_path_factory: pytest.TempPathFactory
) -> Iterator[Processes]:
    procs = Processes(module_ros_env, tmp_path_factory.mktemp("processes"))
    yield procs
    stop_and_check(procs)


@pytest.fixture
def processes(ros_env: dict[str, str], tmp_path: Path) -> Iterator[Processes]:
    procs = Processes(ros_env, tmp_path)
    yield procs
    stop_and_check(procs)


@pytest.fixture
def commands() -> Iterator[Callable[..., Command]]:
    """start(*args, env=, cwd=): a console script whose output lines are collected; killed,
    with the nodes it recorded, at teardown."""
    started: list[Command] = []

    def start(*args: str, env: dict[str, str], cwd: Path) -> Command:
        command = Command([entry_point(args[0]), *args[1:]], env, cwd)
        started.append(command)
        return command

    yield start
    for command in started:
        command.cleanup()
