"""The recorder's state machine (balancing_ros.bag.recording) fed event by event, without DDS.

An in-memory storage and fake ports stand for the bag folder, the graph, the archive clients and
the logger; a fake clock stands for time. The last tests use the real bag writer in a folder.
"""

from __future__ import annotations

import errno
import os
import signal
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from balancing_ros.bag.recording import (
    CLOSED_MEMORY,
    DISPLAY_GRACE,
    FILL_SECONDS,
    RETRY_SECONDS,
    BagFolder,
    FetchedReport,
    FetchRequest,
    Recording,
    RecordingSettings,
    Reply,
)
from balancing_ros.bag.types import GENERATION_TYPE, JOINT_STATE_TYPE, MARKERS_TYPE, RESULT_TYPE

TOPIC = "/opt/generation"
RESULT_TOPIC = "/opt/result"
SERVICE = "/opt/get_reports"
FULL = OSError(errno.ENOSPC, "No space left on device")


def report_bytes(run_id: str, generation: int) -> bytes:
    from balancing_interfaces.msg import GenerationReport
    from rclpy.serialization import serialize_message

    msg = GenerationReport(
        run_id=run_id, generation=generation, best_fitness=1.0 / (1 + generation)
    )
    msg.header.stamp.sec = 100 + generation
    return serialize_message(msg)


def result_bytes(run_id: str, published: int) -> bytes:
    from balancing_interfaces.msg import RunResult
    from rclpy.serialization import serialize_message

    return serialize_message(
        RunResult(run_id=run_id, generations=max(published - 1, 0), reports_published=published)
    )


@dataclass
class FakeBag:
    """A bag in memory; ``fail`` makes its writes, notes or close raise."""

    path: Path
    journal_path: Path
    fail: set[str]
    messages: int = 0
    written: list[tuple[str, str, int, bytes]] = field(default_factory=list)
    notes: dict[str, Any] = field(default_factory=dict)
    done: Path | None = None
    closed: bool = False

    def write(self, topic: str, msgtype: str, qos: list[Any], timestamp: int, data: bytes) -> None:
        if "write" in self.fail:
            raise FULL
        self.written.append((topic, msgtype, timestamp, data))
        self.messages += 1

    def note(self, **facts: Any) -> None:
        if "note" in self.fail:
            raise FULL
        self.notes.update(facts)

    def close(self) -> Path | None:
        if "close" in self.fail:
            raise FULL
        self.closed, self.done = True, self.path
        return self.path


class FakeStorage:
    folder = Path("bags")

    def __init__(self) -> None:
        self.bags: dict[str, FakeBag] = {}
        self.fail: set[str] = set()  # "open", "write", "note", "close"
        self.before: set[str] = set()

    def open(self, run_id: str) -> FakeBag:
        if "open" in self.fail:
            raise FULL
        bag = FakeBag(self.folder / run_id, self.folder / f"{run_id}.journal", self.fail)
        self.bags[run_id] = bag
        return bag

    def recorded_before(self, run_id: str) -> bool:
        return run_id in self.before


class FakePorts:
    def __init__(self) -> None:
        self.logs: list[tuple[str, str]] = []
        self.requests: list[FetchRequest] = []
        self.available = True

    def offered_qos(self, topic: str, msgtype: str) -> list[Any]:
        return []

    def fetch(self, request: FetchRequest) -> bool:
        if self.available:
            self.requests.append(request)
        return self.available

    def log(self, level: str, text: str) -> None:
        self.logs.append((level, text))

    def levels(self, level: str) -> list[str]:
        return [text for lv, text in self.logs if lv == level]


class Clock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


@dataclass
class Rig:
    machine: Recording
    storage: FakeStorage
    ports: FakePorts
    clock: Clock

    def reports(self, run_id: str, *generations: int) -> None:
        for g in generations:
            self.machine.message(TOPIC, GENERATION_TYPE, report_bytes(run_id, g), 10 + g)

    def result(self, run_id: str, published: int) -> None:
        self.machine.message(RESULT_TOPIC, RESULT_TYPE, result_bytes(run_id, published), 99)

    def wait(self, seconds: float) -> None:
        """Let time pass, the timer ticking as the node's does."""
        end = self.clock.now + seconds
        while self.clock.now < end:
            self.clock.now = min(end, self.clock.now + 0.25)
            self.machine.tick()

    def reply(self, request: FetchRequest, generations: list[int], **fields: Any) -> None:
        reports = [
            FetchedReport(request.run_id, g, 7 + g, report_bytes(request.run_id, g))
            for g in generations
        ]
        self.machine.fetched(request.token, Reply(True, reports=reports, **fields))

    def generations(self, run_id: str) -> list[int]:
        from balancing_ros.bag.cdr import scan

        return [
            scan(data, GENERATION_TYPE)[1]["generation"]
            for _, msgtype, _, data in self.storage.bags[run_id].written
            if msgtype == GENERATION_TYPE
        ]


