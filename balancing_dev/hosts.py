"""Several hosts on one machine: Linux network namespaces joined by a bridge, for the tests of
nodes on separate machines and of a network that fails.

Each host is a namespace with its own loopback and one veth link to a bridge that lives in a
namespace of its own (the switch), so no packet of a test touches the machine's interfaces.
Addresses come from 198.18.0.0/15 (reserved for network benchmark tests) only; each host link
carries the multicast route 224.0.0.0/4 that DDS discovery needs. Namespace names hold the pid
of the process that made them, so parallel test runs do not collide. Needs root (CAP_NET_ADMIN).

Every host process uses UDP only (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``): the namespaces share
/dev/shm, and every sample must cross the host's link as it would between machines.

Loaded as a pytest plugin (test/conftest.py): registers the ``hosts`` marker and gives the
module-scoped ``lab`` fixture; a test that cannot make namespaces is skipped saying why.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from balancing_dev.processes import Processes, entry_point, marked_env, stop_and_check
from balancing_dev.ros_env import reserve_domain

SUBNET = "198.18.0"  # /24 inside the benchmark range 198.18.0.0/15
MULTICAST = "224.0.0.0/4"
DISCOVERY = ("subnet", "static")


class HostsUnavailable(RuntimeError):
    """Network namespaces cannot be made here (not root, no ``ip``, no netns support)."""


def ip(*args: str, netns: str | None = None, check: bool = True) -> subprocess.CompletedProcess:
    """Run ``ip ARGS`` (inside ``netns`` when given); CalledProcessError with its stderr."""
    command = ["ip", *(("netns", "exec", netns, "ip") if netns else ()), *args]
    done = subprocess.run(command, capture_output=True, text=True, timeout=30)
    if check and done.returncode != 0:
        raise subprocess.CalledProcessError(done.returncode, command, done.stdout, done.stderr)
    return done


def namespaces() -> list[str]:
    """The names of the machine's network namespaces (none without the ``ip`` command)."""
    try:
        done = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True, timeout=30)
    except FileNotFoundError:
        return []
    return [line.split()[0] for line in done.stdout.splitlines() if line.strip()]


def remove_stale() -> list[str]:
    """Delete the namespaces (and SIGKILL their processes) that a test run made and could not
    remove because it was killed: those whose pid in the name is no longer running."""
    removed = []
    for name in namespaces():
        found = re.fullmatch(r"bh(\d+)\w*", name)
        if found is None or Path(f"/proc/{found.group(1)}").exists():
            continue
        pids = subprocess.run(["ip", "netns", "pids", name], capture_output=True, text=True)
        for pid in pids.stdout.split():
            with contextlib.suppress(OSError, ValueError):
                os.kill(int(pid), signal.SIGKILL)
        if ip("netns", "del", name, check=False).returncode == 0:
            removed.append(name)
    return removed


def run_prefix(pid: int | None = None) -> str:
    """The start of every namespace name a process makes: ``bh<pid>``."""
    return f"bh{os.getpid() if pid is None else pid}"


@dataclass
class Host:
    """One namespace on the bridge: its name, link (host side), switch port and address."""

    name: str
    netns: str
    link: str
    port: str
    address: str

    def link_up(self, up: bool = True) -> None:
        """Bring the host's link up or down (down: the host is cut off the network). The
        kernel drops the link's routes when it goes down; up puts the multicast route back, as
        a machine's network configuration does."""
        ip("link", "set", self.link, "up" if up else "down", netns=self.netns)
        if up:
            ip("route", "replace", MULTICAST, "dev", self.link, netns=self.netns)


