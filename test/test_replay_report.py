"""Replay over real DDS to a subscriber in the test, the report command, and bad bags for both."""

from __future__ import annotations

import re
import subprocess
import time
from pathlib import Path

import pytest

from balancing_dev.bags import GENERATION_TOPIC, RESULT_TOPIC, run_messages, write_bag
from balancing_dev.processes import entry_point
from balancing_dev.waits import EVENT_TIMEOUT, spin_until

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def foreign_bag(folder: Path) -> Path:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    String = store.types["std_msgs/msg/String"]
    path = folder / "chatter"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        writer.write(conn, 1, store.serialize_cdr(String(data="hello"), "std_msgs/msg/String"))
    return path


class Listener:
    """Subscribes to both topics with the optimiser's QoS and keeps what arrives of one run
    (other traffic is ignored), with times."""

    def __init__(self, node: object, run_id: str) -> None:
        from balancing_interfaces.msg import GenerationReport, RunResult

        from balancing_ros.nodes.qos import GENERATION_QOS, RESULT_QOS

        self.node = node
        self.run_id = run_id
        self.got: dict[str, list] = {GENERATION_TOPIC: [], RESULT_TOPIC: []}
        self.times: list[float] = []
        for topic, kind, qos in (
            (GENERATION_TOPIC, GenerationReport, GENERATION_QOS),
            (RESULT_TOPIC, RunResult, RESULT_QOS),
        ):
            node.create_subscription(kind, topic, self._keep(topic), qos)

    def _keep(self, topic: str):
        def keep(msg: object) -> None:
            if msg.run_id != self.run_id:
                return
            self.got[topic].append(msg)
            self.times.append(time.monotonic())

        return keep

    def wait(self, count: int, proc: subprocess.Popen, timeout: float = 120.0) -> None:
        spin_until(self.node, lambda: self.total >= count or proc.poll() not in (None, 0), timeout)
        if self.total < count:
            out = proc.communicate(timeout=60)
            pytest.fail(f"{self.total} of {count} messages arrived; replay said {out}")

    @property
    def total(self) -> int:
        return sum(len(v) for v in self.got.values())


def replay(processes, bag: Path, *args: str) -> subprocess.Popen:
    return processes.start("balancing-replay", str(bag), *args)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_replay_delivers_the_same_messages_in_order(storage, processes, make_node, tmp_path):
    from balancing_dev.processes import log_of

    # More reports than the subscriber's keep-last depth (50): replay must not flood it. A
    # keep-last reader drops what it has not taken in time whatever the publisher does, so the
    # pace is one that a subscriber starved of CPU for a second still keeps up with.
    sent = run_messages("replayed", 120)
    bag = write_bag(tmp_path, sent, storage, spacing=1.0)  # 121 s recorded
    listener = Listener(make_node("listener"), "replayed")
    proc = replay(processes, bag, "--rate", "0", "--max-rate", "40", "--wait", "60")
    listener.wait(len(sent), proc)
    assert proc.wait(60) == 0, log_of(proc)
    took = float(re.search(r"replayed 121 of 121 messages .* in ([0-9.]+) s", log_of(proc))[1])
    assert took < 10.0  # --rate 0 ignores the 121 s the bag spans
    for topic in (GENERATION_TOPIC, RESULT_TOPIC):
        assert listener.got[topic] == [m for t, m in sent if t == topic]


def test_replay_keeps_recorded_timing_scaled_by_rate(processes, make_node, tmp_path):
    sent = run_messages("timed", 6, with_result=False)
    bag = write_bag(tmp_path, sent, spacing=0.4)  # 2.0 s from first to last
    listener = Listener(make_node("listener"), "timed")
    proc = replay(processes, bag, "--rate", "4", "--wait", "60")
    listener.wait(len(sent), proc)
    span = listener.times[-1] - listener.times[0]
    assert 0.4 <= span <= 1.5, span  # 2.0 s / 4; rate 1 would take 2.0 s, rate 0 a few ms
    assert proc.wait(60) == 0


def test_replay_only_the_topics_asked_for(processes, make_node, tmp_path):
    sent = run_messages("only-result", 4)
    bag = write_bag(tmp_path, sent)
    listener = Listener(make_node("listener"), "only-result")
    proc = replay(processes, bag, "--rate", "0", "--topics", RESULT_TOPIC, "--wait", "60")
    listener.wait(1, proc)
    assert proc.wait(60) == 0
    spin_until(listener.node, lambda: False, 0.3)
    assert listener.got == {GENERATION_TOPIC: [], RESULT_TOPIC: [sent[-1][1]]}


