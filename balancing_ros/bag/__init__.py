"""rosbag2 bags of optimisation runs with the pure-Python ``rosbags`` library.

``types``: the project's messages in a rosbags typestore; ``journal`` and ``writer``: crash-safe
recording (a journal per run, made a standard bag at the end of the run or by ``recover``);
``reader``: messages and runs of a bag; ``completeness``: whether a run's bag holds every report
the run published.

The names below are imported from their modules when first used (reading and writing bags
brings rosbags' readers and writers, which a node that only names a type does not need).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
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

_HOMES = {
    "Completeness": "completeness",
    "check_bag": "completeness",
    "check_runs": "completeness",
    "BagError": "reader",
    "BagMessage": "reader",
    "Run": "reader",
    "list_bags": "reader",
    "list_runs": "reader",
    "read_bag": "reader",
    "read_runs": "reader",
    "recover": "recover",
    "GENERATION_TYPE": "types",
    "PROJECT_TYPES": "types",
    "RESULT_TYPE": "types",
    "typestore": "types",
    "RunBag": "writer",
    "finalise": "writer",
    "safe_name": "writer",
}


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{home}"), name)
    globals()[name] = value  # also over the submodule of that name (``recover``)
    return value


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