@pytest.fixture
def rig() -> Rig:
    return make_rig()


def make_rig(**settings: Any) -> Rig:
    storage, ports, clock = FakeStorage(), FakePorts(), Clock()
    values = {"close_timeout": 1.0, "fetch_timeout": 2.0, "generation_topics": (TOPIC,)}
    machine = Recording(RecordingSettings(**{**values, **settings}), storage, ports, clock)
    return Rig(machine, storage, ports, clock)


def test_the_first_report_opens_the_run_and_duplicates_are_counted_not_written(rig) -> None:
    rig.reports("r", 0, 1, 1, 2)
    bag = rig.storage.bags["r"]
    assert rig.generations("r") == [0, 1, 2]
    assert [stamp for _, _, stamp, _ in bag.written] == [10, 11, 12]
    assert rig.machine.runs["r"].duplicates == 1
    assert rig.ports.logs == [("info", "run 'r': recording to bags/r")]


def test_a_result_with_every_report_closes_the_bag_at_once_with_its_counts(rig) -> None:
    rig.reports("r", 0, 1, 2)
    rig.result("r", 3)
    bag = rig.storage.bags["r"]
    assert bag.closed and "r" not in rig.machine.runs and not rig.ports.requests
    assert bag.notes == {"reports_recorded": 3, "reports_published": 3, "missing_reports": 0}
    assert rig.ports.logs[-1] == ("info", "run 'r': closed bags/r with 4 messages")


def test_a_result_first_opens_the_run_and_the_reports_complete_it(rig) -> None:
    rig.result("r", 2)
    assert not rig.storage.bags["r"].closed
    rig.reports("r", 0, 1)
    assert rig.storage.bags["r"].closed


def display(rig: Rig, stamp: int, topic: str = "/opt/best_design_markers") -> bytes:
    """A display (markers: their bytes need not decode for the routing) at ``stamp``."""
    kind = MARKERS_TYPE if topic.endswith("markers") else JOINT_STATE_TYPE
    data = f"{topic}@{stamp}".encode()
    rig.machine.message(topic, kind, data, stamp)
    return data


def displays_in(rig: Rig, run_id: str) -> list[tuple[str, int]]:
    bag = rig.storage.bags[run_id]
    return [
        (t, stamp)
        for t, kind, stamp, _ in bag.written
        if kind not in (GENERATION_TYPE, RESULT_TYPE)
    ]


def test_displays_go_to_the_run_of_their_node_held_until_it_begins(rig) -> None:
    display(rig, 5)  # a transient-local copy of an earlier run's markers
    display(rig, 9, "/other/worst_configuration")  # another node's
    display(rig, 12, "/opt/worst_configuration")  # this run's, before its first report came
    rig.reports("r", 1, 2)  # stamps 11, 12
    display(rig, 13)
    assert displays_in(rig, "r") == [
        ("/opt/worst_configuration", 12),
        ("/opt/best_design_markers", 13),
    ]
    rig.result("r", 2)
    assert "r" in rig.machine.runs  # open for the last display, published before the result
    display(rig, 98, "/opt/worst_configuration_unbalanced")
    rig.wait(DISPLAY_GRACE)
    assert rig.storage.bags["r"].closed and "r" not in rig.machine.runs
    assert len(displays_in(rig, "r")) == 3
    assert rig.storage.bags["r"].notes["missing_reports"] == 0
    rig.reports("s", 1)  # the other node's held display is not this node's run
    assert displays_in(rig, "s") == []


def test_a_gap_during_the_run_is_fetched_below_the_highest_report(rig) -> None:
    rig.reports("r", 0, 1, 4)
    rig.wait(FILL_SECONDS - 0.2)
    assert not rig.ports.requests  # not yet: once a second
    rig.wait(0.2)
    (request,) = rig.ports.requests
    assert (request.service, request.run_id, request.have, request.below) == (
        SERVICE, "r", [0, 1, 4], 4,
    )  # fmt: skip
    rig.wait(1.0)
    assert len(rig.ports.requests) == 1  # no second call while one goes on
    rig.reply(request, [2, 3], published=5)
    assert rig.generations("r") == [0, 1, 4, 2, 3]
    assert [s for _, _, s, _ in rig.storage.bags["r"].written[-2:]] == [9, 10]  # header stamps
    rig.result("r", 5)
    assert rig.storage.bags["r"].notes["reports_recovered"] == 2
    assert rig.ports.logs[-1][1].endswith("with 6 messages, 2 recovered from the optimiser")


