"""QoS profiles, topic names and message types of the nodes: every node and client takes them here.

``~/generation`` carries one GenerationReport per generation (reliable, keep-last 50, volatile);
``~/generation_batch`` the same reports serialized, many per GenerationBatch, for recorders
(reliable, keep-last 100, volatile); ``~/result`` carries one RunResult per run (reliable,
transient-local, depth 1, so a late subscriber still gets the last result), and so do the
displays of a run's best design (``~/best_design_markers``, ``~/worst_configuration``,
``~/worst_configuration_unbalanced``; ``nodes.design_topics``). The publishers
assert their liveliness automatically within LIVELINESS_LEASE, so a subscriber that asks for it
(``watching``) learns within seconds that the optimiser died, even when it was killed without a
word to DDS.
"""

from __future__ import annotations

from dataclasses import dataclass

from balancing_interfaces.msg import GenerationBatch, GenerationReport, RunResult
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from balancing_ros.bag.types import GENERATION_TYPE, JOINT_STATE_TYPE, MARKERS_TYPE, RESULT_TYPE

GENERATION_TOPIC = "/balancing_optimizer/generation"
RESULT_TOPIC = "/balancing_optimizer/result"
LIVELINESS_LEASE = 1.0  # seconds: the publishers' offered liveliness lease


def offered(depth: int, durability: DurabilityPolicy) -> QoSProfile:
    """A publisher profile of the optimiser: reliable, keep-last ``depth``, live automatically."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=durability,
        liveliness=LivelinessPolicy.AUTOMATIC,
        liveliness_lease_duration=Duration(seconds=LIVELINESS_LEASE),
    )


GENERATION_QOS = offered(50, DurabilityPolicy.VOLATILE)
BATCH_QOS = offered(100, DurabilityPolicy.VOLATILE)
RESULT_QOS = offered(1, DurabilityPolicy.TRANSIENT_LOCAL)
DISPLAY_QOS = offered(1, DurabilityPolicy.TRANSIENT_LOCAL)


def watching(profile: QoSProfile, lease: float) -> QoSProfile:
    """A subscription profile that reports a publisher silent for ``lease`` seconds (>= 1).

    Liveliness events (``SubscriptionEventCallbacks(liveliness=...)``) only come to a
    subscription that requests a finite lease; it matches publishers offering at most that.
    """
    if lease < LIVELINESS_LEASE:
        raise ValueError(f"a lease of {lease} s is shorter than the offered {LIVELINESS_LEASE} s")
    return QoSProfile(
        history=profile.history,
        depth=profile.depth,
        reliability=profile.reliability,
        durability=profile.durability,
        liveliness=LivelinessPolicy.AUTOMATIC,
        liveliness_lease_duration=Duration(seconds=lease),
    )


@dataclass(frozen=True)
class TopicKind:
    """One of the optimiser's topics: its name under the node, message type and QoS."""

    basename: str
    msg_type: type
    type_name: str
    qos: QoSProfile


GENERATION = TopicKind("generation", GenerationReport, GENERATION_TYPE, GENERATION_QOS)
RESULT = TopicKind("result", RunResult, RESULT_TYPE, RESULT_QOS)
MARKERS = TopicKind("best_design_markers", MarkerArray, MARKERS_TYPE, DISPLAY_QOS)
WORST = TopicKind("worst_configuration", JointState, JOINT_STATE_TYPE, DISPLAY_QOS)
WORST_UNBALANCED = TopicKind(
    "worst_configuration_unbalanced", JointState, JOINT_STATE_TYPE, DISPLAY_QOS
)
DISPLAYS = (MARKERS, WORST, WORST_UNBALANCED)
KINDS = (GENERATION, RESULT, *DISPLAYS)
BATCH_SUFFIX = "_batch"  # ~/generation_batch: the batched form of ~/generation
BATCH_MSG_TYPE = GenerationBatch


def batch_topic(generation_topic: str) -> str:
    """The topic of the batched reports beside a generation topic."""
    return generation_topic.rstrip("/") + BATCH_SUFFIX


def generation_subscribers(node: Node, generation_topic: str) -> int:
    """Subscriptions that receive a generation topic's reports: direct ones and batched ones."""
    return node.count_subscribers(generation_topic) + node.count_subscribers(
        batch_topic(generation_topic)
    )


# Requests queued while one is evaluated, replies kept per client: the default service depth
# (10) drops requests when many clients send at once, and a service's replies reach all its
# clients, so other clients' replies can push one's own out under load.
SERVICE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE
)

# A robot description as robot_state_publisher offers it on /robot_description.
DESCRIPTION_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def kind_of_topic(topic: str) -> TopicKind | None:
    """The kind of a topic by its last name component (so remapped namespaces still match)."""
    basename = topic.rstrip("/").rsplit("/", 1)[-1]
    return next((kind for kind in KINDS if kind.basename == basename), None)


def kind_of_type(type_name: str) -> TopicKind | None:
    """The kind of a topic by its message type name (``pkg/msg/Type``; the two JointState
    topics share one: their QoS is the same)."""
    return next((kind for kind in KINDS if kind.type_name == type_name), None)
