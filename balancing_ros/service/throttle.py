"""Which reports go out and how often: every Nth, at most one per period, the last always
(no ROS)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")


class FeedbackThrottle(Generic[T]):
    """Sends an action goal's reports as feedback, at most one per ``period`` seconds.

    A report that comes sooner is held back; ``flush`` sends the last one held (the run's last
    report), so a client always sees where the run ended. Thousands of reports a second as
    feedback cost the node and every client more CPU than the run itself.
    """

    def __init__(
        self, send: Callable[[T], None], period: float, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self._send, self._period, self._clock = send, period, clock
        self._next = 0.0
        self._held: T | None = None

    def __call__(self, report: T) -> None:
        now = self._clock()
        if now >= self._next:
            self._held = None
            self._next = now + self._period
            self._send(report)
        else:
            self._held = report

    def flush(self) -> None:
        if self._held is not None:
            report, self._held = self._held, None
            self._send(report)


class ReportPicker(Generic[T]):
    """Which of a run's generation reports go out: every ``every``-th generation, and the last.

    send(report, first): first is true for the first report sent (it carries the settings).
    """

    def __init__(self, every: int, send: Callable[[T, bool], None]) -> None:
        self._every, self._send = every, send
        self._first = True
        self._held: T | None = None

    def __call__(self, generation: int, report: T) -> None:
        self._held = report
        if generation % self._every == 0:
            self._put()

    def finish(self) -> None:
        """Send the run's last report if it was held back."""
        if self._held is not None:
            self._put()

    def _put(self) -> None:
        report, self._held = self._held, None
        assert report is not None
        first, self._first = self._first, False
        self._send(report, first)
