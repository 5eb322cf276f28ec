"""The main job in real processes: private graphs, stop signals, nodes dying with the launcher,
and a client noticing that its optimiser vanished."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
from conftest import entry_point

LONG_RUN = ("--max-evaluations", "0", "--generations", "1000000", "--population-size", "10")
GRAPH_LINE = re.compile(r"nodes on ROS_DOMAIN_ID=(\d+)")


def default_env() -> dict[str, str]:
    """This machine's environment as a new user has it: no ROS domain or discovery range set."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("ROS_")}
    env["PYTHONUNBUFFERED"] = "1"
    return env


class Command:
    """A console script whose output lines are collected as they come."""

    def __init__(self, args: list[str], env: dict[str, str], cwd: Path) -> None:
        self.proc = subprocess.Popen(
            args, env=env, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        self.lines: dict[str, list[str]] = {"stdout": [], "stderr": []}
        self.changed = threading.Condition()
        self.readers = [
            threading.Thread(target=self._read, args=(name, stream), daemon=True)
            for name, stream in (("stdout", self.proc.stdout), ("stderr", self.proc.stderr))
        ]
        for reader in self.readers:
            reader.start()
        self.nodes: dict[int, int] = {}

    def _read(self, name: str, stream: object) -> None:
        for line in stream:
            with self.changed:
                self.lines[name].append(line.rstrip("\n"))
                self.changed.notify_all()
        with self.changed:
            self.changed.notify_all()

    @property
    def stdout(self) -> str:
        return "\n".join(self.lines["stdout"])

    @property
    def stderr(self) -> str:
        return "\n".join(self.lines["stderr"])

    def wait_for_line(self, pattern: str, timeout: float = 120.0) -> re.Match:
        """The first stdout line matching pattern; fails when the command exits without it."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        with self.changed:
            while True:
                for line in self.lines["stdout"]:
                    match = regex.search(line)
                    if match:
                        return match
                if self.proc.poll() is not None and not any(r.is_alive() for r in self.readers):
                    pytest.fail(f"exited with {self.proc.returncode} before {pattern!r}:\n{self}")
                if time.monotonic() > deadline:
                    pytest.fail(f"no line {pattern!r} within {timeout} s:\n{self}")
                self.changed.wait(0.2)

    def finish(self, timeout: float = 120.0) -> int:
        code = self.proc.wait(timeout)
        for reader in self.readers:
            reader.join(10.0)
        return code

    def record_nodes(self) -> dict[int, int]:
        """The launcher's child processes (pid -> start time), kept for the checks and cleanup."""
        self.nodes = children(self.proc.pid)
        return self.nodes

    def cleanup(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        for pid, start in self.nodes.items():
            if alive(pid, start):
                os.kill(pid, signal.SIGKILL)

    def __str__(self) -> str:
        return f"stdout:\n{self.stdout}\nstderr:\n{self.stderr}"


def proc_stat(pid: int) -> list[str] | None:
    """The fields of /proc/PID/stat after the command name (state, ppid, ...), or None."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    return text.rsplit(")", 1)[1].split()


def children(parent: int) -> dict[int, int]:
    found = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            fields = proc_stat(int(entry.name))
            if fields is not None and int(fields[1]) == parent:
                found[int(entry.name)] = int(fields[19])
    return found


def alive(pid: int, start: int) -> bool:
    """True while the process that had this pid and start time runs (a zombie does not)."""
    fields = proc_stat(pid)
    return fields is not None and int(fields[19]) == start and fields[0] not in "ZX"


def wait_until_gone(nodes: dict[int, int], timeout: float = 60.0) -> list[int]:
    """The node pids still running after timeout (empty when all ended)."""
    deadline = time.monotonic() + timeout
    while True:
        left = [pid for pid, start in nodes.items() if alive(pid, start)]
        if not left or time.monotonic() > deadline:
            return left
        time.sleep(0.1)


@pytest.fixture
def commands():
    started: list[Command] = []

    def start(*args: str, env: dict[str, str], cwd: Path) -> Command:
        command = Command([entry_point(args[0]), *args[1:]], env, cwd)
        started.append(command)
        return command

    yield start
    for command in started:
        command.cleanup()


def result_lines(stdout: str) -> dict[str, str]:
    return dict(line.split(None, 1) for line in stdout.splitlines() if " " in line.strip())


@pytest.mark.processes
def test_two_launches_at_once_keep_to_their_own_graphs(commands, tmp_path) -> None:
    """Started together in the default environment, each run sees only its own nodes."""
    from balancing_ros.bag import list_bags, read_runs

    runs = {
        "a": ("--seed", "11", "--algorithm", "tlbo", "--output-dir", "a"),
        "b": ("--seed", "22", "--algorithm", "de", "--output-dir", "b"),
    }
    common = ("--generations", "40", "--population-size", "20")
    launched = {
        name: commands("balancing-run", "--launch", *args, *common, env=default_env(), cwd=tmp_path)
        for name, args in runs.items()
    }
    domains = {n: int(c.wait_for_line(GRAPH_LINE.pattern).group(1)) for n, c in launched.items()}
    assert domains["a"] != domains["b"], domains  # both hold their reservation until they exit
    for command in launched.values():
        assert command.finish() == 0, str(command)
        assert "localhost only" in command.stdout
    for name, seed, algorithm in (("a", 11, "tlbo"), ("b", 22, "de")):
        lines = result_lines(launched[name].stdout)
        assert lines["status"].startswith("succeeded")
        assert lines["model"] == f"apr20 case 1, {algorithm}, seed {seed}"
        assert f"-{algorithm}-s{seed}-" in lines["run"]
        bags = list_bags(tmp_path / name)
        assert [tmp_path / lines["bag"]] == bags  # this run's bag only, in its own folder
        (run,) = read_runs(bags[0])
        assert run.result.run_id == lines["run"]
        assert (run.result.seed, run.result.algorithm) == (seed, algorithm)
        assert run.result.status == "succeeded"
        assert [m.generation for m in run.generations] == list(range(41))
        assert {m.run_id for m in run.generations} == {lines["run"]}


STOP_SIGNALS = [signal.SIGINT, signal.SIGTERM, signal.SIGHUP]


@pytest.mark.processes
@pytest.mark.parametrize("sig", STOP_SIGNALS, ids=lambda s: s.name)
def test_a_stop_signal_cancels_the_run_and_stops_the_nodes(commands, tmp_path, sig) -> None:
    from balancing_ros.bag import read_runs

    command = commands("balancing-run", "--launch", *LONG_RUN, env=default_env(), cwd=tmp_path)
    command.wait_for_line(r"^started run ")
    command.wait_for_line(r"^generation \d+/")  # the run is going
    nodes = command.record_nodes()
    assert len(nodes) == 3, nodes  # model node, optimiser, recorder
    command.proc.send_signal(sig)
    assert command.finish() == 128 + sig, str(command)
    assert "Traceback" not in command.stderr, command.stderr
    assert wait_until_gone(nodes, timeout=5.0) == []  # the launcher waited for them
    lines = result_lines(command.stdout)
    assert lines["status"].startswith("cancelled"), str(command)
    (run,) = read_runs(tmp_path / lines["bag"])
    assert run.result.status == "cancelled"
    assert run.result.run_id == lines["run"]
    assert run.generations[-1].generation == run.result.generations


@pytest.mark.processes
def test_a_killed_launcher_takes_its_nodes_along(commands, tmp_path) -> None:
    from balancing_ros.bag import list_bags, read_runs

    command = commands("balancing-run", "--launch", *LONG_RUN, env=default_env(), cwd=tmp_path)
    run_id = command.wait_for_line(r"^started run (\S+)").group(1)
    command.wait_for_line(r"^generation \d+/")
    nodes = command.record_nodes()
    assert len(nodes) == 3, nodes
    command.proc.kill()
    command.finish()
    assert wait_until_gone(nodes) == [], "node processes outlived their SIGKILLed launcher"
    (bag,) = list_bags(tmp_path / "bags")  # the recorder closed its bag on the way out
    (run,) = read_runs(bag)
    assert run.generations and {m.run_id for m in run.generations} == {run_id}


def test_a_waiting_client_notices_that_its_optimiser_was_killed(
    processes, commands, ros_env, tmp_path
) -> None:
    optimizer = processes.start("balancing-optimizer-node")
    client = commands("balancing-run", "--no-recorder", *LONG_RUN, env=ros_env, cwd=tmp_path)
    client.wait_for_line(r"^generation \d+/")
    optimizer.kill()
    optimizer.wait()
    killed = time.monotonic()
    assert client.finish(timeout=60.0) == 1, str(client)  # no --timeout: nothing else ends it
    print(f"the client noticed the killed optimiser after {time.monotonic() - killed:.1f} s")
    assert "the optimiser /balancing_optimizer is gone" in client.stderr, str(client)
    assert "Traceback" not in client.stderr


def test_a_client_refuses_two_optimisers_of_one_name(processes, ros_env, monkeypatch, capsys):
    """Two optimisers called /balancing_optimizer on one domain: the client will not use them.

    The command line client counts them once discovery has been quiet for a moment (a second
    optimiser discovered later still goes unseen); here the client has seen both.
    """
    from balancing_ros.cli.run import alone
    from balancing_ros.nodes.client import OptimizerClient

    for _ in range(2):
        processes.start("balancing-optimizer-node")
    for name in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(name, ros_env[name])
    with OptimizerClient() as client:
        deadline = time.monotonic() + 60.0
        while client.optimizer_nodes() < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert client.optimizer_nodes() == 2
        assert client.settled_optimizer_nodes() == 2
        assert not alone(client, private=False)
    assert "2 nodes are called /balancing_optimizer" in capsys.readouterr().err


@pytest.mark.processes
def test_balancing_launch_serves_a_client_that_exports_its_graph(commands, tmp_path) -> None:
    """The printed domain and range are all another terminal needs; SIGTERM stops the nodes."""
    launcher = commands(
        "balancing-launch", "--output-dir", str(tmp_path / "bags"), env=default_env(), cwd=tmp_path
    )
    exports = launcher.wait_for_line(
        r"export (ROS_DOMAIN_ID=\d+) (ROS_AUTOMATIC_DISCOVERY_RANGE=\w+)"
    )
    launcher.wait_for_line(r"^balancing-launch: started ")
    nodes = launcher.record_nodes()
    assert len(nodes) == 3, nodes
    env = {**default_env(), **dict(e.split("=") for e in exports.groups())}
    client = commands(
        "balancing-run", "--generations", "5", "--output-dir", "bags", env=env, cwd=tmp_path
    )
    assert client.finish() == 0, str(client)
    assert result_lines(client.stdout)["status"].startswith("succeeded")
    launcher.proc.send_signal(signal.SIGTERM)
    assert launcher.finish() == 143, str(launcher)
    assert wait_until_gone(nodes, timeout=5.0) == []
