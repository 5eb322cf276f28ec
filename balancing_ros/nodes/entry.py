"""The nodes' console scripts: a stop signal is obeyed from the first instant.

A node module imports rclpy, numpy and the models, which takes a second or more; the handlers of
``runner.run_node`` are installed only after that. A signal in between would find Python's
default handling, and a node started with SIGINT ignored (``node &`` in a script) would miss
it. So the console scripts start here: the stop signals end the process at once (nothing is
open yet: no ROS participant, no bag) until the node's own handlers replace these.
"""

from __future__ import annotations

import importlib
import os
import signal
from types import FrameType

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def stop_now(number: int, frame: FrameType | None) -> None:
    """End the process now (nothing is open yet)."""
    os._exit(0)


def _start(module: str) -> int:
    for number in STOP_SIGNALS:
        signal.signal(number, stop_now)
    main = importlib.import_module(f"balancing_ros.nodes.{module}").main
    return int(main())


def model_node() -> int:
    """``balancing-model-node``."""
    return _start("model_node")


def optimizer_node() -> int:
    """``balancing-optimizer-node``."""
    return _start("optimizer_node")


def recorder_node() -> int:
    """``balancing-recorder``."""
    return _start("recorder_node")