def test_no_gap_no_fetch_and_an_unavailable_archive_is_asked_again_a_second_later(rig) -> None:
    rig.reports("r", 0, 1, 2)
    rig.wait(3.0)
    assert not rig.ports.requests
    rig.reports("r", 5)
    rig.ports.available = False
    rig.wait(1.0)
    assert not rig.ports.requests and "r" in rig.machine.runs
    rig.ports.available = True
    rig.wait(1.0)
    assert [r.below for r in rig.ports.requests] == [5]


def test_after_the_result_what_is_missing_is_fetched_in_chunks_then_the_bag_closes(rig) -> None:
    rig.reports("r", 0, 3)
    rig.result("r", 6)
    rig.wait(0.8)
    assert not rig.ports.requests  # the topics are not quiet for close_timeout yet
    rig.wait(0.4)
    (first,) = rig.ports.requests
    assert (first.have, first.below) == ([0, 3], 0)
    rig.reply(first, [1, 2], published=6, remaining=1, finished=True)
    second = rig.ports.requests[-1]
    assert second.have == [0, 1, 2, 3] and second.token != first.token
    rig.reply(second, [4], published=6, finished=True, message="the last report is not kept")
    bag = rig.storage.bags["r"]
    assert bag.closed and bag.notes["missing_reports"] == 1 and bag.notes["reports_recovered"] == 3
    (error,) = rig.ports.levels("error")
    assert error == "run 'r': bags/r: 1 of 6 reports missing (the last report is not kept)"


def test_a_refused_fetch_closes_the_bag_with_the_archives_reason(rig) -> None:
    rig.result("r", 3)
    rig.wait(1.2)
    (request,) = rig.ports.requests
    rig.machine.fetched(request.token, Reply(False, "run 'r' is not kept"))
    assert rig.storage.bags["r"].notes["missing_reports"] == 3
    assert rig.ports.levels("error") == [
        "run 'r': bags/r: 3 of 3 reports missing (run 'r' is not kept)"
    ]


def test_a_fetch_without_reply_times_out_and_a_late_reply_is_ignored(rig) -> None:
    rig.reports("r", 1)
    rig.result("r", 2)
    rig.wait(1.2)
    (request,) = rig.ports.requests
    rig.wait(1.75)
    assert "r" in rig.machine.runs  # fetch_timeout not yet over
    rig.wait(0.25)
    assert "r" not in rig.machine.runs
    assert "(the optimiser did not answer ~/get_reports)" in rig.ports.levels("error")[0]
    rig.reply(request, [0], published=2, finished=True)
    assert rig.generations("r") == [1]


def test_a_gaps_fetch_without_reply_during_the_run_keeps_the_bag_open(rig) -> None:
    """The optimiser out of reach for longer than fetch_timeout (its host's link cut) and
    back: the run is recorded complete in one bag."""
    rig.reports("r", 0, 2)
    rig.wait(1.0)
    (first,) = rig.ports.requests
    rig.wait(2.5)
    assert "r" in rig.machine.runs and not rig.storage.bags["r"].closed
    assert not rig.ports.levels("error")
    rig.wait(1.0)
    second = rig.ports.requests[-1]
    assert second.token != first.token and second.below == 2
    rig.reply(first, [1], published=3)  # the late reply of the timed-out call is ignored
    assert rig.generations("r") == [0, 2]
    rig.reply(second, [1], published=3)
    rig.result("r", 3)
    bag = rig.storage.bags["r"]
    assert bag.closed and bag.notes["missing_reports"] == 0 and bag.notes["reports_recovered"] == 1


def test_a_failed_call_during_the_run_keeps_recording(rig) -> None:
    rig.reports("r", 0, 2)
    rig.wait(1.0)
    (request,) = rig.ports.requests
    rig.machine.fetch_failed(request.token, "~/get_reports failed: boom")
    assert "r" in rig.machine.runs and not rig.ports.levels("error")
    rig.wait(1.0)
    assert len(rig.ports.requests) == 2


