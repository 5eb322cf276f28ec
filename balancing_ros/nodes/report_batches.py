"""The optimiser's ``~/generation_batch``: its GenerationReports again, many per DDS sample.

DDS costs the publishing process work for every sample it delivers to a reader in another
process (whatever its size); at the optimiser's full rate a recorder subscribed to
``~/generation`` made the run about 40% slower. A recorder subscribes to ``~/generation_batch``
instead. While a subscriber is matched there, the bytes of each report, serialized once by the
optimiser for ``~/generation`` and its archive, are also kept for the next GenerationBatch. A
batch goes out at most every BATCH_SECONDS: a report that comes at least that long after the
last batch goes out at once (the first report of a run, every report of a slow run), the others
when that time has passed (at a later report, or on the node's timer when the run pauses), when
BATCH_BYTES are kept, when the run changes and before the run's result. With no batch
subscriber nothing is kept.
"""

from __future__ import annotations

import array
import threading
import time

from balancing_interfaces.msg import GenerationBatch, GenerationReport
from rclpy.node import Node

from balancing_ros.nodes.qos import BATCH_QOS, BATCH_SUFFIX

BATCH_SECONDS = 0.25  # batches go out at most this often; a report waits at most this long
BATCH_BYTES = 64_000  # a batch is sent once its reports hold this many bytes
LOOK_SECONDS = 0.1  # how often the subscriber count is looked at again


class ReportBatches:
    """Collects serialized reports and publishes them as GenerationBatch messages."""

    def __init__(self, node: Node, generation_topic: str = "~/generation") -> None:
        self._publisher = node.create_publisher(
            GenerationBatch, generation_topic + BATCH_SUFFIX, BATCH_QOS
        )
        self._lock = threading.Lock()
        self._run_id = ""
        self._stamps: list[int] = []
        self._chunks: list[bytes] = []
        self._bytes = 0
        self._sent_at = float("-inf")  # monotonic time of the last batch
        self._subscribed = False
        self._looked_at = float("-inf")
        self.published = 0  # batches sent
        self._context = node.context
        node.create_timer(BATCH_SECONDS, self._on_timer)

    def subscribers(self) -> int:
        """Subscriptions matched on ``~/generation_batch`` now."""
        return self._publisher.get_subscription_count()

    def wanted(self) -> bool:
        """Whether a batch subscriber is matched (looked at every LOOK_SECONDS at most)."""
        if time.monotonic() - self._looked_at >= LOOK_SECONDS:
            self.look()
        return self._subscribed

    def look(self) -> None:
        """Look at the subscriber count now."""
        self._looked_at = time.monotonic()
        self._subscribed = self.subscribers() > 0

    def keep(self, report: GenerationReport, data: bytes) -> None:
        """Keep a report's serialized bytes (as published on ``~/generation``) for a batch."""
        stamp = report.header.stamp.sec * 1_000_000_000 + report.header.stamp.nanosec
        with self._lock:
            if self._chunks and report.run_id != self._run_id:
                self._send()
            self._run_id = report.run_id
            self._stamps.append(stamp)
            self._chunks.append(data)
            self._bytes += len(data)
            if self._bytes >= BATCH_BYTES or time.monotonic() - self._sent_at >= BATCH_SECONDS:
                self._send()

    def flush(self) -> None:
        """Publish the kept reports now (before a run's result)."""
        with self._lock:
            if self._chunks:
                self._send()

    def _on_timer(self) -> None:
        with self._lock:
            if self._chunks and time.monotonic() - self._sent_at >= BATCH_SECONDS:
                try:
                    self._send()
                except Exception:
                    if self._context.ok():  # at shutdown the kept reports go unsent
                        raise

    def _send(self) -> None:
        msg = GenerationBatch(run_id=self._run_id)
        msg.stamps = array.array("q", self._stamps)
        msg.sizes = array.array("I", [len(chunk) for chunk in self._chunks])
        msg.data = array.array("B", b"".join(self._chunks))
        self._stamps, self._chunks, self._bytes = [], [], 0
        self._sent_at = time.monotonic()
        self._publisher.publish(msg)
        self.published += 1
