"""Recorder node: one rosbag2 bag per optimisation run, complete, and safe against being killed.

Records the optimiser's ``generation`` and ``result`` topics (parameter ``topics``) and opens a
bag at the first message of each new run id, named after the run id made safe for a file name
(``-1``, ``-2``... when taken; never overwriting) inside ``output_dir``. The reports come from
``<generation topic>_batch`` (GenerationBatch: many serialized reports per DDS sample, see
balancing_ros.nodes.report_batches), which costs the optimiser far less than one sample per
report; the generation topic itself is subscribed to, with a deep queue (``queue_depth``), only
while one of its publishers (``balancing-replay``, another program) does not publish batches.
Either way they are stored as messages of the generation topic. The message path only scans a
report's run id and generation (balancing_ros.bag.cdr) and appends it to the journal, taking
whatever else is queued in the same callback.

Completeness: a run's RunResult says how many reports it published. While a run goes on, the
reports missing below the highest one received (the beginning of a run the recorder joined late,
samples DDS dropped) are fetched every second from the optimiser's ``get_reports`` service
(balancing_ros.nodes.report_archive); after the result, once the run's topics have been quiet for
``close_timeout`` seconds, whatever is still missing is fetched the same way. The bag is closed
when it holds the result and every report, after that fetch, at SIGINT/SIGTERM, or after
``idle_timeout`` seconds without messages. What could not be fetched is logged as an error with
its count and written into the bag's ``custom_data`` (``missing_reports``,
``reports_published``, ``reports_recorded``, ``reports_recovered``).

Each message is stored with its publication time (the DDS source timestamp; a batched or
fetched report with its header stamp), so the bag keeps the optimiser's order across topics.

Crash safety: every message is appended to ``<name>.journal`` (see balancing_ros.bag.journal)
as soon as it is taken from DDS, before the next one is taken, and the standard bag ``<name>/``
is built from the journal when the bag is closed. After SIGKILL, every message taken is kept:
the loss is at most the messages still queued in DDS for the recorder. With ``journal_sync``
N > 0 the journal is also synced to disk every N messages, so a power cut loses at most N.
``balancing-recorder --recover PATH`` (or the next start-up in the same folder) turns a killed
recorder's journals into bags. A full disk costs one error per run: bags are retried every
second and recording resumes by itself once space is free.
"""

from __future__ import annotations

import argparse
import functools
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from balancing_interfaces.srv import GetReports
from rclpy.client import Client
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.subscription import Subscription
from rclpy.utilities import remove_ros_args
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from balancing_ros.bag import RunBag, list_runs, recover, typestore
from balancing_ros.bag.cdr import scan
from balancing_ros.bag.recover import recover_command
from balancing_ros.bag.writer import MISSING_KEY, STORAGES, custom_data
from balancing_ros.nodes.parameters import float_range, integer_range, read_only
from balancing_ros.nodes.qos import (
    BATCH_MSG_TYPE,
    GENERATION,
    GENERATION_TOPIC,
    RESULT,
    RESULT_TOPIC,
    TopicKind,
    batch_topic,
    kind_of_topic,
)
from balancing_ros.nodes.runner import StartupError, run_node

NODE_NAME = "balancing_recorder"
ARCHIVE_SERVICE = "get_reports"  # the optimiser's service next to its topics
DRAIN = 500  # queued messages one take takes at most
BATCH_SECONDS = 0.1  # how long one callback goes on taking a flowing topic's messages
POLL_SECONDS = 0.005  # the pause between two takes while messages flow
INFINITE_NS = 2**63 - 1  # RMW_DURATION_INFINITE
RETRY_SECONDS = 1.0  # between attempts to open a bag or build one after a write error
FILL_SECONDS = 1.0  # during a run, fetch reports missing below the highest one this often
CLOSED_MEMORY = 30.0  # seconds a closed run's late messages (DDS repairs) are dropped
BATCH_DEPTH = 1000  # batches queued while the recorder is busy (about 64 MB at most)
DIRECT_GRACE = 2.0  # seconds a direct subscription outlives the last publisher that needed it


