"""Deadlines on a node's stop, kept by threads that do not wait for the interpreter's main thread.

The ordered stop (``runner.run_node``) leaves the spin loop, closes what the node owes, then
destroys the node, its executor and the ROS context. Two of those steps run in native code that
a signal cannot interrupt: the executor's wait, and the destruction of DDS entities, which waits
on the middleware's own threads. Should one of them hang, the node would ignore its stop. So:

- Python's C-level signal handler writes each signal's number to a wakeup descriptor the moment
  it comes, whatever the main thread is doing. A thread of ours reads it: when the main thread
  has not left its spin loop ``LEAVE_TIME`` after a stop signal, the thread wakes the executor;
  after as long again it prints every thread's stack and ends the process with code 1 (what the
  node owed was not closed: the line says so).
- Once what the node owes is closed, the rest must end within ``TAIL_TIME``: faulthandler's
  watchdog (a native thread, which needs no interpreter lock) prints every thread's stack and
  ends the process with code 1 if it does not.
"""

from __future__ import annotations

import contextlib
import faulthandler
import os
import signal
import sys
import threading
from collections.abc import Callable

from balancing_ros.cli.stop_signals import STOP_SIGNALS

LEAVE_TIME = 0.5  # s: from a stop signal until the spin loop is left (then a wake, as long again)
TAIL_TIME = 1.0  # s: from "closed" until the process has ended
FORCED_EXIT = 1  # the exit code of a stop that a deadline ended


class StopDeadline:
    """While entered, a stop signal starts the leave deadline; ``closed()`` starts the tail one.

    ``wake`` is what wakes the spin loop (the executor's ``wake``), given once it exists.
    Enter from the main thread (``signal.set_wakeup_fd`` requires it).
    """

    def __init__(self) -> None:
        self.wake: Callable[[], None] | None = None
        self._left = threading.Event()
        self._read, self._write = os.pipe()
        os.set_blocking(self._write, False)
        self._previous_fd = -1

    def __enter__(self) -> StopDeadline:
        self._previous_fd = signal.set_wakeup_fd(self._write, warn_on_full_buffer=False)
        threading.Thread(target=self._watch, name="stop-deadline", daemon=True).start()
        return self

    def __exit__(self, *_: object) -> None:
        signal.set_wakeup_fd(self._previous_fd)
        self._left.set()

    def left_spin(self) -> None:
        """The main thread has left its spin loop: the leave deadline is met."""
        self._left.set()

    def closed(self) -> None:
        """What the node owed is closed: the process must end within TAIL_TIME from now."""
        self._left.set()
        faulthandler.dump_traceback_later(TAIL_TIME, exit=True, file=sys.stderr)

    def _watch(self) -> None:
        stops = {int(number) for number in STOP_SIGNALS}
        while True:
            try:
                received = os.read(self._read, 64)
            except OSError:
                return
            if not received:
                return
            if stops.intersection(received):
                break
        if self._left.wait(LEAVE_TIME):
            return
        if self.wake is not None:
            with contextlib.suppress(Exception):
                self.wake()
        if self._left.wait(LEAVE_TIME):
            return
        print(
            f"stop: the node did not leave its spin loop within {2 * LEAVE_TIME:g} s of the "
            "signal; ending the process without closing what it owed",
            file=sys.stderr,
            flush=True,
        )
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        sys.stderr.flush()
        os._exit(FORCED_EXIT)
