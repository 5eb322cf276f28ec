"""The main job in real processes: private graphs, stop signals, nodes dying with the launcher,
and a client noticing that its optimiser vanished."""

from __future__ import annotations

import re
import signal
import time

import pytest

from balancing_dev.commands import (
    LONG_RUN,
    default_env,
    result_lines,
    wait_until_gone,
)

GRAPH_LINE = re.compile(r"nodes on ROS_DOMAIN_ID=(\d+)")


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