def bag_qos(profile: QoSProfile, resolved: bool = False) -> Qos:
    """The rosbags form of an rclpy QoS profile (stored as the topic's offered QoS).

    A publisher's discovered profile is stored as it is; ``resolved`` fills in what rmw offers
    for a profile's system defaults (automatic liveliness, infinite durations), for a topic whose
    publisher is no longer seen.
    """

    def duration(value: Any) -> QosTime:
        nanoseconds = int(value.nanoseconds)
        if resolved and nanoseconds == 0:
            nanoseconds = INFINITE_NS
        sec, nsec = divmod(nanoseconds, 1_000_000_000)
        return QosTime(sec, nsec)

    liveliness = profile.liveliness.name
    if resolved and liveliness == "SYSTEM_DEFAULT":
        liveliness = "AUTOMATIC"
    return Qos(
        history=QosHistory[profile.history.name],
        depth=profile.depth,
        reliability=QosReliability[profile.reliability.name],
        durability=QosDurability[profile.durability.name],
        deadline=duration(profile.deadline),
        lifespan=duration(profile.lifespan),
        liveliness=QosLiveliness[liveliness],
        liveliness_lease_duration=duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )


@dataclass
class OpenRun:
    """A run being recorded: its bag (None while it cannot be opened) and what it holds."""

    run_id: str
    bag: RunBag | None
    last_seen: float
    generation_topic: str | None = None
    qos: dict[str, list[Qos]] = field(default_factory=dict)
    have: set[int] = field(default_factory=set)  # generation numbers in the journal
    duplicates: int = 0
    result: Any | None = None  # the RunResult, once it arrived
    result_at: float = 0.0
    pending_result: tuple | None = None  # (topic, stamp, data) of a result not yet written
    recovered: int = 0
    archive_published: int | None = None  # what the optimiser's archive said the run published
    fetch_deadline: float | None = None  # set while a GetReports call is going
    fetch_below: int = 0  # 0: the end-of-run fetch; n: a fetch during the run, below n
    fill_at: float | None = None  # when to fetch next, during the run, what is missing below
    top: int = -1  # the highest generation received
    retry_at: float = 0.0
    faulted: bool = False  # an error was logged for this run already
    close_at: float | None = None  # when to try again to build a bag that could not be built
    close_why: str = ""
    unwritten: int = 0  # reports that could not be written (full disk)

    @property
    def expected(self) -> int | None:
        """Reports the run published, when known (from its result or the optimiser's archive)."""
        result = self.result
        if result is not None and (result.reports_published or result.generations == 0):
            return int(result.reports_published)
        return self.archive_published


def check_output_dir(path: str, create: bool) -> Path:
    """The output folder, resolved; StartupError when missing, not a folder or not writable."""
    folder = Path(path).expanduser()
    if create:
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StartupError(f"cannot create output_dir {folder}: {exc.strerror}") from None
    if not folder.exists():
        raise StartupError(
            f"output_dir {folder} does not exist (create it or set create_output_dir:=true)"
        )
    if not folder.is_dir():
        raise StartupError(f"output_dir {folder} is not a folder")
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise StartupError(f"output_dir {folder} is not writable: {exc.strerror}") from None
    return folder.resolve()