def test_no_archive_at_the_end_closes_the_bag_with_the_loss_counted(rig) -> None:
    rig.reports("r", 0)
    rig.result("r", 3)
    rig.ports.available = False
    rig.wait(1.2)
    bag = rig.storage.bags["r"]
    assert bag.closed and bag.notes["missing_reports"] == 2
    assert rig.ports.levels("error") == [
        f"run 'r': bags/r: 2 of 3 reports missing ({SERVICE} is not available)"
    ]


def test_an_unfinished_run_in_the_archive_is_looked_at_again_later() -> None:
    rig = make_rig(idle_timeout=1.0)
    rig.reports("r", 0)
    rig.wait(1.2)
    (request,) = rig.ports.requests  # the idle end-of-run fetch
    rig.reply(request, [], published=4, finished=False)
    assert "r" in rig.machine.runs
    rig.wait(1.2)
    second = rig.ports.requests[-1]
    rig.reply(second, [], published=4, finished=True)
    bag = rig.storage.bags["r"]
    assert bag.notes["missing_reports"] == 3 and bag.notes["result_missing"] == "true"
    assert "(no message for 1 s)" in rig.ports.levels("error")[0]


def test_the_idle_timeout_closes_a_run_without_its_result() -> None:
    rig = make_rig(idle_timeout=1.0)
    rig.ports.available = False
    rig.reports("r", 0, 1)
    rig.wait(1.0)
    assert "r" in rig.machine.runs
    rig.wait(0.25)
    bag = rig.storage.bags["r"]
    assert bag.closed and bag.notes == {"reports_recorded": 2, "result_missing": "true"}
    assert rig.ports.levels("error") == [
        f"run 'r': bags/r: closed without its result (no message for 1 s; {SERVICE} is not "
        "available)"
    ]


def test_a_run_of_results_only_has_no_archive_to_ask() -> None:
    rig = make_rig(generation_topics=())
    rig.result("r", 2)
    rig.wait(1.0)
    assert not rig.ports.requests and rig.storage.bags["r"].notes["missing_reports"] == 2
    assert rig.ports.levels("error") == [
        "run 'r': bags/r: 2 of 2 reports missing (no generation topic)"
    ]


def test_no_idle_timeout_keeps_a_run_open_until_the_recorder_stops(rig) -> None:
    rig.reports("r", 0, 1)
    rig.wait(60.0)
    assert "r" in rig.machine.runs and not rig.storage.bags["r"].closed
    rig.machine.close()
    assert rig.storage.bags["r"].closed
    assert (
        rig.ports.levels("info")[-1] == "run 'r': closed bags/r with 2 messages (recorder stopped)"
    )


def test_late_messages_of_a_closed_run_are_dropped_with_one_warning(rig) -> None:
    rig.reports("r", 0)
    rig.result("r", 1)
    rig.reports("r", 0, 1)
    assert rig.generations("r") == [0]
    assert rig.ports.levels("warn") == ["run 'r': messages after its bag was closed are dropped"]
    rig.clock.now += CLOSED_MEMORY + 1
    rig.reports("other", 0)  # a close later forgets the old run
    rig.result("other", 1)
    rig.reports("r", 5)
    assert "r" in rig.machine.runs  # a new recording of the run id


def test_a_transient_local_result_of_a_run_with_its_bag_is_ignored(rig) -> None:
    rig.storage.before.add("r")
    rig.result("r", 3)
    assert not rig.machine.runs and not rig.storage.bags


def test_a_malformed_message_is_logged_and_dropped(rig) -> None:
    rig.machine.message(TOPIC, GENERATION_TYPE, b"\x00\x01\x00\x00abc", 1)
    assert rig.ports.levels("error")[0].startswith(f"cannot record a message on {TOPIC}: ")
    rig.reports("r", 0)
    assert rig.generations("r") == [0]


def test_a_full_disk_costs_one_error_per_run_counts_the_loss_and_recording_resumes(rig) -> None:
    rig.storage.fail.add("open")
    rig.ports.available = False
    for run_id in ("a", "b"):
        rig.reports(run_id, *range(40))
        rig.result(run_id, 40)
    rig.wait(1.2)
    errors = rig.ports.levels("error")
    assert errors == [
        "run 'a': cannot open a bag in bags: No space left on device; retrying",
        "run 'b': cannot open a bag in bags: No space left on device; retrying",
    ]
    assert rig.ports.levels("warn") == [
        f"run '{run_id}': nothing recorded, 41 messages lost ({SERVICE} is not available)"
        for run_id in ("a", "b")
    ]
    rig.storage.fail.clear()
    rig.reports("c", 0)
    rig.result("c", 1)
    assert rig.storage.bags["c"].closed and len(rig.ports.levels("error")) == 2


