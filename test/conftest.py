"""Fixtures for tests that run real ROS 2 nodes in real processes over DDS.

Every test gets its own ROS_DOMAIN_ID and localhost-only discovery, so tests never see each
other or other machines. At teardown a test fails when a process it started (or one of theirs)
is still alive, or when the log of a process it started holds a Python traceback. SIGTERM or
SIGHUP to pytest stops every process the run started (balancing_dev/session_cleanup.py).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from balancing_dev.ros_env import isolated_env, reserve_domain
from balancing_dev.session_cleanup import (  # noqa: F401  (the hooks: SIGTERM/SIGHUP stop the processes)
    SESSION_KEY,
    marked_processes,
    pytest_configure,
    pytest_unconfigure,
    session_prefix,
)

pytest_plugins = ["balancing_dev.tiers"]

BIN = Path(sys.executable).parent
# How long a test waits for an event (a process serving, a reply, a message) before failing:
# generous, since the suite shares two cores with other work; a passing test never waits it out.
EVENT_TIMEOUT = 120.0


def entry_point(name: str) -> str:
    """Path of one of the package's console scripts in the running venv."""
    path = BIN / name
    if not path.exists():
        raise FileNotFoundError(f"console script {name} not installed next to {sys.executable}")
    return str(path)


@contextlib.contextmanager
def rclpy_context(env: dict[str, str]) -> Iterator[object]:
    """An initialised rclpy context on the domain of env."""
    import rclpy
    from rclpy.context import Context

    saved = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    os.environ.update({k: env[k] for k in saved})
    context = Context()
    rclpy.init(context=context, domain_id=int(env["ROS_DOMAIN_ID"]))
    try:
        yield context
    finally:
        context.try_shutdown()
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


@contextlib.contextmanager
def node_factory(context: object) -> Iterator[Callable[[str], object]]:
    import rclpy

    nodes = []

    def make(name: str) -> object:
        node = rclpy.create_node(name, context=context)
        nodes.append(node)
        return node

    try:
        yield make
    finally:
        for node in nodes:
            node.destroy_node()


@contextlib.contextmanager
def marked_env(domain: int) -> Iterator[dict[str, str]]:
    """The environment of a test's processes; at exit, fail if one of them is still alive."""
    marker = f"{session_prefix()}{domain}-{time.monotonic_ns()}"
    yield isolated_env(domain, **{SESSION_KEY: marker})
    left = marked_processes(marker)
    for pid in left:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)
    if left:
        pytest.fail(f"processes left behind (killed): {left}")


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


class Processes:
    """Starts console scripts as processes and stops them at teardown."""

    def __init__(self, env: dict[str, str], logs: Path) -> None:
        self.env = env
        self.logs = logs
        self.started: list[subprocess.Popen] = []

    def start(self, name: str, *args: str, cwd: Path | None = None) -> subprocess.Popen:
        log = self.logs / f"{name}-{len(self.started)}.log"
        handle = log.open("w")
        proc = subprocess.Popen(
            [entry_point(name), *args],
            env=self.env,
            stdout=handle,
            stderr=subprocess.STDOUT,
            cwd=cwd,
        )
        proc.log_path = log  # type: ignore[attr-defined]
        self.started.append(proc)
        return proc

    def stop(self, proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 60.0) -> int:
        if proc.poll() is None:
            proc.send_signal(sig)
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        return proc.returncode

    def stop_all(self) -> None:
        for proc in reversed(self.started):
            self.stop(proc)

    def tracebacks(self) -> list[str]:
        """The logs of started processes that hold a Python traceback."""
        return [str(p.log_path) for p in self.started if "Traceback" in log_of(p)]


def stop_and_check(procs: Processes) -> None:
    """Stop every started process; fail when a log holds a traceback."""
    procs.stop_all()
    broken = procs.tracebacks()
    if broken:
        logs = "\n\n".join(f"{path}:\n{Path(path).read_text()[-3000:]}" for path in broken)
        pytest.fail(f"a process logged a traceback:\n{logs}")


def log_of(proc: subprocess.Popen) -> str:
    return Path(proc.log_path).read_text()  # type: ignore[attr-defined]


@pytest.fixture
def processes(ros_env: dict[str, str], tmp_path: Path) -> Iterator[Processes]:
    procs = Processes(ros_env, tmp_path)
    yield procs
    stop_and_check(procs)


def wait_for_service(
    client: object, proc: subprocess.Popen | None = None, timeout: float = EVENT_TIMEOUT
):
    """Wait until a service client sees its server; fail early if the server process died."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if client.wait_for_service(timeout_sec=0.2):
            return
        if proc is not None and proc.poll() is not None:
            pytest.fail(f"server exited with {proc.returncode}:\n{log_of(proc)}")
    pytest.fail(f"service {client.srv_name} not available after {timeout} s")


def call(node: object, client: object, request: object, timeout: float = EVENT_TIMEOUT) -> object:
    """Call a service and spin the node until the reply arrives."""
    future = client.call_async(request)
    spin_until(node, future.done, timeout)
    if not future.done():
        pytest.fail(f"no reply from {client.srv_name} within {timeout} s")
    return future.result()


def start_run(node: object, client: object, tries: int = 4, per_try: float = 30.0) -> str:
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


def subscriptions_matched(node: object) -> bool:
    """True when every subscription of the node has matched at least one publisher."""
    return all(s.get_publisher_count() > 0 for s in node.subscriptions)


def spin_until(node: object, done: Callable[[], bool], timeout: float) -> bool:
    """Spin a node (in its own context) until done() is true or the timeout passes."""
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    deadline = time.monotonic() + timeout
    try:
        while not done() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.remove_node(node)
        executor.shutdown()
    return done()
