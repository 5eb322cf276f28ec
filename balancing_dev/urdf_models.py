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


UR5_SPRING_ENDS: dict[str, Any] = {
    "spring_names": ["sh", "el"],
    "spring_links_a": ["shoulder_link", "upper_arm_link"],
    "spring_links_b": ["upper_arm_link", "forearm_link"],
    "spring_origins_a": [0.0, 0.0, 0.05, 0.0, 0.0, 0.1],
    "spring_directions_a": [0.0, 0.0, 1.0, 0.0, 0.0, 1.0],
    "spring_position_bounds_a": [0.0, 0.15, 0.0, 0.2],
    "spring_origins_b": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    "spring_directions_b": [0.0, 0.0, 1.0, 0.0, 0.0, 1.0],
    "spring_position_bounds_b": [0.05, 0.35, 0.05, 0.3],
}
"""The two springs of ``ur5_springs`` as ``urdf.spring_*`` settings: names, links and ends (lines
and bounds along them); stiffness and the rest are the user's."""


def ur5_springs_parameters(file: str | None = None) -> dict[str, Any]:
    """The ``urdf.*`` settings (flat, as a params file gives them) of the UR5 balanced by one
    counterweight on the upper arm and the two springs of ``ur5_springs`` (stiffness free, both
    ends free along their lines), with length limits and a maximum force; 5 kg payload."""
    return {
        "file": file or example_robot_urdf("ur5_robot.urdf"),
        "balanced_joints": ["shoulder_lift_joint", "elbow_joint"],
        "lower_deg": [-180.0, -180.0],
        "upper_deg": [0.0, 180.0],
        "step_deg": 30.0,
        "payload_mass": 5.0,
        "payload_frame": "tool0",
        "counterweight_names": ["ua"],
        "counterweight_links": ["upper_arm_link"],
        "counterweight_origins": [0.0, 0.0, 0.0],
        "counterweight_directions": [0.0, 0.0, -1.0],
        "counterweight_position_bounds": [0.0, 0.3],
        "counterweight_mass_bounds": [0.0, 30.0],
        **UR5_SPRING_ENDS,
        "spring_stiffness_bounds": [0.0, 5000.0, 0.0, 5000.0],
        "spring_length_limits": [0.01, 1.0, 0.01, 1.0],
        "spring_max_force": [3000.0, 2500.0],
    }


def write_ur5_springs_params(path: Path, optimizer: dict[str, Any] | None = None) -> Path:
    """A params file of the UR5 with springs (``ur5_springs_parameters``, the example-robot-data
    URDF's path resolved here: no shipped file can name it portably) for every node, and
    ``optimizer`` as the optimiser node's parameters; returns path."""
    document: dict[str, Any] = {"/**": {"ros__parameters": {"urdf": ur5_springs_parameters()}}}
    if optimizer:
        document["balancing_optimizer"] = {"ros__parameters": optimizer}
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path