@dataclass
class Hosts:
    """Hosts named ``names`` on one bridge; ``create()`` makes them, ``remove()`` undoes all."""

    names: tuple[str, ...]
    prefix: str = field(default_factory=run_prefix)
    hosts: dict[str, Host] = field(default_factory=dict)
    processes: list[subprocess.Popen] = field(default_factory=list)

    @property
    def switch(self) -> str:
        return f"{self.prefix}sw"

    def namespaces(self) -> list[str]:
        """Every namespace this set makes (hosts and switch)."""
        return [self.switch, *(f"{self.prefix}{n}" for n in self.names)]

    def create(self) -> None:
        """Make the switch and the hosts; HostsUnavailable when namespaces cannot be made."""
        if os.geteuid() != 0:
            raise HostsUnavailable("network namespaces need root (CAP_NET_ADMIN)")
        try:
            ip("netns", "add", self.switch)
        except FileNotFoundError as exc:
            raise HostsUnavailable(f"no ip command: {exc}") from exc
        except subprocess.CalledProcessError as exc:
            raise HostsUnavailable(f"ip netns add failed: {exc.stderr.strip()}") from exc
        ip("link", "add", "br0", "type", "bridge", netns=self.switch)
        ip("link", "set", "br0", "up", netns=self.switch)
        for index, name in enumerate(self.names, start=1):
            host = Host(name, f"{self.prefix}{name}", f"v{index}", f"p{index}", f"{SUBNET}.{index}")
            ip("netns", "add", host.netns)
            self.hosts[name] = host
            ip("link", "add", host.link, "netns", host.netns, "type", "veth",
               "peer", "name", host.port, "netns", self.switch)  # fmt: skip
            ip("link", "set", host.port, "master", "br0", netns=self.switch)
            ip("link", "set", host.port, "up", netns=self.switch)
            ip("link", "set", "lo", "up", netns=host.netns)
            ip("link", "set", host.link, "up", netns=host.netns)
            ip("addr", "add", f"{host.address}/24", "dev", host.link, netns=host.netns)
            ip("route", "add", MULTICAST, "dev", host.link, netns=host.netns)

    def __getitem__(self, name: str) -> Host:
        return self.hosts[name]

    def env(self, base: dict[str, str], discovery: str = "subnet") -> dict[str, str]:
        """The environment of a process on one of the hosts: base (its domain) with the
        discovery of a lab, ``subnet`` (automatic, multicast) or ``static`` (ROS_STATIC_PEERS
        listing every host, automatic discovery kept to the host itself)."""
        if discovery not in DISCOVERY:
            raise ValueError(f"discovery must be one of {DISCOVERY}, got {discovery!r}")
        env = dict(base, FASTDDS_BUILTIN_TRANSPORTS="UDPv4")
        if discovery == "subnet":
            env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
            env.pop("ROS_STATIC_PEERS", None)
        else:
            env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
            env["ROS_STATIC_PEERS"] = ";".join(h.address for h in self.hosts.values())
        return env

    def popen(
        self, name: str, command: list[str], env: dict[str, str], **kwargs
    ) -> subprocess.Popen:
        """Start a command on a host (``ip netns exec``); it is stopped by ``remove()``."""
        proc = subprocess.Popen(
            ["ip", "netns", "exec", self[name].netns, *command], env=env, **kwargs
        )
        self.processes.append(proc)
        return proc

    def remove(self) -> list[str]:
        """Stop every process started on the hosts (SIGINT, SIGKILL after 10 s), then delete
        the namespaces (their links go with them). Returns what could not be removed."""
        for proc in self.processes:
            if proc.poll() is None:
                with contextlib.suppress(OSError):
                    proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 10.0
        for proc in self.processes:
            try:
                proc.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        problems = []
        existing = set(namespaces())
        for netns in self.namespaces():
            if netns in existing:
                done = ip("netns", "del", netns, check=False)
                if done.returncode != 0:
                    problems.append(f"{netns}: {done.stderr.strip()}")
        self.hosts.clear()
        return problems

    def left(self) -> list[str]:
        """Namespaces of this set still on the machine."""
        mine = set(self.namespaces())
        return [n for n in namespaces() if n in mine]


class HostProcesses(Processes):
    """``Processes`` that start the console scripts on the hosts of a ``Hosts``."""

    def __init__(self, hosts: Hosts, env: dict[str, str], logs: Path) -> None:
        super().__init__(env, logs)
        self.hosts = hosts

    def on(
        self, host: str, name: str, *args: str, env: dict[str, str] | None = None
    ) -> subprocess.Popen:
        """Start console script ``name`` on ``host`` (env: the host's, default self.env)."""
        log = self.logs / f"{host}-{name}-{len(self.started)}.log"
        proc = self.hosts.popen(
            host, [entry_point(name), *args], env=env or self.env,
            stdout=log.open("w"), stderr=subprocess.STDOUT,
        )  # fmt: skip
        proc.log_path = log  # type: ignore[attr-defined]
        self.started.append(proc)
        return proc


@contextlib.contextmanager
def made_hosts(names: tuple[str, ...], prefix: str | None = None) -> Iterator[Hosts]:
    """Hosts made for a block and removed after it, also when it fails (skipped saying why
    when namespaces cannot be made)."""
    hosts = Hosts(names) if prefix is None else Hosts(names, prefix)
    try:
        make_or_skip(hosts)
        yield hosts
    finally:
        hosts.remove()


LAB_HOSTS = ("a", "b", "c", "d", "e")


@dataclass
class Lab:
    """Hosts on one ROS domain: ``env(host)`` is a process's environment there, ``procs``
    starts the console scripts on them."""

    hosts: Hosts
    base: dict[str, str]
    procs: HostProcesses

    def env(self, discovery: str = "subnet") -> dict[str, str]:
        return self.hosts.env(self.base, discovery)


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        "hosts: the test makes network namespaces as hosts (root; balancing_dev/hosts.py)",
    )


def make_or_skip(hosts: Hosts) -> None:
    """``hosts.create()`` (after removing what killed test runs left), or skip the test with
    the reason it cannot be done here."""
    try:
        if os.geteuid() == 0:
            remove_stale()
        hosts.create()
    except HostsUnavailable as exc:
        hosts.remove()
        pytest.skip(f"cannot make network namespaces as hosts: {exc}")


@pytest.fixture(scope="module")
def lab(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Lab]:
    """Five hosts a-e on a bridge, shared by a module's tests, on a ROS domain of its own;
    at the end every process, namespace and link is gone (or the module fails)."""
    with reserve_domain() as reservation, marked_env(reservation.domain) as base:
        hosts = Hosts(LAB_HOSTS)
        make_or_skip(hosts)
        procs = HostProcesses(hosts, hosts.env(base), tmp_path_factory.mktemp("hosts"))
        try:
            yield Lab(hosts, base, procs)
        finally:
            try:
                stop_and_check(procs)
            finally:
                problems = hosts.remove() + hosts.left()
            assert not problems, f"not removed: {problems}"
