"""Recorder node: one rosbag2 bag per optimisation run, safe against being killed.

Subscribes to the optimiser's ``generation`` and ``result`` topics (parameter ``topics``) and
opens a bag at the first message of each new run id, named after the run id made safe for a file
name (``-1``, ``-2``... when taken; never overwriting) inside ``output_dir``. The bag is closed
when the run's RunResult has arrived together with its last GenerationReport (or ``close_timeout``
seconds after the result), at SIGINT/SIGTERM, or after ``idle_timeout`` seconds without messages.

Each message is stored with its publication time (the DDS source timestamp), so the bag keeps the
optimiser's order across topics even when the recorder takes queued messages in another order, and
replay reproduces the optimiser's timing.

Crash safety: every message is appended to ``<name>.journal`` (see balancing_ros.bag.journal)
before its callback returns, and the standard bag ``<name>/`` is built from the journal when the
bag is closed. After SIGKILL, every message whose callback had returned is kept: the loss is at
most the message being written and those still queued in DDS for the recorder. With
``journal_sync`` N > 0 the journal is also synced to disk every N messages, so a power cut loses
at most N. ``balancing-recorder --recover PATH`` (or the next start-up in the same folder) turns
a killed recorder's journals into bags.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.utilities import remove_ros_args
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from balancing_ros.bag import RunBag, recover, typestore
from balancing_ros.bag.recover import recover_command
from balancing_ros.bag.writer import STORAGES
from balancing_ros.nodes.qos import (
    GENERATION,
    GENERATION_TOPIC,
    RESULT_TOPIC,
    TopicKind,
    kind_of_topic,
)
from balancing_ros.nodes.runner import StartupError, run_node

NODE_NAME = "balancing_recorder"


def bag_qos(profile: QoSProfile) -> Qos:
    """The rosbags form of an rclpy QoS profile (stored as the topic's offered QoS)."""

    def duration(value: object) -> QosTime:
        sec, nsec = divmod(int(value.nanoseconds), 1_000_000_000)
        return QosTime(sec, nsec)

    return Qos(
        history=QosHistory[profile.history.name],
        depth=profile.depth,
        reliability=QosReliability[profile.reliability.name],
        durability=QosDurability[profile.durability.name],
        deadline=duration(profile.deadline),
        lifespan=duration(profile.lifespan),
        liveliness=QosLiveliness[profile.liveliness.name],
        liveliness_lease_duration=duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )


@dataclass
class OpenRun:
    bag: RunBag
    last_seen: float
    last_generation: int = 0
    result_generations: int | None = None
    close_at: float | None = None


def _read_only(description: str, **ranges: object) -> ParameterDescriptor:
    return ParameterDescriptor(description=description, read_only=True, **ranges)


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
            _read_only("Folder for the bags (relative: to the working folder)"),
        ).value
        create = self.declare_parameter(
            "create_output_dir", False, _read_only("Create output_dir when it does not exist")
        ).value
        topics = self.declare_parameter(
            "topics",
            [GENERATION_TOPIC, RESULT_TOPIC],
            _read_only("Topics to record; each name ends in 'generation' or 'result'"),
        ).value
        self._storage = self.declare_parameter(
            "storage", "mcap", _read_only(f"Bag storage: {' or '.join(STORAGES)}")
        ).value
        self._sync = self.declare_parameter(
            "journal_sync",
            1,
            _read_only(
                "Sync the journal to disk every N messages (0: never; a killed recorder still "
                "loses nothing it wrote)",
                integer_range=[IntegerRange(from_value=0, to_value=1_000_000, step=1)],
            ),
        ).value
        depth = self.declare_parameter(
            "queue_depth",
            1000,
            _read_only(
                "Messages each subscription queues while the recorder is busy",
                integer_range=[IntegerRange(from_value=1, to_value=1_000_000, step=1)],
            ),
        ).value
        self._close_timeout = self.declare_parameter(
            "close_timeout",
            2.0,
            _read_only(
                "Seconds to wait after a run's result for its last generation report",
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=3600.0)],
            ),
        ).value
        self._idle_timeout = self.declare_parameter(
            "idle_timeout",
            0.0,
            _read_only(
                "Close a run's bag after this many seconds without its messages (0: never)",
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1e6)],
            ),
        ).value
        recover_on_start = self.declare_parameter(
            "recover_on_start",
            True,
            _read_only("Turn journals left by a killed recorder into bags"),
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
        self._records_generations = any(kind is GENERATION for _, kind in kinds)
        sub_qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=depth,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )
        for topic, kind in kinds:
            callback = self._callback(self.resolve_topic_name(topic), kind)
            self.create_subscription(kind.msg_type, topic, callback, sub_qos, raw=True)
        self.create_timer(0.2, self._on_timer)
        self.get_logger().info(
            f"recording {', '.join(t for t, _ in kinds)} into {self._folder} ({self._storage})"
        )

    def _callback(self, topic: str, kind: TopicKind) -> Callable[[bytes, dict], None]:
        qos = [bag_qos(kind.qos)]

        def on_message(data: bytes, info: dict) -> None:
            stamp = info.get("source_timestamp") or self.get_clock().now().nanoseconds
            try:
                self._record(topic, kind, qos, data, stamp)
            except Exception as exc:  # a bad message or a full disk must not stop the recorder
                self.get_logger().error(f"cannot record a message on {topic}: {exc}")

        return on_message

    def _record(self, topic: str, kind: TopicKind, qos: list[Qos], data: bytes, stamp: int) -> None:
        msg = deserialize_message(data, kind.msg_type)
        now = time.monotonic()
        run = self._runs.get(msg.run_id)
        if run is None:
            bag = RunBag(self._folder, msg.run_id, self._storage, self._sync)
            run = self._runs[msg.run_id] = OpenRun(bag, now)
            self.get_logger().info(f"run {msg.run_id!r}: recording to {bag.path}")
        run.bag.write(topic, kind.type_name, qos, stamp, data)
        run.last_seen = now
        if kind is GENERATION:
            run.last_generation = max(run.last_generation, msg.generation)
        else:
            run.result_generations = msg.generations
            run.close_at = now + self._close_timeout
        if run.result_generations is not None and (
            not self._records_generations or run.last_generation >= run.result_generations
        ):
            self._close_run(msg.run_id)

    def _on_timer(self) -> None:
        now = time.monotonic()
        for run_id, run in list(self._runs.items()):
            if run.close_at is not None and now >= run.close_at:
                self._close_run(run_id, "its last generation report did not arrive")
            elif self._idle_timeout > 0 and now - run.last_seen > self._idle_timeout:
                self._close_run(run_id, f"no message for {self._idle_timeout:g} s")

    def _close_run(self, run_id: str, why: str = "") -> None:
        run = self._runs.pop(run_id)
        note = f" ({why})" if why else ""
        try:
            path = run.bag.close()
        except Exception as exc:
            self._log(
                f"run {run_id!r}: cannot write the bag ({exc}); the journal "
                f"{run.bag.journal_path} stays, see balancing-recorder --recover",
                error=True,
            )
            return
        self._log(f"run {run_id!r}: closed {path} with {run.bag.messages} messages{note}")

    def _log(self, text: str, error: bool = False) -> None:
        """Log through ROS while it runs, to stderr after shutdown (rosout is gone then)."""
        if self.context.ok():
            (self.get_logger().error if error else self.get_logger().info)(text)
        else:
            print(f"[{'ERROR' if error else 'INFO'}] [{NODE_NAME}]: {text}", file=sys.stderr)

    def _recover_leftovers(self) -> None:
        for outcome in recover(self._folder):
            if outcome.error:
                self.get_logger().warning(f"left {outcome.journal}: {outcome.error}")
            elif outcome.finalised and outcome.finalised.path:
                self.get_logger().info(
                    f"recovered {outcome.finalised.path} ({outcome.finalised.messages} messages)"
                )

    def close(self) -> None:
        """Close every open bag (called at shutdown)."""
        for run_id in list(self._runs):
            self._close_run(run_id, "recorder stopped")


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
