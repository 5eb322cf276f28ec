"""Nodes on separate hosts, and a network that fails: hosts are network namespaces on one
bridge (balancing_dev/hosts.py), each with its own loopback and link, DDS discovery between
them as in a lab (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET, or ROS_STATIC_PEERS)."""

from __future__ import annotations

import csv
import ipaddress
import json
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from balancing_dev.hosts import Lab, made_hosts, namespaces, run_prefix
from balancing_dev.processes import entry_point, log_of
from balancing_dev.ros_env import reserve_domain, stop
from balancing_ros.bag import check_bag
from balancing_ros.bag.reader import read_runs
from balancing_ros.cli.campaign.bag_check import BAG_COMPLETE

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


# Nodes on separate hosts ---------------------------------------------------------------------

OPTIMIZERS = ("/opt_b", "/opt_c")
MODEL_NODE = "/balancing_model"
SILENCE = "5"  # s: --silence-timeout of the fault tests
# s: the flapping link's: DDS's repair after each reconnection kept the flapping host silent for
# over 5 s beside two CPU burners, and its run was re-sent (the test is of a link that flaps
# within the timeout; a re-sent run's first node can still finish it, README)
FLAP_SILENCE = "20"
EXAMPLE = Path(__file__).resolve().parent.parent / "config" / "campaign_example.yaml"


class LabNodes:
    """The lab's standing nodes: model node and recorder on host a, one optimiser node on each
    of hosts b and c; bags in ``bags``."""

    def __init__(self, lab: Lab, bags: Path) -> None:
        self.lab, self.bags = lab, bags
        topics = ",".join(f"{n}/{t}" for n in OPTIMIZERS for t in ("generation", "result"))
        procs = lab.procs
        self.model = procs.on("a", "balancing-model-node")
        self.recorder = procs.on(
            "a", "balancing-recorder", "--ros-args", "-p", f"output_dir:={bags}",
            "-p", "create_output_dir:=true", "-p", f"topics:=[{topics}]",
        )  # fmt: skip
        self.optimizers = {
            name: procs.on(host, "balancing-optimizer-node", "--ros-args", "-r",
                           f"__node:={name.lstrip('/')}", "-p", "min_subscribers:=1")
            for host, name in zip("bc", OPTIMIZERS, strict=True)
        }  # fmt: skip
        for proc in (self.model, *self.optimizers.values()):
            wait_for(lambda p=proc: "ready" in log_of(p) or "serving" in log_of(p), 120, "a node")


@pytest.fixture(scope="module")
def nodes(lab: Lab, tmp_path_factory: pytest.TempPathFactory) -> LabNodes:
    return LabNodes(lab, tmp_path_factory.mktemp("lab") / "bags")


def campaign_on_d(
    lab: Lab, nodes: LabNodes, spec: Path, out: Path, *extra: str
) -> subprocess.Popen:
    """balancing-campaign on host d with the lab's optimisers; output lines in out.log."""
    out.mkdir(parents=True)
    return lab.hosts.popen(
        "d",
        [entry_point("balancing-campaign"), str(spec), "--optimizers", *OPTIMIZERS,
         "--bags", str(nodes.bags), "--output-dir", str(out), "--wait", "60", *extra],
        env=lab.env(), stdout=(out / "out.log").open("w"), stderr=subprocess.STDOUT,
    )  # fmt: skip


def finished(proc: subprocess.Popen, out: Path, timeout: float = 300.0) -> str:
    """The campaign's output once it exited 0."""
    try:
        code = proc.wait(timeout)
    except subprocess.TimeoutExpired:
        stop(proc)
        pytest.fail("campaign did not finish:\n" + (out / "out.log").read_text())
    text = (out / "out.log").read_text()
    assert code == 0, text
    return text


def strict_report(bag: str, output: Path) -> None:
    """``balancing-report BAG --strict`` (its main, in this process: one import of matplotlib
    for all the bags) exits 0: the bag is complete."""
    from balancing_ros.cli.report import main as report

    output.mkdir(parents=True, exist_ok=True)
    assert report([bag, "--strict", "--output", str(output)]) == 0, bag


