"""Entry-point plumbing shared by the nodes: init, spin, an ordered stop on SIGINT/SIGTERM/SIGHUP.

Why the nodes handle the stop signals themselves: rclpy's handler (installed by ``rclpy.init``)
wakes the executor from a thread of its own in two steps, first triggering the executor's
signal guard condition, then shutting the context down. When the executor's thread runs in
between (a loaded machine, a node busy with a participant that just left), it wakes, finds the
context still valid, and waits again, without a timeout, on a wait set that nothing triggers any
more: the node spins on, with its context shut down, until some unrelated event wakes it. A
node started with SIGINT ignored (``node &`` in a script) has no Python SIGINT handler either,
so no KeyboardInterrupt comes to end that wait. Here rclpy installs no handlers; ours only set a
flag (and end the process when the node is still being built), and the executor waits
at most SPIN_PERIOD at a time, so the flag is seen within that period whichever thread the
signal reached. Native code that hangs all the same (a wait, the middleware's teardown) is cut
short by stop_deadline.StopDeadline.
"""

from __future__ import annotations

import faulthandler
import functools
import os
import sys
from collections.abc import Callable, Sequence

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from balancing_ros.cli.stop_signals import StopSignals
from balancing_ros.nodes.stop_deadline import StopDeadline

SPIN_PERIOD = 0.25  # s: the longest the executor waits before it looks at the stop flag again


class StartupError(RuntimeError):
    """A node cannot start with the parameters it was given."""


class NodeStop(StopSignals):
    """While entered, the stop signals set ``requested``; during start-up they end the process.

    ``starting`` is true until the node is built and added to its executor: a signal then ends
    the process at once, so that a slow construction is cut short.
    """

    def __init__(self) -> None:
        super().__init__()
        self.starting = True

    def _handle(self, number: int, frame: object) -> None:
        super()._handle(number, frame)
        if self.starting:
            # An exception raised here could land between a lock's acquire and its release
            # inside rclpy, and the stop would then wait on that lock for good. Nothing is owed
            # yet (no run, no open bag; a recorder's recovery survives a kill by design), so
            # the process ends at once, as the console script's own handler does.
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(0)


def run_node(
    make_node: Callable[[], Node],
    args: Sequence[str] | None = None,
    executor_factory: Callable[[], Executor] = SingleThreadedExecutor,
    *,
    exit_process: bool = True,
) -> int:
    """Create a node, spin it until SIGINT/SIGTERM/SIGHUP, close and destroy it; the exit code.

    A stop by signal exits with 0 after ``node.close()`` (when the node has one), whenever it
    comes (a signal during start-up ends the construction); errors while building the node
    (invalid parameters, including values outside a parameter's declared range or of the wrong
    type) exit with 2 after printing the reason on one line. With ``exit_process`` the process
    ends right there (see ``end_process``); else the code is returned.
    """
    stop = NodeStop()
    with stop, StopDeadline() as deadline:
        code = _run(stop, deadline, make_node, args, executor_factory)
        if exit_process:
            end_process(code)
        faulthandler.cancel_dump_traceback_later()
    return code


def end_process(code: int) -> None:
    """Destroy the ROS context (its DDS participant leaves the graph now), flush, and _exit.

    Everything the node owes is done by then (bags closed, node destroyed); what is left is the
    interpreter's own finalisation, which can take seconds on a loaded machine and does nothing a
    peer or a file needs.
    """
    rclpy.get_default_context().destroy()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _wake(executor: Executor) -> None:
    """Wake a spin loop from another thread for good: rclpy's wait goes on waiting after a wake
    alone (nothing to do), but ends the spin with ExternalShutdownException once the context
    is shut down, which the stop does first anyway."""
    executor.wake()
    rclpy.try_shutdown()


def _run(
    stop: NodeStop,
    deadline: StopDeadline,
    make_node: Callable[[], Node],
    args: Sequence[str] | None,
    executor_factory: Callable[[], Executor],
) -> int:
    try:
        rclpy.init(
            args=list(args) if args is not None else sys.argv,
            signal_handler_options=SignalHandlerOptions.NO,
        )
    except Exception as exc:  # arguments rcl cannot parse (e.g. a -p value): one line, exit 2
        print(f"error: invalid arguments: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    node = None
    executor = None
    try:
        executor = executor_factory()
        deadline.wake = functools.partial(_wake, executor)
        node = make_node()
        executor.add_node(node)
        stop.starting = False
        while not stop.requested.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_PERIOD)
    except ExternalShutdownException:
        pass
    except StartupError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except ParameterException as exc:
        reason = " ".join(str(exc).split())
        print(f"error: invalid parameters: {reason}", file=sys.stderr)
        return 2
    finally:
        stop.starting = False  # from here on a signal is only a request: the stop is under way
        deadline.left_spin()
        rclpy.try_shutdown()  # what the node's workers look at to give up their waits
        close = getattr(node, "close", None)
        if close is not None:
            close()
        deadline.closed()  # what is left (destroying DDS entities) has TAIL_TIME
        if node is not None:
            node.destroy_node()
        if executor is not None:
            executor.shutdown()
    return 0
