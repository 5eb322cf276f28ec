"""rosbag2 bags of optimisation runs with the pure-Python ``rosbags`` library.

``types``: the project's messages in a rosbags typestore; ``journal`` and ``writer``: crash-safe
recording (a journal per run, made a standard bag at the end of the run or by ``recover``);
``reader``: messages and runs of a bag; ``completeness``: whether a run's bag holds every report
the run published.
"""

from balancing_ros.bag.completeness import Completeness, check_bag, check_runs
from balancing_ros.bag.reader import (
    BagError,
    BagMessage,
    Run,
    list_bags,
    list_runs,
    read_bag,
    read_runs,
)
from balancing_ros.bag.recover import recover
from balancing_ros.bag.types import GENERATION_TYPE, PROJECT_TYPES, RESULT_TYPE, typestore
from balancing_ros.bag.writer import RunBag, finalise, safe_name

__all__ = [
    "GENERATION_TYPE",
    "PROJECT_TYPES",
    "RESULT_TYPE",
    "BagError",
    "BagMessage",
    "Completeness",
    "Run",
    "RunBag",
    "check_bag",
    "check_runs",
    "finalise",
    "list_bags",
    "list_runs",
    "read_bag",
    "read_runs",
    "recover",
    "safe_name",
    "typestore",
]
