"""SIGINT, SIGTERM and SIGHUP as events a command polls, instead of an exception or sudden death."""

from __future__ import annotations

import signal
import threading
from typing import Any

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class StopSignals:
    """While entered, the stop signals set ``requested`` (first one) and ``hurry`` (second one).

    A command checks ``requested`` in its waits to wind down in order (cancel, wait for what is
    owed, stop its processes) and ``hurry`` to cut the remaining waits short. ``exit_code`` is
    the shell's code for death by the first signal (130, 143, 129). Install from the main thread.
    """

    def __init__(self) -> None:
        self.received: list[signal.Signals] = []
        self.requested = threading.Event()
        self.hurry = threading.Event()
        self._previous: dict[int, Any] = {}

    def _handle(self, number: int, _: object) -> None:
        self.received.append(signal.Signals(number))
        (self.hurry if self.requested.is_set() else self.requested).set()

    @property
    def first(self) -> signal.Signals:
        """The first signal received (SIGINT when none was: check ``requested`` first)."""
        return self.received[0] if self.received else signal.SIGINT

    @property
    def exit_code(self) -> int:
        return 128 + int(self.first) if self.received else 0

    def __enter__(self) -> StopSignals:
        for number in STOP_SIGNALS:
            self._previous[number] = signal.signal(number, self._handle)
        return self

    def __exit__(self, *_: object) -> None:
        for number, handler in self._previous.items():
            signal.signal(number, handler)
        self._previous.clear()
