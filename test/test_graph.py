"""Choosing a launcher's ROS graph, and stop signals as events (no ROS needed)."""

from __future__ import annotations

import os
import signal

import pytest

from balancing_dev.ros_env import reserve_domain
from balancing_ros.cli.graph import choose_graph
from balancing_ros.cli.stop_signals import StopSignals


def test_the_default_is_a_reserved_domain_on_localhost() -> None:
    graph = choose_graph(environ={})
    try:
        assert graph.reservation is not None
        assert graph.environment() == {
            "ROS_DOMAIN_ID": str(graph.domain),
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        }
        assert f"ROS_DOMAIN_ID={graph.domain}" in graph.describe()
        assert "localhost only" in graph.describe()
        with pytest.raises(RuntimeError):  # held for as long as the graph is
            reserve_domain(graph.domain, graph.domain)
    finally:
        graph.release()
    reserve_domain(graph.domain, graph.domain).release()


def test_an_explicit_domain_and_range_are_respected() -> None:
    environ = {"ROS_DOMAIN_ID": "7", "ROS_AUTOMATIC_DISCOVERY_RANGE": "subnet"}
    graph = choose_graph(environ=environ)
    assert (graph.domain, graph.discovery, graph.reservation) == (7, "SUBNET", None)
    assert "open to the local network" in graph.describe()
    assert choose_graph(domain=9, environ=environ).domain == 9
    assert choose_graph(environ={"ROS_DOMAIN_ID": "0"}).environment() == {
        "ROS_DOMAIN_ID": "0",
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    }
    assert choose_graph(domain=3, network=True, environ={}).discovery == "SUBNET"


@pytest.mark.parametrize(
    ("domain", "environ", "words"),
    [
        (None, {"ROS_DOMAIN_ID": "abc"}, "not a domain id"),
        (300, {}, "outside 0-232"),
        (-1, {}, "outside 0-232"),
        (5, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "WORLD"}, "is not one of"),
    ],
)
def test_a_bad_domain_or_range_is_refused(domain, environ, words) -> None:
    with pytest.raises(ValueError, match=words):
        choose_graph(domain=domain, environ=environ)


def test_stop_signals_become_events_and_the_handlers_come_back() -> None:
    before = signal.getsignal(signal.SIGTERM)
    with StopSignals() as stop:
        assert not stop.requested.is_set() and stop.exit_code == 0
        os.kill(os.getpid(), signal.SIGHUP)
        assert stop.requested.wait(5.0)
        assert not stop.hurry.is_set()
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.hurry.wait(5.0)
        assert (stop.first, stop.exit_code) == (signal.SIGHUP, 129)
    assert signal.getsignal(signal.SIGTERM) is before
