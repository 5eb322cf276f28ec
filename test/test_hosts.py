"""Nodes on separate hosts, and a network that fails: hosts are network namespaces on one
bridge (balancing_dev/hosts.py), each with its own loopback and link, DDS discovery between
them as in a lab (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET, or ROS_STATIC_PEERS)."""

from __future__ import annotations

import ipaddress
import subprocess
import sys
import time
from pathlib import Path

import pytest

from balancing_dev.hosts import Lab, made_hosts, namespaces, run_prefix
from balancing_dev.ros_env import stop

pytestmark = [pytest.mark.processes, pytest.mark.hosts]

CHATTER = Path(__file__).resolve().parent.parent / "balancing_dev" / "chatter.py"
BENCHMARK_RANGE = ipaddress.ip_network("198.18.0.0/15")


def chatter(lab: Lab, host: str, *args: str, env: dict[str, str], log: Path) -> subprocess.Popen:
    return lab.hosts.popen(
        host, [sys.executable, str(CHATTER), *args], env=env,
        stdout=log.open("w"), stderr=subprocess.STDOUT,
    )  # fmt: skip


def wait_for(done, timeout: float, what: str) -> float:
    """Seconds until done() holds; fails after timeout."""
    start = time.monotonic()
    while not done():
        if time.monotonic() - start > timeout:
            pytest.fail(f"{what}: not within {timeout} s")
        time.sleep(0.05)
    return time.monotonic() - start


# The harness ---------------------------------------------------------------------------------


@pytest.mark.parametrize("discovery", ["subnet", "static"])
def test_two_hosts_exchange_every_message(lab: Lab, discovery: str, tmp_path: Path) -> None:
    env = lab.env(discovery)
    topic = f"/chatter_{discovery}"
    listener = chatter(lab, "b", "listen", topic, "40", env=env, log=tmp_path / "listen.log")
    talker = chatter(lab, "a", "talk", topic, "40", env=env, log=tmp_path / "talk.log")
    try:
        listener.wait(60)
    except subprocess.TimeoutExpired:
        pytest.fail("listener did not get 40 messages:\n" + (tmp_path / "listen.log").read_text())
    finally:
        stop(talker)
    lines = (tmp_path / "listen.log").read_text().splitlines()
    assert [int(line.split()[1]) for line in lines if line.startswith("got ")] == list(range(40))


def test_a_cut_link_carries_nothing_until_it_is_up_again(lab: Lab, tmp_path: Path) -> None:
    env = lab.env()
    log = tmp_path / "listen.log"
    listener = chatter(lab, "c", "listen", "/cut_chatter", "1000000", env=env, log=log)
    talker = chatter(lab, "a", "talk", "/cut_chatter", "0", env=env, log=tmp_path / "talk.log")
    stop(talker)
    pinger = lab.hosts.popen(
        "a", [sys.executable, "-c", PINGER, "/cut_chatter"], env=env,
        stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
    )  # fmt: skip

    def count() -> int:
        return log.read_text().count("got ")

    wait_for(lambda: count() > 5, 60, "messages from a to c")
    lab.hosts["c"].link_up(False)
    try:
        time.sleep(0.5)
        before = count()
        time.sleep(2.0)
        assert count() == before, "messages crossed a cut link"
    finally:
        lab.hosts["c"].link_up(True)
    wait_for(lambda: count() > before + 5, 60, "messages after the link came back")
    stop(pinger)
    stop(listener)


PINGER = """
import sys, time, rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("pinger")
publisher = node.create_publisher(String, sys.argv[1], 10)
while True:
    publisher.publish(String(data="x"))
    time.sleep(0.05)
"""


def fail_on_hosts(prefix: str, started: list[subprocess.Popen]) -> None:
    """Make two hosts, check their addresses, routes and links, start a process on one, fail."""
    with made_hosts(("x", "y"), prefix=prefix) as hosts:
        for host in hosts.hosts.values():
            shown = subprocess.run(
                ["ip", "netns", "exec", host.netns, "ip", "-o", "addr", "show"],
                capture_output=True, text=True, check=True,
            ).stdout  # fmt: skip
            addresses = [
                ipaddress.ip_interface(word).ip
                for line in shown.splitlines()
                for word in line.split()[3:4]
                if line.split()[2] == "inet" and line.split()[1] != "lo"
            ]
            assert addresses == [ipaddress.ip_address(host.address)]
            assert all(a in BENCHMARK_RANGE for a in addresses)
            routes = subprocess.run(
                ["ip", "netns", "exec", host.netns, "ip", "route", "show", "table", "all"],
                capture_output=True, text=True, check=True,
            ).stdout  # fmt: skip
            assert f"224.0.0.0/4 dev {host.link}" in routes
        root_links = subprocess.run(["ip", "-o", "link"], capture_output=True, text=True).stdout
        assert f"{hosts.switch}" not in root_links and " br0:" not in root_links
        started.append(hosts.popen("x", ["sleep", "600"], env={}))
        assert set(hosts.namespaces()) <= set(namespaces())
        raise RuntimeError("the test failed")


def test_hosts_use_the_benchmark_range_and_leave_nothing_when_a_test_fails() -> None:
    prefix = f"{run_prefix()}t"
    started: list[subprocess.Popen] = []
    with pytest.raises(RuntimeError, match="the test failed"):
        fail_on_hosts(prefix, started)
    assert not [n for n in namespaces() if n.startswith(prefix)]
    assert started[0].poll() is not None


def test_hosts_that_cannot_be_made_skip_the_test_saying_why(monkeypatch) -> None:
    import os

    from balancing_dev.hosts import Hosts, make_or_skip

    monkeypatch.setattr(os, "geteuid", lambda: 1000)
    with pytest.raises(pytest.skip.Exception, match="network namespaces need root"):
        make_or_skip(Hosts(("x",), prefix=f"{run_prefix()}u"))
