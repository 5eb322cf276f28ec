"""Replay: republish a recorded run on its topics, as other nodes would have seen it live.

``balancing-replay BAG [--rate R] [--max-rate M] [--topics T ...] [--subscribers N]
[--nodes NAME ...] [--wait S] [--linger S]`` publishes the bag's messages unchanged (the recorded
CDR bytes) on their recorded topics with the optimiser's QoS (balancing_ros.nodes.qos), but with
a history that holds the whole bag, so no message leaves the publisher before every reliable
subscriber acknowledged it; spaced by their recorded times divided by ``R`` (``--rate 0``: no
pauses), and never faster than ``M`` messages a second (default 500: DDS does not throttle a
burst, and one would overflow a keep-last subscriber's queue).

It first waits until every topic has ``N`` matched subscribers (default 1) and the subscriptions
of every node named by ``--nodes`` (e.g. ``balancing_recorder``) are matched; when that does not
happen within ``--wait`` seconds (default 30) it exits 1 without publishing. At the end it waits
for every subscriber to acknowledge every message (DDS acknowledges on its heartbeat, so this can
take a few seconds), and exits 0. SIGINT, SIGTERM and SIGHUP stop it within a fraction of a
second, whatever it is doing (waiting, publishing, flushing): exit 130, 143 or 129. A path
that is not a readable bag of the project's topics, or a bag with a topic that is not a valid
ROS name, exits 2 with a one-line reason, before anything is published. ``--domain N`` and
``--network`` choose the graph it publishes on (balancing_ros.cli.args).
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import rclpy
from rclpy.duration import Duration
from rclpy.exceptions import InvalidTopicNameException
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from rclpy.validate_full_topic_name import validate_full_topic_name

from balancing_ros.bag import BagError, BagMessage, read_bag
from balancing_ros.cli.args import add_graph_arguments, join_graph
from balancing_ros.cli.stop_signals import StopSignals
from balancing_ros.nodes.qos import kind_of_type

NODE_NAME = "balancing_replay"
FLUSH_SECONDS = 30.0  # for the acknowledgements at the end (DDS repairs on its heartbeat)
POLL_SECONDS = 0.05  # s: how often the waits look at a stop request


class ReplayNode(Node):
    """Holds one publisher per recorded topic."""

    def __init__(self, messages: list[BagMessage], stop: threading.Event | None = None) -> None:
        super().__init__(NODE_NAME)
        self._stop = stop if stop is not None else threading.Event()
        self._by_topic: dict[str, Publisher] = {}
        counts = Counter(message.topic for message in messages)
        for message in messages:
            if message.topic not in self._by_topic:
                kind = kind_of_type(message.msgtype)
                assert kind is not None, message.msgtype  # read_bag keeps the project's types only
                qos = QoSProfile(
                    history=kind.qos.history,
                    depth=max(kind.qos.depth, counts[message.topic]),
                    reliability=kind.qos.reliability,
                    durability=kind.qos.durability,
                    liveliness=kind.qos.liveliness,
                    liveliness_lease_duration=kind.qos.liveliness_lease_duration,
                )
                self._by_topic[message.topic] = self.create_publisher(
                    kind.msg_type, message.topic, qos
                )

    def unmatched(self, count: int, nodes: list[str]) -> list[str]:
        """What is still missing: topics with fewer than ``count`` matched subscribers, and
        named nodes without a subscription on a topic (empty when all are there)."""
        missing = []
        for topic, publisher in self._by_topic.items():
            matched = publisher.get_subscription_count()
            present = {info.node_name for info in self.get_subscriptions_info_by_topic(topic)} | {
                f"{info.node_namespace.rstrip('/')}/{info.node_name}"
                for info in self.get_subscriptions_info_by_topic(topic)
            }
            absent = [name for name in nodes if name not in present]
            if matched < max(count, len(nodes)) or absent:
                who = f", not yet {', '.join(absent)}" if absent else ""
                missing.append(f"{topic} ({matched} matched{who})")
        return missing

    def wait_for_subscribers(self, count: int, nodes: list[str], timeout: float) -> list[str]:
        """Wait until ``unmatched`` is empty; returns what it still names at the timeout."""
        deadline = time.monotonic() + timeout
        while True:
            missing = self.unmatched(count, nodes)
            if not missing or time.monotonic() >= deadline or not self.going():
                return missing
            time.sleep(0.02)

    def play(self, messages: list[BagMessage], rate: float, max_rate: float) -> int:
        """Publish with the recorded spacing over ``rate`` (0: none), at most ``max_rate`` a second.

        Returns how many were published (fewer when ROS shut down meanwhile).
        """
        start, first = time.monotonic(), messages[0].timestamp
        gap = 1.0 / max_rate if max_rate > 0 else 0.0
        allowed = start
        for count, message in enumerate(messages):
            due = start + (message.timestamp - first) / 1e9 / rate if rate > 0 else start
            if not self.sleep_until(max(due, allowed)) or not self.going():
                return count
            self._by_topic[message.topic].publish(message.data)
            allowed = time.monotonic() + gap
        return len(messages)

    def going(self) -> bool:
        """False once a stop was asked for (a signal) or ROS shut down."""
        return self.context.ok() and not self._stop.is_set()

    def flush(self, timeout: float) -> bool:
        """Wait until every subscriber acknowledged every message (reliable QoS); False when
        that did not happen within ``timeout`` s or a stop came first."""
        deadline = time.monotonic() + timeout
        slice_ = Duration(seconds=POLL_SECONDS)
        pending = list(self._by_topic.values())
        while pending and self.going() and time.monotonic() < deadline:
            pending = [p for p in pending if not p.wait_for_all_acked(slice_)]
        return not pending

    def sleep_until(self, due: float) -> bool:
        """Sleep until a monotonic time; False when ROS shut down (SIGINT/SIGTERM) meanwhile."""
        while (left := due - time.monotonic()) > 0:
            if not self.going():
                return False
            time.sleep(min(left, POLL_SECONDS))
        return True


def replayable(bag: Path, topics: list[str] | None = None) -> list[BagMessage]:
    """The bag's messages to replay; BagError when there are none or a topic name is invalid."""
    messages = read_bag(bag, topics)
    if not messages:
        raise BagError(f"{bag}: no messages to replay")
    types: dict[str, set[str]] = {}
    for message in messages:
        types.setdefault(message.topic, set()).add(message.msgtype)
    for topic, kinds in sorted(types.items()):
        if len(kinds) > 1:
            listed = ", ".join(sorted(kinds))
            raise BagError(f"{bag}: topic {topic!r} holds several message types: {listed}")
        try:
            validate_full_topic_name(topic)
        except InvalidTopicNameException as exc:
            reason = " ".join(str(exc).split())
            raise BagError(
                f"{bag}: topic {topic!r} is not a valid ROS topic name ({reason})"
            ) from None
    return messages


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="balancing-replay", description="Republish a recorded optimisation run."
    )
    parser.add_argument("bag", type=Path, help="bag folder (or .mcap / .db3 file)")
    parser.add_argument(
        "--rate", type=float, default=1.0, help="speed factor on recorded timing; 0: no pauses"
    )
    parser.add_argument("--topics", nargs="+", metavar="TOPIC", help="replay only these topics")
    parser.add_argument(
        "--max-rate",
        type=float,
        default=500.0,
        help="messages per second at most (so keep-last subscribers keep up); 0: no limit",
    )
    parser.add_argument(
        "--subscribers",
        type=int,
        default=1,
        metavar="N",
        help="matched subscribers every topic needs before replay starts (default 1)",
    )
    parser.add_argument(
        "--nodes",
        nargs="+",
        default=[],
        metavar="NAME",
        help="nodes whose subscriptions must be matched first (e.g. balancing_recorder)",
    )
    parser.add_argument(
        "--wait",
        type=float,
        default=30.0,
        help="seconds to wait for those subscribers; then exit 1 without replaying",
    )
    parser.add_argument(
        "--linger", type=float, default=0.0, help="seconds to stay up after the last message"
    )
    add_graph_arguments(parser)
    return parser