class RecorderNode(Node):
    """Writes every run seen on the optimiser's topics to its own bag."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        output_dir = self.declare_parameter(
            "output_dir",
            "bags",
            read_only("Folder for the bags (relative: to the working folder)"),
        ).value
        create = self.declare_parameter(
            "create_output_dir", False, read_only("Create output_dir when it does not exist")
        ).value
        topics = self.declare_parameter(
            "topics",
            [GENERATION_TOPIC, RESULT_TOPIC],
            read_only("Topics to record; each name ends in 'generation' or 'result'"),
        ).value
        self._storage = self.declare_parameter(
            "storage", "mcap", read_only(f"Bag storage: {' or '.join(STORAGES)}")
        ).value
        self._sync = self.declare_parameter(
            "journal_sync",
            1000,
            read_only(
                "Sync the journal to disk every N messages, and at the end of each run (0: only "
                "then); an operating-system crash loses at most N, a killed recorder none it wrote",
                **integer_range(0, 1_000_000),
            ),
        ).value
        depth = self.declare_parameter(
            "queue_depth",
            100_000,
            read_only(
                "Messages each subscription queues while the recorder is busy",
                **integer_range(1, 10_000_000),
            ),
        ).value
        self._close_timeout = self.declare_parameter(
            "close_timeout",
            5.0,
            read_only(
                "Seconds without a message of a run, after its result, before the reports still "
                "missing are fetched from the optimiser and the bag is closed (DDS repairs a "
                "dropped sample only after the publisher's next heartbeat, a few seconds)",
                **float_range(0.0, 3600.0),
            ),
        ).value
        self._idle_timeout = self.declare_parameter(
            "idle_timeout",
            0.0,
            read_only(
                "Close a run's bag after this many seconds without its messages (0: never)",
                **float_range(0.0, 1e6),
            ),
        ).value
        self._fetch_timeout = self.declare_parameter(
            "fetch_timeout",
            10.0,
            read_only(
                "Seconds to wait for each reply of the optimiser's ~/get_reports",
                **float_range(0.1, 3600.0),
            ),
        ).value
        recover_on_start = self.declare_parameter(
            "recover_on_start",
            True,
            read_only("Turn journals left by a killed recorder into bags"),
        ).value
        if self._storage not in STORAGES:
            raise StartupError(f"storage must be {' or '.join(STORAGES)}, not {self._storage!r}")
        self._folder = check_output_dir(output_dir, create)
        kinds: list[tuple[str, TopicKind]] = []
        for topic in topics:
            kind = kind_of_topic(topic)
            if kind is None:
                raise StartupError(
                    f"cannot record {topic!r}: names must end in generation or result"
                )
            kinds.append((topic, kind))
        try:
            typestore()
        except FileNotFoundError as exc:
            raise StartupError(str(exc)) from None
        if recover_on_start:
            self._recover_leftovers()
        self._runs: dict[str, OpenRun] = {}
        self._archive_clients: dict[str, Client] = {}
        self._closed: dict[str, float] = {}  # recently closed runs and when
        self._late_counts: dict[str, int] = {}
        self._generation_topic_names = [
            self.resolve_topic_name(t) for t, kind in kinds if kind is GENERATION
        ]
        self._records_generations = bool(self._generation_topic_names)
        self._direct: dict[str, Subscription] = {}  # generation topics subscribed to directly
        self._direct_unneeded: dict[str, float] = {}  # since when no publisher needed one
        self._direct_qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE
        )
        batch_qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=BATCH_DEPTH,
            reliability=ReliabilityPolicy.RELIABLE,
        )
        for topic, kind in kinds:
            name = self.resolve_topic_name(topic)
            if kind is GENERATION:
                self.create_subscription(
                    BATCH_MSG_TYPE,
                    batch_topic(name),
                    functools.partial(self._on_batch, name),
                    batch_qos,
                )
                continue
            sub_qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=depth,
                reliability=ReliabilityPolicy.RELIABLE,
                durability=kind.qos.durability,  # transient-local results reach a late recorder
            )
            self._subscribe(name, kind, sub_qos)
        self._follow_publishers()
        self.create_timer(0.2, self._on_timer)
        self._info(
            f"recording {', '.join(t for t, _ in kinds)} into {self._folder} ({self._storage})"
        )

    # Message path ------------------------------------------------------------------------

    def _on_batch(self, topic: str, batch: Any) -> None:
        """Record each report of a GenerationBatch as a message of the generation topic."""
        data = memoryview(batch.data)
        if len(batch.sizes) != len(batch.stamps) or sum(batch.sizes) != len(data):
            self._error(f"a malformed batch on {batch_topic(topic)} was dropped")
            return
        offset = 0
        for size, stamp in zip(batch.sizes, batch.stamps, strict=True):
            report = data[offset : offset + size].tobytes()
            offset += size
            self._on_message(topic, GENERATION, report, {"source_timestamp": int(stamp)})

    def _follow_publishers(self) -> None:
        """Subscribe to a generation topic directly while a publisher of it sends no batches."""
        now = time.monotonic()
        for topic in self._generation_topic_names:
            direct = self._direct.get(topic)
            if self._unbatched_publisher(topic):
                self._direct_unneeded.pop(topic, None)
                if direct is None:
                    self._direct[topic] = self._subscribe(topic, GENERATION, self._direct_qos)
            elif direct is not None:
                since = self._direct_unneeded.setdefault(topic, now)
                if now - since >= DIRECT_GRACE:
                    while self._take_queued(topic, GENERATION, direct) == DRAIN:
                        pass  # everything queued is recorded before the subscription goes
                    self.destroy_subscription(direct)
                    del self._direct[topic], self._direct_unneeded[topic]

    def _unbatched_publisher(self, topic: str) -> bool:
        """A node publishes the topic but not its batches."""
        batching = {
            (info.node_namespace, info.node_name)
            for info in self.get_publishers_info_by_topic(batch_topic(topic))
        }
        return any(
            (info.node_namespace, info.node_name) not in batching
            for info in self.get_publishers_info_by_topic(topic)
        )

    def _take_queued(self, topic: str, kind: TopicKind, sub: Subscription) -> int:
        """Record up to DRAIN messages queued for a raw subscription; how many there were."""
        for count in range(DRAIN):
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, True)
            if taken is None:
                return count
            self._on_message(topic, kind, *taken)
        return DRAIN

    def _subscribe(self, topic: str, kind: TopicKind, qos: QoSProfile) -> Subscription:
        """Subscribe for raw CDR bytes; each callback also takes what else is queued.

        While reports flow, one callback keeps taking them every POLL_SECONDS for up to
        BATCH_SECONDS: an executor wake-up (about 0.5 ms of rclpy's work) then serves dozens of
        messages instead of one, which keeps the recorder's share of the CPU small at the
        optimiser's full rate. The callback returns as soon as a pause finds nothing new.
        """
        subscription: list[Subscription] = []

        def take_queued() -> int:
            return self._take_queued(topic, kind, subscription[0])

        def on_message(data: bytes, info: dict) -> None:
            self._on_message(topic, kind, data, info)
            take_queued()
            if kind is not GENERATION:
                return
            ends = time.monotonic() + BATCH_SECONDS
            while time.monotonic() < ends and self.context.ok():
                time.sleep(POLL_SECONDS)
                if take_queued() == 0:
                    return

        subscription.append(
            self.create_subscription(kind.msg_type, topic, on_message, qos, raw=True)  # type: ignore[arg-type]
        )
        return subscription[0]

    def _on_message(self, topic: str, kind: TopicKind, data: bytes, info: dict) -> None:
        stamp = info.get("source_timestamp") or self.get_clock().now().nanoseconds
        try:
            self._record(topic, kind, data, stamp)
        except Exception as exc:  # a malformed message must not stop the recorder
            self._error(f"cannot record a message on {topic}: {exc}")

    def _record(self, topic: str, kind: TopicKind, data: bytes, stamp: int) -> None:
        now = time.monotonic()
        if kind is GENERATION:
            _, fields = scan(data, kind.type_name)
            run_id, result = fields["run_id"], None
        else:
            result = deserialize_message(data, kind.msg_type)
            run_id = result.run_id
        run = self._runs.get(run_id)
        if run is None and run_id in self._closed:
            self._late(run_id)
            return
        if run is None:
            if result is not None and self._recorded_before(run_id):
                return  # a transient-local copy of a result whose run has its bag already
            run = self._runs[run_id] = OpenRun(run_id, None, now)
            if kind is GENERATION and self._records_generations:
                run.fill_at = now + FILL_SECONDS
        run.last_seen = now
        if kind is GENERATION:
            run.generation_topic = topic
            generation = int(fields["generation"])
            if generation in run.have:
                run.duplicates += 1
            elif self._write(run, topic, kind, stamp, data):
                run.have.add(generation)
                run.top = max(run.top, generation)
            else:
                run.unwritten += 1
        elif run.result is None:
            run.result, run.result_at = result, now
            run.pending_result = (topic, stamp, data)
            self._write_result(run)
        self._record_done(run)

    def _record_done(self, run: OpenRun) -> None:
        """Close the run's bag once it holds its result and every report the run published."""
        if run.result is not None and run.fetch_deadline is None:
            expected = run.expected
            if expected is not None and len(run.have) >= expected and not run.pending_result:
                self._close_run(run.run_id)

    def _write(self, run: OpenRun, topic: str, kind: TopicKind, stamp: int, data: bytes) -> bool:
        """Append to the run's journal; False (one error per run) when the disk refuses it."""
        if run.bag is None and not self._open_bag(run):
            return False  # no bag yet (full disk)
        bag = run.bag
        assert bag is not None  # opened above
        if bag.closed:
            return False  # one being built
        qos = run.qos.get(topic)
        if qos is None:
            qos = run.qos[topic] = self._offered_qos(topic, kind)
        try:
            bag.write(topic, kind.type_name, qos, stamp, data)
        except OSError as exc:
            self._fault(run, f"cannot write to {bag.journal_path}: {exc.strerror or exc}")
            return False
        return True

    def _write_result(self, run: OpenRun) -> None:
        if run.pending_result is not None:
            topic, stamp, data = run.pending_result
            if self._write(run, topic, RESULT, stamp, data):
                run.pending_result = None

    def _open_bag(self, run: OpenRun) -> bool:
        now = time.monotonic()
        if now < run.retry_at:
            return False
        try:
            run.bag = RunBag(self._folder, run.run_id, self._storage, self._sync)
        except OSError as exc:
            run.retry_at = now + RETRY_SECONDS
            self._fault(run, f"cannot open a bag in {self._folder}: {exc.strerror or exc}")
            return False
        resumed = " (resumed)" if run.faulted else ""
        self._info(f"run {run.run_id!r}: recording to {run.bag.path}{resumed}")
        return True

    def _offered_qos(self, topic: str, kind: TopicKind) -> list[Qos]:
        """The QoS profiles the topic's publishers offer (as rosbag2 records them)."""
        offered = [bag_qos(info.qos_profile) for info in self.get_publishers_info_by_topic(topic)]
        return offered or [bag_qos(kind.qos, resolved=True)]

    def _recorded_before(self, run_id: str) -> bool:
        """A bag of this run, closed after its result, is in the output folder already."""
        return any(
            rid == run_id and MISSING_KEY in custom_data(bag)
            for bag, rid in list_runs(self._folder)
        )

    def _late(self, run_id: str) -> None:
        """A message of a run whose bag is closed already (DDS repaired it late): dropped."""
        count = self._late_counts[run_id] = self._late_counts.get(run_id, 0) + 1
        if count == 1:
            self._warn(f"run {run_id!r}: messages after its bag was closed are dropped")

    def _fault(self, run: OpenRun, text: str) -> None:
        if not run.faulted:
            run.faulted = True
            self._error(f"run {run.run_id!r}: {text}; retrying")

    # Completing runs ---------------------------------------------------------------------

    def _on_timer(self) -> None:
        try:
            self._follow_publishers()
        except Exception as exc:  # the graph can change under the look; look again next tick
            self._warn(f"cannot follow the generation topics' publishers: {exc}")
        now = time.monotonic()
        for run_id, run in list(self._runs.items()):
            try:
                self._check_run(run_id, run, now)
            except Exception as exc:  # the timer must keep running whatever a bag does
                self._error(f"run {run_id!r}: {type(exc).__name__}: {exc}; dropped")
                self._runs.pop(run_id, None)

    def _check_run(self, run_id: str, run: OpenRun, now: float) -> None:
        if run.close_at is not None:
            if now >= run.close_at:
                self._close_run(run_id, run.close_why)
            return
        if run.fetch_deadline is not None:
            if now > run.fetch_deadline:
                run.fetch_deadline = None
                self._close_run(run_id, "the optimiser did not answer ~/get_reports")
            return
        if run.pending_result is not None:
            self._write_result(run)
        if run.fill_at is not None and now >= run.fill_at and run.result is None:
            # DDS delivers a topic in order: a report below the highest one received that is
            # not here was lost (or came before the recorder joined); fetch it now, so that the
            # journal stays an unbroken prefix of the run even if the recorder is killed
            run.fill_at = now + FILL_SECONDS
            if run.top > 0 and len(run.have) <= run.top:
                self._fetch(run, run.top, "")
            return
        if run.result is not None:
            if now - max(run.last_seen, run.result_at) >= self._close_timeout:
                self._complete(run)
        elif self._idle_timeout > 0 and now - run.last_seen > self._idle_timeout:
            self._complete(run, f"no message for {self._idle_timeout:g} s")

    def _complete(self, run: OpenRun, why: str = "") -> None:
        """Fetch the reports the run's bag lacks from the optimiser, then close the bag."""
        expected = run.expected
        if expected is not None and len(run.have) >= expected:
            self._close_run(run.run_id, why)
            return
        if not self._fetch(run, 0, why):
            service = self._service_of(run)
            where = f"{service} is not available" if service else "no generation topic"
            self._close_run(run.run_id, "; ".join(filter(None, [why, where])))

    def _fetch(self, run: OpenRun, below: int, why: str) -> bool:
        """Ask the optimiser for the run's reports the bag lacks; False when it is not there."""
        service = self._service_of(run)
        client = self._archive_clients.get(service) if service else None
        if service and client is None:
            client = self._archive_clients[service] = self.create_client(GetReports, service)
        if client is None or not client.service_is_ready():
            return False
        request = GetReports.Request(run_id=run.run_id, have=sorted(run.have), below=below)
        run.fetch_deadline = time.monotonic() + self._fetch_timeout
        run.fetch_below = below
        future = client.call_async(request)
        future.add_done_callback(lambda done: self._on_reports(run.run_id, done, why))
        return True

    def _service_of(self, run: OpenRun) -> str | None:
        topic = run.generation_topic
        if topic is None and self._records_generations:
            topic = next(iter(self._generation_topics()), None)
        return f"{topic.rsplit('/', 1)[0]}/{ARCHIVE_SERVICE}" if topic else None

    def _generation_topics(self) -> list[str]:
        return self._generation_topic_names

    def _on_reports(self, run_id: str, future: Any, why: str) -> None:
        run = self._runs.get(run_id)
        if run is None or run.fetch_deadline is None:
            return  # closed meanwhile (timed out)
        run.fetch_deadline = None
        early = run.fetch_below > 0
        try:
            reply = future.result()
        except Exception as exc:
            reply, failure = None, f"~/get_reports failed: {exc}"
        else:
            failure = "" if reply.success else reply.message
        if failure:
            if not early:
                self._close_run(run_id, failure)
            return
        run.archive_published = int(reply.published)
        topic = run.generation_topic or self._generation_topics()[0]
        added = 0
        for report in reply.reports:
            if report.generation in run.have or report.run_id != run_id:
                continue
            stamp = report.header.stamp.sec * 1_000_000_000 + report.header.stamp.nanosec
            if self._write(run, topic, GENERATION, stamp, serialize_message(report)):
                run.have.add(int(report.generation))
                run.recovered += 1
                added += 1
        if reply.remaining and added:
            if not self._fetch(run, run.fetch_below, why) and not early:
                self._close_run(run_id, why)
        elif early:
            self._record_done(run)
        elif not reply.finished and run.result is None:
            run.last_seen = time.monotonic()  # the run goes on: look again later
        else:
            self._close_run(run_id, why or reply.message)

    def _close_run(self, run_id: str, why: str = "") -> None:
        """Write the run's counts and build its bag; on a write error (a full disk) the run
        stays, its journal kept, and the bag is built on a later timer tick."""
        run = self._runs.pop(run_id)
        run.close_at, run.close_why = None, why
        now = time.monotonic()
        self._closed[run_id] = now
        for old, when in list(self._closed.items()):
            if now - when > CLOSED_MEMORY:
                del self._closed[old]
                self._late_counts.pop(old, None)
        expected = run.expected
        facts: dict[str, object] = {"reports_recorded": len(run.have)}
        if expected is not None:
            facts["reports_published"] = expected
            facts["missing_reports"] = max(0, expected - len(run.have))
        if run.recovered:
            facts["reports_recovered"] = run.recovered
        if run.result is None:
            facts["result_missing"] = "true"
        missing = facts.get("missing_reports")
        note = f" ({why})" if why else ""
        if run.bag is None and run.pending_result is not None:
            run.retry_at = 0.0
            self._write_result(run)  # space may have come back since the last attempt
        if run.bag is None:
            lost = run.unwritten + (run.pending_result is not None)
            self._loss(run, f"nothing recorded, {lost} messages lost{note}")
            return
        try:
            if not run.bag.closed:
                self._write_result(run)
                if run.pending_result is not None:
                    raise OSError("the result could not be written")
                run.bag.note(**facts)
            path = run.bag.close()
        except (OSError, ValueError) as exc:
            self._closed.pop(run_id, None)
            self._runs[run_id] = run
            run.close_at = time.monotonic() + RETRY_SECONDS
            self._fault(
                run,
                f"cannot write the bag ({exc}); the journal {run.bag.journal_path} stays "
                "(balancing-recorder --recover makes it a bag)",
            )
            return
        recovered = f", {run.recovered} recovered from the optimiser" if run.recovered else ""
        if missing:
            self._loss(run, f"{path}: {missing} of {expected} reports missing{note}")
        elif expected is None and run.result is None:
            self._loss(run, f"{path}: closed without its result{note}")
        self._info(
            f"run {run_id!r}: closed {path} with {run.bag.messages} messages{recovered}{note}"
        )

    def _loss(self, run: OpenRun, text: str) -> None:
        """Report a loss: an error, or a warning when the run's error was logged already."""
        (self._warn if run.faulted else self._error)(f"run {run.run_id!r}: {text}")
        run.faulted = True

    # Logging -----------------------------------------------------------------------------

    def _info(self, text: str) -> None:
        if self.context.ok():
            self.get_logger().info(text)
        else:
            _stderr("INFO", text)

    def _warn(self, text: str) -> None:
        if self.context.ok():
            self.get_logger().warning(text)
        else:
            _stderr("WARN", text)

    def _error(self, text: str) -> None:
        if self.context.ok():
            self.get_logger().error(text)
        else:
            _stderr("ERROR", text)

    def _recover_leftovers(self) -> None:
        for outcome in recover(self._folder):
            if outcome.error:
                self.get_logger().warning(f"left {outcome.journal}: {outcome.error}")
            elif outcome.finalised and outcome.finalised.path:
                self.get_logger().info(
                    f"recovered {outcome.finalised.path} ({outcome.finalised.messages} messages)"
                )

    def close(self) -> None:
        """Close every open bag (called at shutdown; no reports are fetched then)."""
        for run_id in list(self._runs):
            self._close_run(run_id, "recorder stopped")


def _stderr(level: str, text: str) -> None:
    """Log after shutdown, when rosout is gone."""
    print(f"[{level}] [{NODE_NAME}]: {text}", file=sys.stderr)


def main(args: list[str] | None = None) -> int:
    """Entry point; ``args`` are the command-line arguments after the program name."""
    argv = [sys.argv[0], *(sys.argv[1:] if args is None else args)]
    parser = argparse.ArgumentParser(
        prog="balancing-recorder",
        description="Record optimisation runs to rosbag2 bags (ROS parameters after --ros-args).",
    )
    parser.add_argument(
        "--recover",
        nargs="+",
        type=Path,
        metavar="PATH",
        help="turn the journals of a killed recorder (a journal, bag name or folder) into bags",
    )
    options = parser.parse_args(remove_ros_args(argv)[1:])
    if options.recover:
        return recover_command(options.recover)
    return run_node(RecorderNode, argv)


if __name__ == "__main__":
    sys.exit(main())
