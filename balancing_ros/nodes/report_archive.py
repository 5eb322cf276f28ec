"""The optimiser's archive of recent runs' GenerationReports, served on ``~/get_reports``.

A subscriber can miss reports (DDS drops samples a reader cannot take in time; a recorder started
or restarted in the middle of a run never saw the earlier ones). The optimiser therefore keeps
every report it publishes, for ``report_archive_seconds`` after the run's end and at most
``report_archive_size`` reports in all (the oldest finished runs go first, then a running run's
oldest reports), and answers ``balancing_interfaces/srv/GetReports`` with the ones a caller lacks.
A report is kept as the CDR bytes that were published (about 0.7x the memory of the message
object, bench/report_archive.py) and turned back into a message only when it is served.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

from balancing_interfaces.msg import GenerationReport
from balancing_interfaces.srv import GetReports
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from balancing_ros.nodes.parameters import descriptor, float_range, integer_range

SERVICE = "get_reports"
MAX_REPLY = 2000  # reports in one reply at most (about 1 MB)


@dataclass
class _Kept:
    reports: list[tuple[int, bytes]] = field(default_factory=list)  # (generation, CDR bytes)
    dropped: int = 0  # oldest reports let go to stay within the size limit
    finished_at: float | None = None  # monotonic time of the run's result

    @property
    def published(self) -> int:
        return self.dropped + len(self.reports)


class ReportArchive:
    """Keeps the published reports of recent runs and serves the missing ones."""

    def __init__(self, node: Node) -> None:
        self._seconds = node.declare_parameter(
            "report_archive_seconds",
            300.0,
            descriptor(
                "seconds a finished run's reports stay available on ~/get_reports",
                **float_range(0.0, 1e6),
            ),
        ).value
        self._size = node.declare_parameter(
            "report_archive_size",
            200_000,
            descriptor(
                "reports kept for ~/get_reports in all runs together (bounds the memory)",
                **integer_range(0, 10**8),
            ),
        ).value
        self._lock = threading.Lock()
        self._runs: dict[str, _Kept] = {}
        self._count = 0
        node.create_service(
            GetReports,
            f"~/{SERVICE}",
            self._serve,
            callback_group=MutuallyExclusiveCallbackGroup(),
        )

    def add(self, report: GenerationReport, data: bytes) -> None:
        """Keep a report that is being published, as ``data``: its serialized bytes."""
        with self._lock:
            kept = self._runs.get(report.run_id)
            if kept is None:
                self._prune(time.monotonic())
                kept = self._runs[report.run_id] = _Kept()
            kept.reports.append((report.generation, data))
            self._count += 1
            if self._count > self._size:
                self._shrink()

    def finish(self, run_id: str) -> int:
        """Mark a run ended; returns how many reports it published."""
        with self._lock:
            kept = self._runs.setdefault(run_id, _Kept())
            kept.finished_at = time.monotonic()
            return kept.published

    def _prune(self, now: float) -> None:
        for run_id, kept in list(self._runs.items()):
            if kept.finished_at is not None and now - kept.finished_at > self._seconds:
                self._count -= len(kept.reports)
                del self._runs[run_id]

    def _shrink(self) -> None:
        """Drop finished runs, oldest first, then the oldest reports of the rest."""
        for run_id, kept in sorted(
            ((r, k) for r, k in self._runs.items() if k.finished_at is not None),
            key=lambda item: item[1].finished_at or 0.0,
        ):
            if self._count <= self._size:
                return
            self._count -= len(kept.reports)
            del self._runs[run_id]
        for kept in self._runs.values():
            excess = min(self._count - self._size, len(kept.reports))
            if excess > 0:
                del kept.reports[:excess]
                kept.dropped += excess
                self._count -= excess

    def _serve(
        self, request: GetReports.Request, response: GetReports.Response
    ) -> GetReports.Response:
        with self._lock:
            self._prune(time.monotonic())
            kept = self._runs.get(request.run_id)
            if kept is None:
                response.success = False
                response.message = (
                    f"run {request.run_id!r} is not kept (unknown, or it ended more than "
                    f"{self._seconds:g} s ago)"
                )
                return response
            reports = list(kept.reports)
            dropped, finished = kept.dropped, kept.finished_at is not None
        have = set(request.have)
        below = request.below or float("inf")
        missing = [data for gen, data in reports if gen < below and gen not in have]
        limit = min(request.max_reports or MAX_REPLY, MAX_REPLY)
        response.success = True
        response.reports = [deserialize_message(data, GenerationReport) for data in missing[:limit]]
        response.published = dropped + len(reports)
        response.remaining = len(missing) - len(response.reports)
        response.finished = finished
        if dropped:
            response.message = f"the run's first {dropped} reports are no longer kept"
        return response