def main(args: list[str] | None = None) -> int:
    """Entry point; ``args`` are the command-line arguments after the program name."""
    with StopSignals() as stop:
        code = _replay(args, stop)
    return stop.exit_code if stop.requested.is_set() else code


def _replay(args: list[str] | None, stop: StopSignals) -> int:
    argv = [sys.argv[0], *(sys.argv[1:] if args is None else args)]
    parser = _parser()
    options = parser.parse_args(remove_ros_args(argv)[1:])
    if min(options.rate, options.max_rate, options.wait, options.linger, options.subscribers) < 0:
        parser.error("--rate, --max-rate, --subscribers, --wait and --linger must not be negative")
    try:
        join_graph(options)
    except ValueError as exc:
        parser.error(str(exc))
    try:
        messages = replayable(options.bag, options.topics)
    except BagError as exc:
        print("error: " + " ".join(str(exc).split()), file=sys.stderr)
        return 2
    if stop.requested.is_set():
        return 0
    # the handlers are StopSignals': rclpy's would only shut the context down, from a thread
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = ReplayNode(messages, stop.requested)
    try:
        missing = node.wait_for_subscribers(options.subscribers, options.nodes, options.wait)
        if missing:
            print(
                f"error: after {options.wait:g} s the subscribers are not matched: "
                f"{'; '.join(missing)}; nothing replayed",
                file=sys.stderr,
            )
            return 1 if node.going() else 0
        began = time.monotonic()
        sent = node.play(messages, options.rate, options.max_rate)
        print(
            f"replayed {sent} of {len(messages)} messages from {options.bag} "
            f"in {time.monotonic() - began:.2f} s",
            flush=True,
        )
        if node.going() and not node.flush(FLUSH_SECONDS):
            print("warning: not every subscriber acknowledged every message", file=sys.stderr)
        node.sleep_until(time.monotonic() + options.linger)
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
