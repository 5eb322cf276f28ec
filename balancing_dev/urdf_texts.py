"""The UR5 of example-robot-data and the mutated texts the URDF tests share."""

from __future__ import annotations

from importlib import metadata
from pathlib import Path


def example_robot_urdf(name: str) -> Path:
    """Path of a URDF shipped by the example-robot-data wheel (e.g. "ur5_robot.urdf")."""
    files = [f for f in metadata.files("example-robot-data") or () if f.name == name]
    assert files, f"example-robot-data ships no {name}"
    return Path(str(files[0].locate()))


UR5 = example_robot_urdf("ur5_robot.urdf").read_text()


FOREARM_MASS = '<mass value="2.275"/>'


FOREARM_INERTIA = (
    '<inertia ixx="0.049443313556" ixy="0.0" ixz="0.0" iyy="0.049443313556" iyz="0.0" '
    'izz="0.004095"/>'
)


def with_joint(parent: str, child: str, name: str = "extra_joint", xml: str = UR5) -> str:
    """The URDF with one more fixed joint from ``parent`` to ``child``."""
    joint = (
        f'<joint name="{name}" type="fixed"><parent link="{parent}"/><child link="{child}"/>'
        '<origin xyz="0 0 0" rpy="0 0 0"/></joint>\n'
    )
    return xml.replace("</robot>", joint + "</robot>")


def forearm(mass: str = "2.275", inertia: str = FOREARM_INERTIA) -> str:
    """The UR5 with the forearm's mass and inertia element replaced."""
    return UR5.replace(FOREARM_MASS, f'<mass value="{mass}"/>').replace(FOREARM_INERTIA, inertia)


def inertia(ixx: str, iyy: str, izz: str, ixy: str = "0") -> str:
    return f'<inertia ixx="{ixx}" ixy="{ixy}" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/>'


LOOP = with_joint("wrist_3_link", "base_link")
"""The UR5 with a fixed joint from its last link back to its root: a loop."""


SECOND_PARENT = with_joint("base_link", "forearm_link")
"""The UR5 with a second parent for the forearm (no loop)."""


NAN_MASS = forearm(mass="nan")
"""The UR5 with a NaN forearm mass."""


UR5_PARAMETERS: dict[str, object] = {
    "balanced_joints": ["shoulder_lift_joint", "elbow_joint"],
    "counterweight_names": ["ua", "fa"],
    "counterweight_links": ["upper_arm_link", "forearm_link"],
    "counterweight_origins": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    "counterweight_directions": [0.0, 0.0, -1.0, 0.0, 0.0, -1.0],
    "counterweight_position_bounds": [0.0, 0.3, 0.0, 0.25],
    "counterweight_mass_bounds": [0.0, 30.0, 0.0, 10.0],
    "lower_deg": [-180.0, -180.0],
    "upper_deg": [0.0, 180.0],
    "step_deg": 15.0,
    "payload_mass": 5.0,
    "payload_frame": "tool0",
}
"""The UR5 problem as ``urdf.*`` parameters (without its source: file, description or topic)."""


UR5_DESIGNS = [[0.1, 0.05, 12.0, 3.0], [0.2, 0.2, 25.0, 8.0], [0.0, 0.1, 0.0, 5.0]]
"""Designs (ua, fa positions in m, then masses in kg) of the UR5 problem."""
