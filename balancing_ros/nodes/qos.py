"""QoS profiles and message types of the optimiser's topics, for publishers, recorder and replay.

``~/generation`` carries one GenerationReport per generation (reliable, keep-last 50, volatile);
``~/result`` carries one RunResult per run (reliable, transient-local, depth 1, so a late
subscriber still gets the last result).
"""

from __future__ import annotations

from dataclasses import dataclass

from balancing_interfaces.msg import GenerationReport, RunResult
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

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


GENERATION = TopicKind(
    "generation", GenerationReport, "balancing_interfaces/msg/GenerationReport", GENERATION_QOS
)
RESULT = TopicKind("result", RunResult, "balancing_interfaces/msg/RunResult", RESULT_QOS)
KINDS = (GENERATION, RESULT)

# Topic name -> message type of the optimiser node under its default name.
TOPIC_TYPES: dict[str, type] = {GENERATION_TOPIC: GenerationReport, RESULT_TOPIC: RunResult}


def kind_of_topic(topic: str) -> TopicKind | None:
    """The kind of a topic by its last name component (so remapped namespaces still match)."""
    basename = topic.rstrip("/").rsplit("/", 1)[-1]
    return next((kind for kind in KINDS if kind.basename == basename), None)


def kind_of_type(type_name: str) -> TopicKind | None:
    """The kind of a topic by its message type name (``pkg/msg/Type``)."""
    return next((kind for kind in KINDS if kind.type_name == type_name), None)