def test_a_campaign_across_hosts(lab: Lab, nodes: LabNodes, tmp_path: Path) -> None:
    """Model node and recorder on a, optimisers on b and c, the campaign on d: the example
    campaign and two runs evaluated remotely on a's model node."""
    document = yaml.safe_load(EXAMPLE.read_text())
    document["sweeps"].append({
        "models": {"apr20": {"cases": [1, 2]}}, "algorithms": ["tlbo"], "seeds": [7],
        "budget": {"max_evaluations": 1000},
        "parameters": {"evaluator": "remote", "model_nodes": [MODEL_NODE]},
    })  # fmt: skip
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(document))
    out = tmp_path / "campaign"
    finished(campaign_on_d(lab, nodes, spec, out), out)
    rows = read_rows(out)
    assert len(rows) == 12 and all(r["status"] == "succeeded" for r in rows), rows
    assert all(r["bag_check"] == BAG_COMPLETE for r in rows), [r["bag_check"] for r in rows]
    assert {r["node"] for r in rows} == set(OPTIMIZERS)
    for row in rows:
        strict_report(row["bag"], tmp_path / "report")
    remote = [r for r in rows if "remote" in r["parameters"]]
    assert len(remote) == 2
    for row in remote:
        (run,) = read_runs(row["bag"])
        evaluator = json.loads(run.result.settings)["evaluator"]
        assert evaluator["kind"] == "remote" and evaluator["model_nodes"] == [MODEL_NODE]
        assert int(run.result.evaluations) > 0


def read_rows(folder: Path) -> list[dict[str, str]]:
    with (folder / "campaign.csv").open(newline="") as stream:
        return list(csv.DictReader(stream))


def long_spec(path: Path, runs: int, generations: int, every: int = 10, first: int = 1) -> Path:
    """TLBO runs on APR 20 case 1, population 10 (thousands of generations in seconds)."""
    path.write_text(yaml.safe_dump({"sweeps": [{
        "models": {"apr20": {"cases": [1]}}, "algorithms": ["tlbo"],
        "seeds": {"first": first, "count": runs},
        "budget": {"population_size": 10, "generations": generations},
        "parameters": {"publish_every": every},
    }]}))  # fmt: skip
    return path


def line_of(out: Path, pattern: str, timeout: float = 120.0) -> re.Match:
    """The first line of the campaign's output matching pattern (waiting for it)."""
    regex = re.compile(pattern)
    found: list[re.Match] = []

    def seen() -> bool:
        found[:] = [m for m in map(regex.search, (out / "out.log").read_text().splitlines()) if m]
        return bool(found)

    wait_for(seen, timeout, f"line {pattern!r} in\n{(out / 'out.log').read_text()}")
    return found[0]


def bags_of(folder: Path, seed: int, node: str) -> list[Path]:
    """The bags in folder of the runs of ``seed`` on optimiser ``node``."""
    from balancing_ros.bag.reader import list_bags, read_bag

    found = []
    for bag in list_bags(folder):
        messages = read_bag(bag)
        if any(m.topic.startswith(f"{node}/") and m.msg.seed == seed for m in messages):
            found.append(bag)
    return found


def test_a_cut_optimiser_hosts_run_is_re_sent_and_its_return_leaves_no_conflict(
    lab: Lab, nodes: LabNodes, tmp_path: Path
) -> None:
    spec = long_spec(tmp_path / "spec.yaml", runs=2, generations=2000, first=31)
    out = tmp_path / "cut"
    heard = tmp_path / "heard.log"  # b's reports as host d receives them
    watcher = chatter(lab, "d", "reports", "/opt_b/generation", env=lab.env(), log=heard)
    campaign = campaign_on_d(lab, nodes, spec, out, "--silence-timeout", SILENCE)
    victim = line_of(out, r"^(r\d+) -> /opt_b").group(1)
    time.sleep(1.0)
    lab.hosts["b"].link_up(False)
    cut = time.monotonic()
    try:
        noticed = line_of(out, rf"^/opt_b (.*): re-sending {victim}", 120).group(1)
        notice = time.monotonic() - cut
        line_of(out, rf"^{victim} -> /opt_c", 60)
        time.sleep(2.0)
    finally:
        lab.hosts["b"].link_up(True)
    back = time.monotonic()
    text = finished(campaign, out)
    rows = read_rows(out)
    resent = next(r for r in rows if r["run"] == victim)
    # the abandoned run: one bag of its own run id, complete, and no row
    wait_for(lambda: len(bags_of(nodes.bags, int(resent["seed"]), "/opt_b")) == 1, 120, "its bag")
    stop(watcher)
    arrivals = [float(line.split()[3]) for line in heard.read_text().splitlines()
                if line.startswith("report ")]  # fmt: skip
    again = [t - back for t in arrivals if t > back]
    print(f"figure: b cut, noticed after {notice:.2f} s ({noticed}); b's reports heard on d "
          f"{again[0] if again else float('nan'):.1f} s after its link came back")  # fmt: skip
    print(text)
    assert notice < float(SILENCE) + 2.0, text
    assert sorted(r["run"] for r in rows) == ["r0001", "r0002"]
    assert all(r["status"] == "succeeded" and r["bag_check"] == BAG_COMPLETE for r in rows)
    assert resent["node"] == "/opt_c" and resent["attempts"] == "2"
    (abandoned,) = bags_of(nodes.bags, int(resent["seed"]), "/opt_b")
    (run,) = read_runs(abandoned)
    assert run.result is not None and run.result.status in ("cancelled", "succeeded")
    assert run.run_id not in {r["run_id"] for r in rows}
    assert check_bag(abandoned).complete, check_bag(abandoned)
    assert not list(nodes.bags.glob(f"{run.run_id}-*")) and not list(
        nodes.bags.glob(f"{resent['run_id']}-*")
    )


