"""Recording at the optimiser's full rate over real DDS: nothing lost, and every loss counted.

Real optimiser and recorder processes; bags are decoded with rosbags and, independently, with
the ``mcap-ros2-support`` decoder from the schemas in the file.
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from balancing_dev.bags import bag_done, independently, journal_count
from balancing_dev.processes import entry_point, log_of
from balancing_dev.runs import start_run
from balancing_dev.waits import EVENT_TIMEOUT, call, spin_until, wait_for_service, wait_until

FULL_RATE = ["-p", "model:=apr20", "-p", "case_id:=1", "-p", "algorithm:=tlbo"]
FULL_RATE += ["-p", "population_size:=4", "-p", "seed:=3", "-p", "max_evaluations:=0"]
SLOW_SUBSCRIBER = """
import time, rclpy
from balancing_interfaces.msg import GenerationReport
rclpy.init()
node = rclpy.create_node("slow_subscriber")
node.create_subscription(GenerationReport, "/balancing_optimizer/generation",
                         lambda msg: time.sleep(0.2), 10)
try:
    rclpy.spin(node)
except BaseException:
    pass
"""


def journal_generations(path: Path) -> set[int]:
    """The generation numbers of the reports in a journal (empty while it is not there)."""
    from balancing_ros.bag.cdr import scan
    from balancing_ros.bag.journal import JournalError, read_journal

    try:
        contents = read_journal(path)
    except (OSError, JournalError):
        return set()
    types = {c.id: c.msgtype for c in contents.connections.values()}
    return {
        scan(m.data, types[m.connection])[1]["generation"]
        for m in contents.messages
        if types[m.connection].endswith("GenerationReport")
    }


def optimiser_args(generations: int, *extra: str) -> list[str]:
    return ["--ros-args", *FULL_RATE, "-p", f"generations:={generations}", *extra]


class Starter:
    """Starts runs on ``~/start`` and collects RunResults (no report subscription of its own)."""

    def __init__(self, make_node) -> None:
        from balancing_interfaces.msg import RunResult
        from std_srvs.srv import Trigger

        from balancing_ros.nodes.qos import RESULT_QOS

        self.node = make_node("run_starter")
        self.results: dict[str, object] = {}
        self.node.create_subscription(
            RunResult,
            "/balancing_optimizer/result",
            lambda msg: self.results.__setitem__(msg.run_id, msg),
            RESULT_QOS,
        )
        self.start_client = self.node.create_client(Trigger, "/balancing_optimizer/start")

    def start(self, server: subprocess.Popen) -> str:

        wait_for_service(self.start_client, server)
        return start_run(self.node, self.start_client)

    def wait(self, run_id: str, timeout: float = 300.0) -> object:
        assert spin_until(self.node, lambda: run_id in self.results, timeout), "no result"
        return self.results[run_id]

    def generation_subscribers(self) -> int:
        from balancing_ros.nodes.qos import GENERATION_TOPIC, generation_subscribers

        return generation_subscribers(self.node, GENERATION_TOPIC)


def bag_of(folder: Path, run_id: str, proc: subprocess.Popen, timeout: float = 120.0) -> Path:
    """The finished bag of a run (its name is the run id) in a recorder's folder."""
    wait_until(lambda: bag_done(folder / run_id), timeout, proc)
    return folder / run_id


def assert_whole(bag: Path, result: object) -> list:
    """Every report the run published and its result are in the bag, decoded two ways."""
    from balancing_ros.bag import check_bag

    check = check_bag(bag)
    assert check.complete, check.describe()
    assert check.reports_published == result.reports_published > 0
    first = check.reports[0].generation
    assert [r.generation for r in check.reports] == list(range(first, first + len(check.reports)))
    decoded = independently(bag)  # mcap-ros2-support, from the schemas in the file
    generations = [m.generation for topic, m in decoded if topic.endswith("/generation")]
    assert generations == [r.generation for r in check.reports]
    assert [m.run_id for topic, m in decoded if topic.endswith("/result")] == [result.run_id]
    return check.reports


