"""The project's message types registered into a rosbags typestore (no ROS installation needed).

The definitions are read from the same ``.msg`` files the interfaces are built from: the installed
``share/balancing_interfaces/msg`` (found through the ament index or the running prefix), or the
source tree's ``msg_defs/msg``.
"""

from __future__ import annotations

import os
import sys
from functools import cache
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

PACKAGE = "balancing_interfaces"
GENERATION_TYPE = f"{PACKAGE}/msg/GenerationReport"
RESULT_TYPE = f"{PACKAGE}/msg/RunResult"
PROJECT_TYPES = (GENERATION_TYPE, RESULT_TYPE)
MARKERS_TYPE = "visualization_msgs/msg/MarkerArray"
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
DISPLAY_TYPES = (MARKERS_TYPE, JOINT_STATE_TYPE)
"""Standard types of the optimiser's displays of a run's best design (no run id of their own:
the recorder puts them into the run that is open on the same node)."""


def _candidates() -> list[Path]:
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    found = [Path(prefix) / "share" / PACKAGE / "msg" for prefix in prefixes]
    found.append(Path(sys.prefix) / "share" / "balancing_ros" / "msg_defs" / "msg")
    found.append(Path(__file__).resolve().parents[2] / "msg_defs" / "msg")
    return found


def msg_dir() -> Path:
    """The folder holding the project's ``.msg`` files."""
    for folder in _candidates():
        if all((folder / f"{name.rsplit('/', 1)[1]}.msg").is_file() for name in PROJECT_TYPES):
            return folder
    searched = ", ".join(str(p) for p in _candidates())
    raise FileNotFoundError(f"message definitions of {PACKAGE} not found (searched {searched})")


@cache
def typestore() -> Typestore:
    """A ROS 2 Jazzy typestore that also knows the project's messages."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict = {}
    for path in sorted(msg_dir().glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"{PACKAGE}/msg/{path.stem}"))
    store.register(types)
    return store