@pytest.fixture(scope="module")
def bad_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, str]]:
    """Paths that are not usable bags, with the words their error must contain."""
    tmp_path = tmp_path_factory.mktemp("bad")
    text = tmp_path / "notes.txt"
    text.write_text("not a bag\n")
    empty = tmp_path / "empty"
    empty.mkdir()
    good = write_bag(tmp_path, run_messages("cut", 20))
    storage = good / "cut.mcap"
    storage.write_bytes(storage.read_bytes()[:60])  # before the first message
    lite = write_bag(tmp_path, run_messages("cut-lite", 20), "sqlite3")
    db = lite / "cut-lite.db3"
    db.write_bytes(db.read_bytes()[:1000])
    return {
        "missing": (tmp_path / "nothing", "no such bag"),
        "text file": (text, "not a readable rosbag2 bag"),
        "empty folder": (empty, "not a readable rosbag2 bag"),
        "truncated mcap": (good, "cannot be read: cut.mcap is cut short"),
        "truncated sqlite3": (lite, "not a readable rosbag2 bag"),
        "foreign topics": (foreign_bag(tmp_path), "holds none of balancing_ros's topics"),
    }


CASES = ["missing", "text file", "empty folder", "truncated mcap", "truncated sqlite3", "foreign"]


@pytest.mark.parametrize("case", CASES)
def test_replay_refuses_bad_bags(case, bad_bags, ros_env) -> None:
    path, words = bad_bags["foreign topics" if case == "foreign" else case]
    done = subprocess.run(
        [entry_point("balancing-replay"), str(path), "--rate", "0", "--wait", "0"],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert done.returncode != 0
    assert words in done.stderr and str(path) in done.stderr
    if case == "foreign":
        assert "/chatter (std_msgs/msg/String)" in done.stderr


def test_replay_refuses_unknown_topics_and_negative_rates(tmp_path, ros_env) -> None:
    bag = write_bag(tmp_path, run_messages("r", 2))
    for args, words in (
        (["--topics", "/chatter"], "no such topic of balancing_ros: /chatter"),
        (["--rate", "-1"], "must not be negative"),
    ):
        done = subprocess.run(
            [entry_point("balancing-replay"), str(bag), *args],
            env=ros_env,
            capture_output=True,
            text=True,
            timeout=30,
        )
        assert done.returncode == 2 and words in done.stderr


def test_report_prints_the_summary_and_writes_pngs(tmp_path, ros_env, capsys) -> None:
    from balancing_ros.cli.report import main

    puma = write_bag(tmp_path, run_messages("puma-run", 15, "puma560"))
    apr = write_bag(tmp_path, run_messages("apr-run", 15, "apr20"))
    figures = tmp_path / "figures"
    no_ros = {k: v for k, v in ros_env.items() if not k.startswith(("AMENT", "ROS"))}
    done = subprocess.run(
        [entry_point("balancing-report"), str(puma)],
        env=no_ros,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert main([str(apr), "--output", str(figures)]) == 0
    for out, model in ((done.stdout, "puma560"), (capsys.readouterr().out, "apr20 case 1")):
        lines = dict(line.split(maxsplit=1) for line in out.splitlines() if " " in line)
        assert lines["algorithm"] == "tlbo" and lines["seed"] == "12345678901"
        assert lines["status"] == "succeeded: budget used"
        assert lines["evaluations"] == "750"
        assert lines["generations"] == "15 (15 reports recorded)"
        assert lines["x4"] == "225" and lines["x2"] == "-2.5"
        assert re.search(rf"^model +{model}$", out, re.M)
        assert re.search(r"^best fitness +6\.666666682$", out, re.M)
        assert re.search(r"^wall time +16\.500 s$", out, re.M)
    puma_pngs = sorted(p.name for p in puma.glob("*.png"))
    assert puma_pngs == ["puma-run-convergence.png", "puma-run-objectives.png"]
    assert sorted(p.name for p in figures.iterdir()) == ["apr-run-convergence.png"]
    for png in [*puma.glob("*.png"), *figures.glob("*.png")]:
        assert png.read_bytes().startswith(PNG_MAGIC) and png.stat().st_size > 10_000


def test_report_summary_figures_and_incomplete_runs(tmp_path) -> None:
    from balancing_ros.bag import read_runs
    from balancing_ros.cli.report import convergence_figure, objectives_figure, summary

    sent = run_messages("open", 8, "puma560", with_result=False)
    (run,) = read_runs(write_bag(tmp_path, sent))
    text = summary(run)
    assert "incomplete (no result in the bag)" in text
    assert re.search(r"^model +puma560$", text, re.M) and re.search(r"^  f4 +\S+$", text, re.M)
    fig = convergence_figure(run)
    by_generation, by_evaluations = fig.axes[:2]
    assert by_generation.get_yscale() == "log"
    assert list(by_generation.lines[0].get_xdata()) == list(range(1, 9))
    assert list(by_evaluations.lines[0].get_xdata()) == [50 * g for g in range(1, 9)]
    assert list(by_generation.lines[0].get_ydata()) == [m.best_fitness for _, m in sent]
    pairs = [ax for ax in objectives_figure(run).axes if ax.get_visible() and ax.get_xlabel()]
    assert len(pairs) == 6 and {ax.get_xlabel() for ax in pairs} == {"f1", "f2", "f3"}
    negative = run_messages("neg", 3, "apr20")
    for _, msg in negative:
        msg.best_fitness = -msg.best_fitness
    (run,) = read_runs(write_bag(tmp_path, negative))
    assert convergence_figure(run).axes[0].get_yscale() == "linear"
    assert objectives_figure(run) is None  # one objective: no objective-space plot
    assert re.search(r"^model +apr20 case 1$", summary(run), re.M)


@pytest.mark.parametrize("case", CASES)
def test_report_refuses_bad_bags(case, bad_bags, capsys) -> None:
    from balancing_ros.cli.report import main

    path, words = bad_bags["foreign topics" if case == "foreign" else case]
    assert main([str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and words in err


def test_report_output_folder_that_cannot_be_made(tmp_path, capsys) -> None:
    from balancing_ros.cli.report import main

    bag = write_bag(tmp_path, run_messages("r", 3))
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main([str(bag), "--output", str(blocker / "sub")]) == 2
    assert "cannot write the figures" in capsys.readouterr().err
    assert not list(bag.glob("*.png"))


def test_a_replay_recorded_by_a_running_recorder_gives_the_same_messages(processes, tmp_path):
    from rclpy.serialization import deserialize_message

    from balancing_dev.bags import assert_bag_holds, bag_done
    from balancing_dev.waits import wait_until
    from balancing_ros.bag import check_bag, read_bag
    from balancing_ros.nodes.qos import kind_of_type

    (tmp_path / "original").mkdir()
    sent = run_messages("again", 2000)
    bag = write_bag(tmp_path / "original", sent, spacing=0.001)
    folder = tmp_path / "bags"
    folder.mkdir()
    recorder = processes.start("balancing-recorder", "--ros-args", "-p", f"output_dir:={folder}")
    # no pause, no rate limit: the recorder's queue takes the burst
    args = ["--rate", "0", "--max-rate", "0", "--nodes", "balancing_recorder", "--wait", "60"]
    proc = replay(processes, bag, *args)
    assert proc.wait(120) == 0, proc.communicate()
    wait_until(lambda: bag_done(folder / "again"), 60, recorder)

    def payloads(path):
        return [
            (m.topic, deserialize_message(m.data, kind_of_type(m.msgtype).msg_type))
            for m in read_bag(path)
        ]

    assert payloads(folder / "again") == payloads(bag) == sent
    assert check_bag(folder / "again").complete
    assert_bag_holds(folder / "again", sent)  # also decoded by mcap-ros2-support


def test_replay_waits_for_the_subscribers_it_is_told_about(processes, tmp_path, make_node):
    from balancing_dev.processes import log_of

    sent = run_messages("told", 3)
    bag = write_bag(tmp_path, sent)
    listener = Listener(make_node("listener"), "told")
    proc = replay(processes, bag, "--rate", "0", "--nodes", "balancing_recorder", "--wait", "2")
    spin_until(listener.node, lambda: proc.poll() is not None, EVENT_TIMEOUT)
    assert proc.wait(60) == 1
    assert "not yet balancing_recorder" in log_of(proc) and "nothing replayed" in log_of(proc)
    assert listener.total == 0
    # the listener is matched within the wait; a second subscriber never comes
    proc = replay(processes, bag, "--rate", "0", "--subscribers", "2", "--wait", "10")
    spin_until(listener.node, lambda: proc.poll() is not None, EVENT_TIMEOUT)
    assert proc.wait(60) == 1 and "(1 matched)" in log_of(proc) and listener.total == 0
