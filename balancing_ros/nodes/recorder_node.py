"""Recorder node: one rosbag2 bag per optimisation run, complete, and safe against being killed.

Records the optimiser's ``generation`` and ``result`` topics and the displays of a run's best
design (``best_design_markers``, ``worst_configuration``, ``worst_configuration_unbalanced``)
(parameter ``topics``) into ``output_dir``; what goes into which bag, what is fetched from the
optimiser's ``~/get_reports`` and when a bag is closed is decided by balancing_ros.bag.recording
(no ROS), which this node feeds: it subscribes, runs the timer, calls the archive, and logs.

The reports come from ``<generation topic>_batch`` (GenerationBatch: many serialized reports per
DDS sample, see balancing_ros.nodes.report_batches), which costs the optimiser far less than one
sample per report; the generation topic itself is subscribed to, with a deep queue
(``queue_depth``), while one of its publishers (``balancing-replay``, another program) does not
publish batches (``_follow_publishers`` says when it goes). Either way they are stored as
messages of the generation topic, each with its publication time (the DDS source timestamp; a
batched or fetched report with its header stamp), so the bag keeps the optimiser's order.

Crash safety: every message is appended to ``<name>.journal`` (balancing_ros.bag.journal) as soon
as it is taken from DDS, and the standard bag ``<name>/`` is built from the journal when the bag
is closed; with ``journal_sync`` N > 0 the journal is also synced every N messages.
``balancing-recorder --recover PATH`` (or the next start-up in the same folder) turns a killed
recorder's journals into bags.
"""

from __future__ import annotations

import argparse
import functools
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

from balancing_interfaces.srv import GetReports
from rclpy.client import Client
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rclpy.subscription import Subscription
from rclpy.utilities import remove_ros_args
from rosbags.interfaces import Qos

from balancing_ros.bag import recover, typestore
from balancing_ros.bag.recorder_settings import (
    RECORDER_SETTINGS,
    RecorderSettings,
    SettingsError,
    check_output_dir,
)
from balancing_ros.bag.recording import (
    BagFolder,
    FetchedReport,
    FetchRequest,
    Recording,
    Reply,
)
from balancing_ros.bag.recover import recover_command
from balancing_ros.bag.writer import bag_qos
from balancing_ros.models import ModelInputError
from balancing_ros.nodes.parameters import declare_settings, values_of
from balancing_ros.nodes.qos import (
    BATCH_MSG_TYPE,
    GENERATION,
    KINDS,
    batch_topic,
    kind_of_topic,
    kind_of_type,
)
from balancing_ros.nodes.runner import StartupError, run_node

NODE_NAME = "balancing_recorder"
BATCH_DEPTH = 1000  # batches queued while the recorder is busy (about 64 MB at most)
DIRECT_GRACE = 2.0  # seconds a direct subscription outlives the last publisher that needed it
TIMER_SECONDS = 0.2


