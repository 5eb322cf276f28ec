"""Deadlines on a node's stop, kept by threads that do not wait for the interpreter's main thread.

The ordered stop (``runner.run_node``) leaves the spin loop, closes what the node owes, then
destroys the node, its executor and the ROS context. Two of those steps run in native code that
a signal cannot interrupt: the executor's wait, and the destruction of DDS entities, which waits
on the middleware's own threads. Should one of them hang, the node would ignore its stop. So:

- Python's C-level signal handler writes each signal's number to a wakeup descriptor the moment
  it comes, whatever the main thread is doing. A thread of ours reads it: when the main thread
  has spent ``LEAVE_TIME`` in the executor's own code (its wait, not a callback: a long
  evaluation or a bag being built is waited for) since a stop signal without leaving its spin
  loop, the thread wakes the executor; after as long again it prints every thread's stack and
  ends the process with code 1 (what the node owed was not closed: the line says so).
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

import rclpy

from balancing_ros.cli.stop_signals import STOP_SIGNALS

LEAVE_TIME = 0.5  # s: from a stop signal until the spin loop is left (then a wake, as long again)
POLL = 0.05  # s: how often the deadline thread looks at the main thread
TAIL_TIME = 1.0  # s: from "closed" until the process has ended
FORCED_EXIT = 1  # the exit code of a stop that a deadline ended


_RCLPY = os.path.dirname(rclpy.__file__)
_RUNNER = os.path.join(os.path.dirname(__file__), "runner.py")


def in_callback(thread_id: int | None) -> bool:
    """Whether a thread runs code of its own (a callback) below its spin loop, rather than the
    executor's wait or bookkeeping (rclpy's code alone between the loop and the innermost frame;
    the loop: runner's ``_run``, or an executor's own ``spin_once`` override)."""
    frame = sys._current_frames().get(thread_id) if thread_id is not None else None
    while frame is not None:
        code = frame.f_code
        if not code.co_filename.startswith(_RCLPY):
            loop = code.co_name == "spin_once" or (
                code.co_name == "_run" and code.co_filename == _RUNNER
            )
            return not loop
        frame = frame.f_back
    return False


class StopDeadline:
    """While entered, a stop signal starts the leave deadline; ``closed()`` starts the tail one.

    ``wake`` is what wakes the spin loop for good (``runner``: the executor's wake and the
    context's shutdown), given once it exists.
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
        waited = 0.0  # s the main thread spent in the executor's own code since the signal
        woken = False
        while not self._left.wait(POLL):
            if in_callback(threading.main_thread().ident):
                continue  # a callback at work (a long evaluation, a bag built) is no hang
            waited += POLL
            if waited >= LEAVE_TIME and not woken:
                woken = True
                if self.wake is not None:
                    with contextlib.suppress(Exception):
                        self.wake()
            elif waited >= 2 * LEAVE_TIME:
                break
        else:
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
