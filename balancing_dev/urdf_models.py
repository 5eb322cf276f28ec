"""URDF models the tests share: the PUMA-560 config, the UR5 with counterweights or springs."""

from __future__ import annotations

from importlib import metadata
from pathlib import Path
from typing import Any

import yaml

from balancing_ros.models.urdf import (
    Counterweight,
    Spring,
    UrdfModel,
    settings_from_parameters,
)

ROOT = Path(__file__).resolve().parent.parent


def example_robot_urdf(name: str) -> str:
    """Path of a URDF shipped by the example-robot-data wheel (e.g. "ur5_robot.urdf")."""
    files = [f for f in metadata.files("example-robot-data") or () if f.name == name]
    assert files, f"example-robot-data ships no {name}"
    return str(files[0].locate())


def puma_settings(step_deg: float) -> dict[str, Any]:
    """The urdf model's settings from config/urdf_puma560.yaml, with its file path resolved."""
    document = yaml.safe_load((ROOT / "config" / "urdf_puma560.yaml").read_text())
    flat = dict(document["/**"]["ros__parameters"]["urdf"])
    flat["file"] = str(ROOT / flat["file"])
    flat["step_deg"] = step_deg
    return settings_from_parameters(flat)


def ur5_model(**overrides: Any) -> UrdfModel:
    """UR5: shoulder lift and elbow balanced, counterweights behind both joints, 5 kg payload."""
    settings: dict[str, Any] = {
        "file": example_robot_urdf("ur5_robot.urdf"),
        "balanced_joints": ["shoulder_lift_joint", "elbow_joint"],
        "counterweights": [
            Counterweight("upper_arm_link", (0, 0, 0), (0, 0, -1), (0.0, 0.3), (0.0, 30.0), "ua"),
            Counterweight("forearm_link", (0, 0, 0), (0, 0, -1), (0.0, 0.25), (0.0, 10.0), "fa"),
        ],
        "lower_deg": [-180.0, -180.0],
        "upper_deg": [0.0, 180.0],
        "step_deg": 15.0,
        "payload_mass": 5.0,
        "payload_frame": "tool0",
    }
    return UrdfModel(**(settings | overrides))


def ur5_springs(free_stiffness: bool = True) -> list[Spring]:
    """Two springs on the UR5: shoulder to upper arm (loads the shoulder lift) and upper arm to
    forearm (the elbow), both ends free along a line of their links."""
    k = (0.0, 5000.0) if free_stiffness else (2000.0, 2000.0)
    return [
        Spring("shoulder_link", "upper_arm_link", k, (0.0, 0.0, 0.05), (0, 0, 1), (0.0, 0.15),
               (0.0, 0.0, 0.0), (0, 0, 1), (0.05, 0.35), name="sh"),
        Spring("upper_arm_link", "forearm_link", k, (0.0, 0.0, 0.1), (0, 0, 1), (0.0, 0.2),
               (0.0, 0.0, 0.0), (0, 0, 1), (0.05, 0.3), name="el"),
    ]  # fmt: skip