def test_space_back_during_a_run_resumes_it_and_counts_what_was_lost(rig) -> None:
    rig.storage.fail.add("open")
    rig.reports("r", 0, 1)
    rig.clock.now += RETRY_SECONDS
    rig.storage.fail.clear()
    rig.reports("r", 2)
    assert rig.ports.logs[-1] == ("info", "run 'r': recording to bags/r (resumed)")
    assert rig.machine.runs["r"].unwritten == 2
    rig.result("r", 3)
    rig.ports.available = False
    rig.wait(1.2)
    assert rig.storage.bags["r"].notes["missing_reports"] == 2
    assert len(rig.ports.levels("error")) == 1  # the loss is a warning of the same run
    assert rig.ports.levels("warn") == [
        f"run 'r': bags/r: 2 of 3 reports missing ({SERVICE} is not available)"
    ]


def test_a_bag_that_cannot_be_built_keeps_its_journal_and_is_built_once_space_is_back(
    rig,
) -> None:
    rig.reports("r", 0, 1)
    rig.storage.fail.add("write")
    rig.reports("r", 2)  # the disk refuses it
    rig.result("r", 3)
    assert rig.ports.levels("error") == [
        "run 'r': cannot write to bags/r.journal: No space left on device; retrying"
    ]
    rig.ports.available = False
    rig.wait(1.2)
    assert "r" in rig.machine.runs and not rig.storage.bags["r"].closed  # the result is unwritten
    rig.wait(3.0)
    assert "r" in rig.machine.runs
    rig.storage.fail.clear()
    rig.wait(1.2)
    bag = rig.storage.bags["r"]
    assert bag.closed and bag.notes["missing_reports"] == 1
    assert len(rig.ports.levels("error")) == 1
    assert rig.ports.levels("info")[-1] == (
        f"run 'r': closed bags/r with 3 messages ({SERVICE} is not available)"
    )


def test_a_failing_close_is_retried_every_second(rig) -> None:
    rig.reports("r", 0)
    rig.storage.fail.add("close")
    rig.result("r", 1)
    (error,) = rig.ports.levels("error")
    assert "cannot write the bag" in error and "the journal bags/r.journal stays" in error
    rig.wait(0.8)
    assert "r" in rig.machine.runs
    rig.storage.fail.clear()
    rig.wait(0.4)
    assert rig.storage.bags["r"].closed and not rig.machine.runs


def test_with_the_real_writer_the_journal_holds_each_message_and_the_bag_is_whole(
    tmp_path,
) -> None:
    from balancing_ros.bag import check_bag, read_bag, recover
    from balancing_ros.bag.journal import read_journal

    settings = RecordingSettings(close_timeout=1.0, generation_topics=(TOPIC,))
    machine = Recording(settings, BagFolder(tmp_path, "mcap", 0), FakePorts(), Clock())
    for g in range(3):
        machine.message(TOPIC, GENERATION_TYPE, report_bytes("run/1", g), 10 + g)
        assert len(read_journal(tmp_path / "run_1.journal").messages) == g + 1
    machine.message(RESULT_TOPIC, RESULT_TYPE, result_bytes("run/1", 4), 20)
    machine.message(TOPIC, GENERATION_TYPE, report_bytes("run/1", 3), 13)
    assert [m.timestamp for m in read_bag(tmp_path / "run_1")] == [10, 11, 12, 13, 20]
    check = check_bag(tmp_path / "run_1")
    assert check.complete and check.reports_published == 4
    assert not list(tmp_path.glob("*.journal")) and not recover(tmp_path)


def test_a_killed_recorders_journal_is_recovered_into_a_bag(tmp_path) -> None:
    from balancing_ros.bag import check_bag, recover

    settings = RecordingSettings(generation_topics=(TOPIC,))
    data = [report_bytes("killed", g) for g in range(2)]
    pid = os.fork()
    if pid == 0:  # a recorder killed in the middle of its run
        try:
            machine = Recording(settings, BagFolder(tmp_path, "mcap", 0), FakePorts(), Clock())
            for g, report in enumerate(data):
                machine.message(TOPIC, GENERATION_TYPE, report, 1 + g)
        finally:
            os.kill(os.getpid(), signal.SIGKILL)
    _, status = os.waitpid(pid, 0)
    assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL
    assert (tmp_path / "killed.journal").exists() and not (tmp_path / "killed").exists()
    (outcome,) = recover(tmp_path)
    assert outcome.finalised is not None and outcome.finalised.messages == 2
    check = check_bag(tmp_path / "killed")
    assert check.reports_recorded == 2 and not check.has_result