def test_the_recorders_host_cut_during_a_long_fast_run_then_the_bag_is_complete(
    lab: Lab, nodes: LabNodes, tmp_path: Path
) -> None:
    """Host a (recorder and model node) cut for CUT_SECONDS during a run of 6,000 generations
    at full rate (every report published): the bag is complete (DDS repairs, or the recorder
    fetches what it missed from the optimiser's archive)."""
    spec = long_spec(tmp_path / "spec.yaml", runs=1, generations=6000, every=1, first=11)
    out = tmp_path / "recorder_cut"
    campaign = campaign_on_d(lab, nodes, spec, out)
    line_of(out, r"^r0001 -> /opt_b")
    time.sleep(2.0)
    lab.hosts["a"].link_up(False)
    try:
        time.sleep(CUT_SECONDS)
    finally:
        lab.hosts["a"].link_up(True)
    text = finished(campaign, out)
    (row,) = read_rows(out)
    assert row["status"] == "succeeded" and row["bag_check"] == BAG_COMPLETE, text
    strict_report(row["bag"], tmp_path / "report")
    done = check_bag(row["bag"])
    print(f"figure: recorder's host cut {CUT_SECONDS} s: {done.describe()}, "
          f"{done.reports_recovered} recovered from the archive")  # fmt: skip
    assert done.reports_recorded == 6001


CUT_SECONDS = 6.0


def flapping(host, seconds: float, period: float = 1.0) -> None:
    """Take a host's link down and up every ``period`` s for ``seconds`` s; up at the end."""
    end = time.monotonic() + seconds
    up = False
    try:
        while time.monotonic() < end:
            host.link_up(up)
            up = not up
            time.sleep(period)
    finally:
        host.link_up(True)


def test_a_flapping_link_mid_campaign(lab: Lab, nodes: LabNodes, tmp_path: Path) -> None:
    """Host b's link down and up every second for 10 s in the middle of a campaign; the same
    campaign on a steady link before it for the wall-time ratio."""
    spec = long_spec(tmp_path / "spec.yaml", runs=4, generations=800, first=21)
    walls = []
    for flap in (False, True):
        out = tmp_path / ("flapping" if flap else "steady")
        start = time.monotonic()
        campaign = campaign_on_d(lab, nodes, spec, out, "--silence-timeout", FLAP_SILENCE)
        if flap:
            line_of(out, r"^r\d+ -> /opt_b")
            flapping(lab.hosts["b"], 10.0)
        text = finished(campaign, out)
        walls.append(time.monotonic() - start)
        rows = read_rows(out)
        assert sorted(r["run"] for r in rows) == ["r0001", "r0002", "r0003", "r0004"], text
        assert all(r["status"] == "succeeded" and r["bag_check"] == BAG_COMPLETE for r in rows)
        assert len({r["run_id"] for r in rows}) == 4
    print(f"figure: flapping {walls[1]:.1f} s, steady {walls[0]:.1f} s, "
          f"ratio {walls[1] / walls[0]:.2f}\n{text}")  # fmt: skip
    # no run done twice into two complete bags: one complete bag per seed, but for a run
    # re-sent whose first node's run was cancelled
    for seed in range(21, 25):
        bags = bags_of(nodes.bags, seed, "/opt_b") + bags_of(nodes.bags, seed, "/opt_c")
        succeeded = [b for b in bags if read_runs(b)[0].result.status == "succeeded"]
        assert len(succeeded) == 2, (seed, bags)  # the steady campaign's and the flapping one's


