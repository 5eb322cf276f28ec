"""Entry-point plumbing shared by the nodes: init, spin, clean shutdown on SIGINT/SIGTERM."""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node


def run_node(
    make_node: Callable[[], Node],
    args: Sequence[str] | None = None,
    executor_factory: Callable[[], Executor] = SingleThreadedExecutor,
) -> int:
    """Create a node, spin it until SIGINT/SIGTERM, destroy it; return the exit code.

    A clean shutdown by signal exits with 0; errors while building the node (invalid
    parameters, including values outside a parameter's declared range or of the wrong type)
    exit with 2 after printing the reason on one line.
    """
    try:
        rclpy.init(args=list(args) if args is not None else sys.argv)
    except Exception as exc:  # arguments rcl cannot parse (e.g. a -p value): one line, exit 2
        print(f"error: invalid arguments: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    node = None
    executor = None
    try:
        try:
            # the executor first: a signal that ends the context while the node is being built
            # then interrupts only the node's construction, which ends quietly
            executor = executor_factory()
            node = make_node()
            executor.add_node(node)
            executor.spin()
        except Exception:
            if rclpy.ok():
                raise
            # SIGINT/SIGTERM arrived while the node was being built: a clean shutdown
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except StartupError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except ParameterException as exc:
        reason = " ".join(str(exc).split())
        print(f"error: invalid parameters: {reason}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        if executor is not None:
            executor.shutdown()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


class StartupError(RuntimeError):
    """A node cannot start with the parameters it was given."""
