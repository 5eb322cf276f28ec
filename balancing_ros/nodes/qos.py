"""QoS profiles, topic names and message types of the nodes: every node and client takes them here.

``~/generation`` carries one GenerationReport per generation (reliable, keep-last 50, volatile);
``~/result`` carries one RunResult per run (reliable, transient-local, depth 1, so a late
subscriber still gets the last result).
"""

from __future__ import annotations

from dataclasses import dataclass

from balancing_interfaces.msg import GenerationReport, RunResult
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from balancing_ros.bag.types import GENERATION_TYPE, RESULT_TYPE

GENERATION_TOPIC = "/balancing_optimizer/generation"
RESULT_TOPIC = "/balancing_optimizer/result"

GENERATION_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=50,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
RESULT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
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
KINDS = (GENERATION, RESULT)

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
    """The kind of a topic by its message type name (``pkg/msg/Type``)."""
    return next((kind for kind in KINDS if kind.type_name == type_name), None)