@pytest.fixture
def recorder(processes, tmp_path: Path):
    def start(*params: str, folder: Path | None = None):
        folder = folder or tmp_path / "bags"
        folder.mkdir(exist_ok=True)
        args = ["--ros-args", "-p", f"output_dir:={folder}"]
        for param in params:
            args += ["-p", param]
        return processes.start("balancing-recorder", *args), folder

    return start


def test_a_20000_generation_run_at_full_rate_is_whole_in_its_bag_beside_a_slow_subscriber(
    processes, recorder, make_node, ros_env
) -> None:
    rec, folder = recorder()
    log = processes.logs / "slow-subscriber.log"
    slow = subprocess.Popen(
        [sys.executable, "-c", SLOW_SUBSCRIBER],
        env=ros_env,
        stdout=log.open("w"),
        stderr=subprocess.STDOUT,
    )
    slow.log_path = log  # type: ignore[attr-defined]
    processes.started.append(slow)
    server = processes.start(
        "balancing-optimizer-node", *optimiser_args(20_000, "-p", "min_subscribers:=1")
    )
    starter = Starter(make_node)
    assert spin_until(starter.node, lambda: starter.generation_subscribers() >= 2, EVENT_TIMEOUT)
    run_id = starter.start(server)
    result = starter.wait(run_id)
    assert result.status == "succeeded" and result.reports_published == 20_001
    reports = assert_whole(bag_of(folder, run_id, rec), result)
    assert reports[-1].best_fitness == result.best_fitness
    assert slow.poll() is None and rec.poll() is None
    assert "[ERROR]" not in log_of(rec)


def test_the_recorder_takes_a_full_rate_run_in_batches_with_no_sample_per_report(
    processes, recorder, make_node
) -> None:
    from balancing_ros.bag import check_bag
    from balancing_ros.nodes.qos import GENERATION_TOPIC, batch_topic

    rec, folder = recorder()
    server = processes.start(
        "balancing-optimizer-node", *optimiser_args(5000, "-p", "min_subscribers:=1")
    )
    starter = Starter(make_node)
    node = starter.node
    # the recorder is on ~/generation_batch only (a direct subscription lasts while it cannot
    # tell yet that the publisher of ~/generation also batches)
    assert spin_until(
        node,
        lambda: (
            node.count_subscribers(batch_topic(GENERATION_TOPIC)) == 1
            and node.count_subscribers(GENERATION_TOPIC) == 0
        ),
        EVENT_TIMEOUT,
    )
    run_id = starter.start(server)
    result = starter.wait(run_id)
    assert result.reports_published == 5001
    bag = bag_of(folder, run_id, rec)
    assert_whole(bag, result)
    assert check_bag(bag).reports_recovered == 0  # every report came live, in batches
    assert node.count_subscribers(GENERATION_TOPIC) == 0


