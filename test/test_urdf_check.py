"""A URDF is read safely and checked as a tree with physical inertials before Pinocchio sees it.

The fixture is the UR5 of example-robot-data, mutated: before the check, the loop made
Pinocchio's parser overflow its stack (this process would die) and the second parent gave an
IndexError; the impossible inertials were taken without a word.
"""

from __future__ import annotations

import os
import threading
from importlib import metadata
from pathlib import Path

import pytest

from balancing_dev.urdf_texts import (
    FOREARM_INERTIA,
    FOREARM_MASS,
    LOOP,
    NAN_MASS,
    SECOND_PARENT,
    UR5,
    example_robot_urdf,
    forearm,
    inertia,
    with_joint,
)
from balancing_ros.models import ModelInputError
from balancing_ros.models.urdf import Counterweight, UrdfInputError, UrdfModel
from balancing_ros.models.urdf_check import (
    DEFAULT_MAX_FILE_BYTES,
    check_urdf,
    read_urdf,
    read_urdf_file,
)

ORIGIN = '\n      <origin rpy="0 0 0" xyz="0.0 0.0 0.25"/>'
assert UR5.count(FOREARM_MASS) == 1 and UR5.count(FOREARM_INERTIA) == 1
assert UR5.count(FOREARM_MASS + ORIGIN) == 1


BILLION_LAUGHS = (
    '<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY a "aaaaaaaaaa">'
    '<!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;"><!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;">]>'
    '<robot name="&c;"><link name="a"/></robot>'
)

BAD_URDFS = [
    (
        "loop",
        LOOP,
        "the joints form a loop: base_link -> shoulder_link -> upper_arm_link -> forearm_link "
        "-> wrist_1_link -> wrist_2_link -> wrist_3_link -> base_link",
    ),
    (
        "loop through the root",
        with_joint("wrist_3_link", "world"),
        "loop: base_link -> .* -> wrist_3_link -> world -> base_link",
    ),
    (
        "second parent",
        SECOND_PARENT,
        "link 'forearm_link' has 2 parents: joints 'elbow_joint', 'extra_joint'",
    ),
    (
        "loop beside the tree",
        with_joint("loop_b", "loop_a", "back", with_joint("loop_a", "loop_b", "ahead")).replace(
            "</robot>", '<link name="loop_a"/><link name="loop_b"/></robot>'
        ),
        "loop: loop_a -> loop_b -> loop_a",
    ),
    ("joint to itself", with_joint("forearm_link", "forearm_link"), "to itself"),
    (
        "two roots",
        UR5.replace("</robot>", '<link name="spare"/></robot>'),
        "got 2: world, spare",
    ),
    ("missing child", with_joint("forearm_link", "gripper"), "child link 'gripper' is not"),
    ("missing parent", with_joint("nowhere", "tool0"), "parent link 'nowhere' is not"),
    (
        "joint names twice",
        with_joint("tool0", "x", "elbow_joint"),
        "two joints named 'elbow_joint'",
    ),
    (
        "link names twice",
        UR5.replace("</robot>", '<link name="tool0"/></robot>'),
        "two links named 'tool0'",
    ),
    (
        "unknown joint type",
        UR5.replace('name="elbow_joint" type="revolute"', 'name="elbow_joint" type="hinge"'),
        "joint 'elbow_joint' has type 'hinge'",
    ),
    ("DTD with entities", BILLION_LAUGHS, "has a DTD"),
    ("not XML", UR5[:500], "not well-formed"),
    ("negative mass", forearm(mass="-3"), "link 'forearm_link': mass -3 kg is not physical"),
    ("NaN mass", NAN_MASS, "link 'forearm_link': the mass must be a finite number, got 'nan'"),
    ("huge mass", forearm(mass="1e300"), "link 'forearm_link': mass 1e300 kg is not physical"),
    ("zero mass with inertia", forearm(mass="0"), "link 'forearm_link': mass 0 kg"),
    (
        "NaN inertia",
        forearm(inertia=inertia("nan", "0.05", "0.004")),
        "link 'forearm_link': inertia ixx must be a finite number",
    ),
    (
        "inertia not positive semidefinite",
        forearm(inertia=inertia("0.05", "0.05", "0.004", ixy="0.06")),
        "link 'forearm_link': the inertia is not positive semidefinite",
    ),
    (
        "triangle inequality",
        forearm(inertia=inertia("0.01", "0.01", "0.05")),
        "link 'forearm_link': the principal moments .* break the triangle inequality",
    ),
    (
        "NaN inertial origin",
        UR5.replace(FOREARM_MASS + ORIGIN, FOREARM_MASS + '<origin xyz="0 nan 0.25"/>'),
        "inertial origin's xyz must be 3 finite numbers",
    ),
]