def reliable(depth: int, durability: DurabilityPolicy = DurabilityPolicy.VOLATILE) -> QoSProfile:
    """A subscription profile: reliable, keep-last ``depth``."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=durability,
    )


class RecorderNode(Node):
    """Wires the recorded topics, a timer and the optimisers' archives to a Recording."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        declare_settings(self, RECORDER_SETTINGS, read_only=True)
        try:
            settings = RecorderSettings.from_values(values_of(self, RECORDER_SETTINGS))
            folder = check_output_dir(settings.output_dir, settings.create_output_dir)
        except (SettingsError, ModelInputError) as exc:
            raise StartupError(str(exc)) from None
        topics = []
        for topic in settings.topics:
            kind = kind_of_topic(topic)
            if kind is None:
                endings = ", ".join(k.basename for k in KINDS)
                raise StartupError(f"cannot record {topic!r}: names must end in one of {endings}")
            topics.append((self.resolve_topic_name(topic), kind))
        try:
            typestore()
        except FileNotFoundError as exc:
            raise StartupError(str(exc)) from None
        if settings.recover_on_start:
            self._recover_leftovers(folder)
        self._generation_topics = [name for name, kind in topics if kind is GENERATION]
        self._recording = Recording(
            settings.recording(self._generation_topics),
            BagFolder(folder, settings.storage, settings.journal_sync),
            self,
        )
        self._archive_clients: dict[str, Client] = {}
        self._direct: dict[str, Subscription] = {}  # generation topics subscribed to directly
        self._direct_unneeded: dict[str, float] = {}  # since when no publisher needed one
        self._direct_last: dict[str, float] = {}  # when a direct subscription last took one
        self._queue = reliable(settings.queue_depth)
        for name, kind in topics:
            if kind is GENERATION:
                on_batch = functools.partial(self._on_batch, name)
                self.create_subscription(
                    BATCH_MSG_TYPE, batch_topic(name), on_batch, reliable(BATCH_DEPTH)
                )
            else:  # transient-local: the last result (or display) reaches a late recorder
                qos = reliable(settings.queue_depth, kind.qos.durability)
                self._subscribe(name, kind.type_name, qos)
        self._follow_publishers()
        self.create_timer(TIMER_SECONDS, self._on_timer)
        self.log(
            "info",
            f"recording {', '.join(settings.topics)} into {folder} ({settings.storage})",
        )

    # Messages ----------------------------------------------------------------------------

    def _on_batch(self, topic: str, batch: Any) -> None:
        """Record each report of a GenerationBatch as a message of the generation topic."""
        data = memoryview(batch.data)
        if len(batch.sizes) != len(batch.stamps) or sum(batch.sizes) != len(data):
            self.log("error", f"a malformed batch on {batch_topic(topic)} was dropped")
            return
        offset = 0
        for size, stamp in zip(batch.sizes, batch.stamps, strict=True):
            report = data[offset : offset + size].tobytes()
            offset += size
            self._recording.message(topic, GENERATION.type_name, report, int(stamp) or self._ns())

    def _subscribe(self, topic: str, msgtype: str, qos: QoSProfile) -> Subscription:
        """Subscribe for raw CDR bytes, stamped with their DDS source timestamp."""

        def on_message(data: bytes, info: Any) -> None:
            self._direct_last[topic] = time.monotonic()
            stamp = info.get("source_timestamp") or self._ns()
            self._recording.message(topic, msgtype, data, stamp)

        kind = kind_of_type(msgtype)
        assert kind is not None  # the topics are checked at start-up
        # rclpy passes the message info to a callback of two arguments; its hint names one
        callback = cast(Callable[[Any], None], on_message)
        return self.create_subscription(kind.msg_type, topic, callback, qos, raw=True)

    def _follow_publishers(self) -> None:
        """Subscribe to a generation topic directly while a publisher of it sends no batches.

        Once none has for DIRECT_GRACE seconds the subscription goes; with no batching publisher
        either (a replay ended), only once nothing has come on it for DIRECT_GRACE (what is
        queued is recorded first).
        """
        now = time.monotonic()
        for topic in self._generation_topics:
            direct = self._direct.get(topic)
            batching = {
                (info.node_namespace, info.node_name)
                for info in self.get_publishers_info_by_topic(batch_topic(topic))
            }
            if any(
                (info.node_namespace, info.node_name) not in batching
                for info in self.get_publishers_info_by_topic(topic)
            ):
                self._direct_unneeded.pop(topic, None)
                if direct is None:
                    self._direct[topic] = self._subscribe(topic, GENERATION.type_name, self._queue)
            elif direct is not None:
                since = self._direct_unneeded.setdefault(topic, now)
                quiet = now - self._direct_last.get(topic, since) >= DIRECT_GRACE
                if now - since >= DIRECT_GRACE and (batching or quiet):
                    self.destroy_subscription(direct)
                    del self._direct[topic], self._direct_unneeded[topic]

    def _ns(self) -> int:
        return int(self.get_clock().now().nanoseconds)

    def _on_timer(self) -> None:
        try:
            self._follow_publishers()
        except Exception as exc:  # the graph can change under the look; look again next tick
            self.log("warn", f"cannot follow the generation topics' publishers: {exc}")
        self._recording.tick()

    # Ports of the Recording --------------------------------------------------------------

    def offered_qos(self, topic: str, msgtype: str) -> list[Qos]:
        """The QoS profiles the topic's publishers offer (as rosbag2 records them)."""
        offered = [bag_qos(info.qos_profile) for info in self.get_publishers_info_by_topic(topic)]
        kind = kind_of_type(msgtype) or GENERATION
        return offered or [bag_qos(kind.qos, resolved=True)]

    def fetch(self, request: FetchRequest) -> bool:
        """Call the archive's ``~/get_reports``; False when the service is not available."""
        client = self._archive_clients.get(request.service)
        if client is None:
            client = self.create_client(GetReports, request.service)
            self._archive_clients[request.service] = client
        if not client.service_is_ready():
            return False
        call = GetReports.Request(run_id=request.run_id, have=request.have, below=request.below)
        future = client.call_async(call)
        future.add_done_callback(functools.partial(self._on_reports, request.token))
        return True

    def _on_reports(self, token: int, future: Any) -> None:
        try:
            reply = future.result()
        except Exception as exc:
            self._recording.fetch_failed(token, f"~/get_reports failed: {exc}")
            return
        reports = [
            FetchedReport(
                r.run_id,
                int(r.generation),
                r.header.stamp.sec * 1_000_000_000 + r.header.stamp.nanosec,
                serialize_message(r),
            )
            for r in reply.reports
        ]
        facts = (int(reply.published), int(reply.remaining), bool(reply.finished))
        self._recording.fetched(token, Reply(bool(reply.success), reply.message, reports, *facts))

    def log(self, level: str, text: str) -> None:
        """Log to rosout; to stderr after shutdown, when rosout is gone."""
        if not self.context.ok():
            print(f"[{level.upper()}] [{NODE_NAME}]: {text}", file=sys.stderr)
            return
        # rclpy's logger takes one severity per line of code that calls it
        if level == "error":
            self.get_logger().error(text)
        elif level == "warn":
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _recover_leftovers(self, folder: Path) -> None:
        for outcome in recover(folder):
            if outcome.error:
                self.log("warn", f"left {outcome.journal}: {outcome.error}")
            elif outcome.finalised and outcome.finalised.path:
                done = outcome.finalised
                self.log("info", f"recovered {done.path} ({done.messages} messages)")

    def close(self) -> None:
        """Close every open bag (called at shutdown; no reports are fetched then)."""
        self._recording.close("recorder stopped")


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