def test_sigkill_mid_run_then_recover_gives_a_prefix_and_a_restarted_recorder_the_whole_run(
    processes, recorder, make_node, ros_env
) -> None:
    from balancing_ros.bag import check_bag

    first, folder = recorder("recover_on_start:=false")
    server = processes.start("balancing-optimizer-node", *optimiser_args(20_000))
    starter = Starter(make_node)
    run_id = starter.start(server)  # no wait for the recorder: it may miss the first reports
    journal = folder / f"{run_id}.journal"
    # ... and fetches them from the optimiser while the run goes on
    wait_until(lambda: len(journal_generations(journal) & {0, 1999}) == 2, 120, first)
    seen = journal_count(journal)
    first.send_signal(signal.SIGKILL)
    first.wait(10)
    done = subprocess.run(
        [entry_point("balancing-recorder"), "--recover", str(folder)],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    prefix = check_bag(folder / run_id)
    assert not prefix.has_result and prefix.duplicates == 0
    assert prefix.reports_recorded >= seen  # nothing the journal held is lost
    assert [r.generation for r in prefix.reports] == list(range(prefix.reports_recorded))
    # A recorder started while the run goes on misses its beginning, then fetches it.
    second, _ = recorder(folder=folder)
    result = starter.wait(run_id)
    whole = bag_of(folder, f"{run_id}-1", second)
    assert_whole(whole, result)
    assert check_bag(whole).reports_recovered >= prefix.reports_recorded


def test_a_recorder_started_after_the_run_fetches_every_report(
    processes, recorder, make_node
) -> None:
    server = processes.start("balancing-optimizer-node", *optimiser_args(300))
    starter = Starter(make_node)
    run_id = starter.start(server)
    result = starter.wait(run_id)
    rec, folder = recorder()  # the result is transient-local: the recorder still gets it
    bag = bag_of(folder, run_id, rec)
    assert_whole(bag, result)
    from balancing_ros.bag import check_bag

    wait_until(lambda: "closed" in log_of(rec), 10, rec)
    assert check_bag(bag).reports_recovered == 301
    assert "301 recovered from the optimiser" in log_of(rec)


def test_what_cannot_be_recovered_is_an_error_a_count_in_the_bag_and_a_strict_report(
    processes, recorder, make_node, ros_env
) -> None:
    from balancing_ros.bag import check_bag
    from balancing_ros.bag.writer import custom_data

    server = processes.start(
        "balancing-optimizer-node", *optimiser_args(300, "-p", "report_archive_seconds:=0.0")
    )
    starter = Starter(make_node)
    run_id = starter.start(server)
    result = starter.wait(run_id)
    rec, folder = recorder()
    bag = bag_of(folder, run_id, rec)
    wait_until(lambda: "closed" in log_of(rec), 10, rec)  # logged once the bag is in place
    assert re.search(r"\[ERROR\].*: 301 of 301 reports missing \(run .* is not kept", log_of(rec))
    assert custom_data(bag)["missing_reports"] == "301"
    check = check_bag(bag)
    assert check.has_result and check.reports_missing == 301 and not check.complete
    no_ros = {k: v for k, v in ros_env.items() if not k.startswith(("AMENT", "ROS"))}
    for strict, code in ((False, 0), (True, 1)):
        args = [entry_point("balancing-report"), str(bag), *(["--strict"] if strict else [])]
        done = subprocess.run(args, env=no_ros, capture_output=True, text=True, timeout=60)
        assert done.returncode == code, done.stderr
        assert "incomplete: 301 of 301 reports missing" in done.stdout
    assert result.reports_published == 301


def test_the_archive_serves_missing_reports_in_chunks_within_its_size(processes, make_node) -> None:
    from balancing_interfaces.srv import GetReports

    server = processes.start(
        "balancing-optimizer-node", *optimiser_args(300, "-p", "report_archive_size:=150")
    )
    starter = Starter(make_node)
    run_id = starter.start(server)
    starter.wait(run_id)
    client = starter.node.create_client(GetReports, "/balancing_optimizer/get_reports")
    wait_for_service(client, server)
    reply = call(starter.node, client, GetReports.Request(run_id=run_id, max_reports=100))
    assert reply.success and reply.finished and reply.published == 301
    assert "first 151 reports are no longer kept" in reply.message
    assert [r.generation for r in reply.reports] == list(range(151, 251))
    assert reply.remaining == 50
    have = [r.generation for r in reply.reports] + [300, 299]
    reply = call(starter.node, client, GetReports.Request(run_id=run_id, have=have))
    assert [r.generation for r in reply.reports] == list(range(251, 299))
    assert reply.remaining == 0
    reply = call(starter.node, client, GetReports.Request(run_id="no-such-run"))
    assert not reply.success and "not kept" in reply.message