def test_an_optimiser_host_gone_for_good_ends_balancing_run_with_the_vanished_error(
    lab: Lab, tmp_path: Path
) -> None:
    optimizer = lab.procs.on("e", "balancing-optimizer-node")
    wait_for(lambda: "ready" in log_of(optimizer), 120, "the optimiser on e")
    log = tmp_path / "run.log"
    run = lab.hosts.popen(
        "d",
        [entry_point("balancing-run"), "--generations", "100000", "--population-size", "10",
         "--max-evaluations", "0", "--output-dir", str(tmp_path / "bags")],
        env=lab.env(), stdout=log.open("w"), stderr=subprocess.STDOUT,
    )  # fmt: skip
    wait_for(lambda: "started run" in log.read_text(), 120, "the run's start")
    lab.hosts["e"].link_up(False)
    cut = time.monotonic()
    try:
        code = run.wait(60)
        ended = time.monotonic() - cut
    finally:
        stop(run)
        stop(optimizer)
        lab.hosts["e"].link_up(True)
    text = log.read_text()
    print(f"figure: balancing-run ended {ended:.1f} s after the optimiser's host went")
    assert code == 1, text
    assert re.search(
        r"^error: the optimiser /balancing_optimizer is gone: its liveliness was lost .*; "
        r"run \S+ has no result$", text, re.M,
    ), text  # fmt: skip


def test_balancing_run_launched_on_one_host_is_watched_from_another(
    lab: Lab, tmp_path: Path
) -> None:
    """``balancing-run --launch --domain N --network`` on host a (its own domain: the lab's
    has nodes of these names), a plain rclpy subscriber on host c: every report arrives. The
    run waits for both subscribers (``min_subscribers: 2``, the recorder and the watcher), as
    the README says a watcher that must see the first reports asks: discovery across hosts on
    a loaded machine can take longer than the recorder's."""
    params = tmp_path / "watched.yaml"
    params.write_text("balancing_optimizer:\n  ros__parameters:\n    min_subscribers: 2\n")
    with reserve_domain() as reservation:
        env = dict(lab.env(), ROS_DOMAIN_ID=str(reservation.domain))
        heard = tmp_path / "heard.log"
        watcher = chatter(
            lab, "c", "reports", "/balancing_optimizer/generation", env=env, log=heard
        )
        wait_for(lambda: "ready" in heard.read_text(), 60, "the subscriber")
        log = tmp_path / "run.log"
        run = lab.hosts.popen(
            "a",
            [entry_point("balancing-run"), "--launch", "--domain", str(reservation.domain),
             "--network", "--generations", "300", "--population-size", "10",
             "--max-evaluations", "0", "--output-dir", str(tmp_path / "bags"),
             "--params-file", str(params)],
            env=env, stdout=log.open("w"), stderr=subprocess.STDOUT,
        )  # fmt: skip
        try:
            assert run.wait(240) == 0, log.read_text()
        finally:
            stop(run)
        run_id = re.search(r"^run\s+(\S+)$", log.read_text(), re.M).group(1)
        (bag,) = [p for p in (tmp_path / "bags").iterdir() if p.name == run_id]
        (recorded,) = read_runs(bag)
        published = int(recorded.result.reports_published)
        expected = [(run_id, g) for g in range(published)]

        def received() -> list[tuple[str, int]]:
            lines = heard.read_text().splitlines()
            return [(w[1], int(w[2])) for w in map(str.split, lines) if w[0] == "report"]

        wait_for(lambda: len(received()) >= published, 30, "every report on host c")
        stop(watcher)
    assert published == 301 and received() == expected


def test_namespaces_a_killed_test_run_left_are_removed_by_the_next() -> None:
    from balancing_dev.hosts import remove_stale

    gone = subprocess.Popen(["true"])
    gone.wait()
    name = f"{run_prefix(gone.pid)}x"
    subprocess.run(["ip", "netns", "add", name], check=True)
    inside = subprocess.Popen(["ip", "netns", "exec", name, "sleep", "600"])

    def started() -> bool:
        pids = subprocess.run(["ip", "netns", "pids", name], capture_output=True, text=True)
        return pids.stdout.strip() != ""

    wait_for(started, 10, "the process inside")
    mine = f"{run_prefix()}live"
    subprocess.run(["ip", "netns", "add", mine], check=True)
    try:
        assert name in remove_stale()
        assert name not in namespaces() and mine in namespaces()  # this run's own stay
        assert inside.wait(10) == -9
    finally:
        subprocess.run(["ip", "netns", "del", mine], check=False)
