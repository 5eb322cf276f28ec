"""Isolated ROS environments and node processes for tests and benchmarks (real processes, real
DDS). Domain ids are reserved as the launcher reserves its private graph's (``cli/domains.py``).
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
from typing import Any

from balancing_ros.cli.domains import (
    DOMAIN_RANGE,
    DomainReservation,
    domain_in_use,
    free_domain,
    reserve_domain,
)

__all__ = [
    "DOMAIN_RANGE",
    "DomainReservation",
    "domain_in_use",
    "domain_is_empty",
    "free_domain",
    "isolated_env",
    "node_factory",
    "rclpy_context",
    "reserve_domain",
    "start_script",
    "stop",
]

BIN = Path(sys.executable).parent


def isolated_env(domain: int, **extra: str) -> dict[str, str]:
    """The environment of a process on its own ROS domain, discovering on localhost only."""
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        PYTHONUNBUFFERED="1",
        **extra,
    )
    return env


def domain_is_empty(domain: int, wait: float = 1.0) -> bool:
    """True when no other ROS node is seen on a domain during ``wait`` seconds."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node(f"domain_probe_{os.getpid()}", context=context)
    try:
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline:
            if len(node.get_node_names()) > 1:
                return False
            time.sleep(0.05)
        return True
    finally:
        node.destroy_node()
        context.try_shutdown()


def start_script(
    name: str, args: list[str], env: dict[str, str], log: Path | None = None
) -> subprocess.Popen:
    """Start one of the package's console scripts with its output to log (or discarded)."""
    output = log.open("w") if log is not None else subprocess.DEVNULL
    return subprocess.Popen(
        [str(BIN / name), *args], env=env, stdout=output, stderr=subprocess.STDOUT
    )


def stop(proc: subprocess.Popen, timeout: float = 10.0) -> int:
    """SIGINT a process and wait for it (SIGKILL after timeout); its exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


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
def node_factory(context: Any) -> Iterator[Callable[[str], Any]]:
    import rclpy

    nodes = []

    def make(name: str) -> Any:
        node = rclpy.create_node(name, context=context)
        nodes.append(node)
        return node

    try:
        yield make
    finally:
        for node in nodes:
            node.destroy_node()