@pytest.mark.parametrize(
    ("xml", "fragment"), [b[1:] for b in BAD_URDFS], ids=[b[0] for b in BAD_URDFS]
)
def test_a_bad_urdf_is_refused_with_what_and_where(xml: str, fragment: str) -> None:
    with pytest.raises(UrdfInputError, match=fragment):
        check_urdf(xml)


def ur5_settings() -> dict[str, object]:
    return {
        "balanced_joints": ["shoulder_lift_joint", "elbow_joint"],
        "counterweights": [
            Counterweight("upper_arm_link", (0, 0, 0), (0, 0, -1), (0.0, 0.3), (0.0, 30.0), "ua")
        ],
        "lower_deg": [-180.0, -180.0],
        "upper_deg": [0.0, 180.0],
        "step_deg": 30.0,
    }


@pytest.mark.parametrize(
    ("xml", "fragment"),
    [(LOOP, "form a loop"), (SECOND_PARENT, "2 parents"), (NAN_MASS, "finite number")],
    ids=["loop", "second parent", "nan mass"],
)
def test_the_model_refuses_what_crashed_or_fooled_pinocchio(xml: str, fragment: str) -> None:
    with pytest.raises(UrdfInputError, match=fragment):
        UrdfModel(description=xml, **ur5_settings())  # type: ignore[arg-type]
    assert UrdfModel(description=UR5, **ur5_settings()).n_objectives == 2  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ["ur5_robot.urdf", "panda.urdf", "ur10_robot.urdf", "kinova.urdf"])
def test_real_arms_pass_the_check(name: str) -> None:
    """Massless frames (mass 0, zero inertia) and point masses (zero inertia) are physical."""
    tree = check_urdf(read_urdf_file(str(example_robot_urdf(name))))
    assert tree.joint_types


def test_a_fifo_is_refused_at_once_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "arm.urdf"
    os.mkfifo(fifo)
    outcome: list[BaseException | None] = []

    def read() -> None:
        try:
            read_urdf_file(str(fifo))
            outcome.append(None)
        except BaseException as exc:
            outcome.append(exc)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    reader.join(timeout=30.0)
    if reader.is_alive():  # unblock the reader: open the FIFO's other end
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        pytest.fail("reading a FIFO blocked")
    assert isinstance(outcome[0], UrdfInputError) and "is a FIFO" in str(outcome[0])


@pytest.mark.parametrize(("path", "kind"), [("/dev/zero", "a device"), ("/", "a directory")])
def test_a_device_or_a_directory_is_refused(path: str, kind: str) -> None:
    with pytest.raises(UrdfInputError, match=f"is {kind}; give a regular file"):
        read_urdf(path, None)


def test_a_file_above_the_size_limit_is_refused_and_one_at_it_read(tmp_path: Path) -> None:
    path = tmp_path / "ur5.urdf"
    path.write_text(UR5)
    size = len(UR5.encode())
    assert read_urdf(str(path), None, max_bytes=size) == UR5
    with pytest.raises(UrdfInputError, match=f"has {size} bytes, above the limit of {size - 1}"):
        read_urdf(str(path), None, max_bytes=size - 1)
    with pytest.raises(UrdfInputError, match=f"above the limit of {size - 1}"):
        read_urdf(None, UR5, max_bytes=size - 1)
    assert read_urdf(None, UR5, max_bytes=size) == UR5
    with pytest.raises(UrdfInputError, match="does not exist"):
        read_urdf(str(tmp_path / "none.urdf"), None)
    path.write_bytes(b"<robot name='\xff'/>")
    with pytest.raises(UrdfInputError, match="not UTF-8"):
        read_urdf(str(path), None)


def test_the_default_limit_is_above_every_urdf_of_example_robot_data() -> None:
    files = [f for f in metadata.files("example-robot-data") or () if f.name.endswith(".urdf")]
    largest = max(Path(str(f.locate())).stat().st_size for f in files)
    assert largest < DEFAULT_MAX_FILE_BYTES
    assert largest > 100_000  # the real files were found


def test_the_size_limit_is_a_setting_of_the_model() -> None:
    with pytest.raises(UrdfInputError, match="above the limit of 1000"):
        UrdfModel(description=UR5, max_file_bytes=1000, **ur5_settings())  # type: ignore[arg-type]
    assert issubclass(UrdfInputError, ModelInputError)
