"""The balanced arm against the unbalanced one over a run's grid and profile (no ROS).

"Before" is the arm without the design's balancing: the same model at the design with every
mass, stiffness and initial tension set to zero (``unbalanced_design``); "after" is the design.
The worst configuration is the grid point and state where the design's largest |torque| over
the balanced joints occurs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from balancing_ros.export.balanced_urdf import BalancedDescription, SpringEnds
from balancing_ros.models.urdf import UrdfModel
from balancing_ros.models.urdf_check import parse_without_dtd

ZEROED = ("_mass", "_stiffness", "_initial_tension")
"""Design variables that ``unbalanced_design`` sets to zero (by the end of their names)."""


def unbalanced_design(model: UrdfModel, design: np.ndarray) -> np.ndarray:
    """The design with no balancing: its masses, stiffnesses and initial tensions zero."""
    out = np.array(design, dtype=np.float64)
    for k, name in enumerate(model.variable_names):
        if name.endswith(ZEROED):
            out[k] = 0.0
    return out


def effort_limits(urdf: str) -> dict[str, float]:
    """Each joint's ``<limit effort>`` (N m or N) of a URDF text (joints without one left out)."""
    out = {}
    for joint in parse_without_dtd(urdf).iter("joint"):
        limit = joint.find("limit")
        if limit is not None and limit.get("effort") is not None:
            out[str(joint.get("name"))] = float(str(limit.get("effort")))
    return out


@dataclass(frozen=True)
class JointTorques:
    """One balanced joint over the grid: its angle (deg) and torque (N m) per load row, before
    and after, their max |torque|, the reduction (%) and the URDF's effort limit (N m, NaN
    without one) with the fraction of it the balanced arm needs."""

    joint: str
    angles_deg: np.ndarray
    before: np.ndarray
    after: np.ndarray
    effort_limit: float

    @property
    def max_before(self) -> float:
        return float(np.max(np.abs(self.before)))

    @property
    def max_after(self) -> float:
        return float(np.max(np.abs(self.after)))

    @property
    def reduction_percent(self) -> float:
        before = self.max_before
        return 100.0 * (before - self.max_after) / before if before > 0 else math.nan

    @property
    def effort_fraction(self) -> float:
        """max |torque| after / effort limit (NaN without a limit)."""
        limit = self.effort_limit
        return self.max_after / limit if limit > 0 else math.nan


def joint_torques(model: UrdfModel, design: np.ndarray) -> list[JointTorques]:
    """Per balanced joint the torques before and after over every load row of the model."""
    x = np.vstack([unbalanced_design(model, design), design])
    loads = model.evaluate(x, return_loads=True).loads
    assert loads is not None  # asked for
    points, limits = model.points, effort_limits(model.description)
    return [
        JointTorques(
            joint,
            points[:, k].copy(),
            loads[0, :, k].copy(),
            loads[1, :, k].copy(),
            limits.get(joint, math.nan),
        )
        for k, joint in enumerate(model.balanced_joints)
    ]


@dataclass(frozen=True)
class WorstConfiguration:
    """Where the design's largest |torque| occurs: the joints (balanced, then held), their
    positions (rad or m) and rates (rad/s), and the balanced joints' torques (N m) of the
    balanced and the unbalanced arm there (NaN for the held joints: not computed)."""

    names: tuple[str, ...]
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    balanced: np.ndarray
    unbalanced: np.ndarray
    point: int

    def angles(self) -> dict[str, float]:
        return dict(zip(self.names, (float(v) for v in self.positions), strict=True))


_TIE = 1e-9  # relative


def worst_configuration(model: UrdfModel, design: np.ndarray) -> WorstConfiguration:
    """The load row of the design's largest |torque| over the balanced joints, with the
    unbalanced arm's torques at the same row."""
    n_b = len(model.balanced_joints)
    after = model.balanced_torques(np.asarray(design, dtype=np.float64))
    worst = np.abs(after[:, 0])
    for column in range(1, n_b):  # a column at a time: numpy reduces a short last axis slowly
        np.maximum(worst, np.abs(after[:, column]), out=worst)
    # the first row within _TIE of the largest: rows that tie (a symmetric arm's mirrored
    # configurations) differ by rounding alone, which must not decide which one is shown
    point = int(np.argmax(worst >= worst.max() * (1.0 - _TIE)))
    row = model.point(point)
    angles, rates, accelerations = row[None, :n_b], row[None, n_b : 2 * n_b], row[None, 2 * n_b :]
    bare = unbalanced_design(model, np.asarray(design))
    before = model.joint_loads(bare, angles, rates, accelerations)[0, 0, :n_b]
    held = list(model.held)
    nan = np.full(len(held), math.nan)
    return WorstConfiguration(
        names=(*model.balanced_joints, *held),
        positions=np.concatenate([np.radians(row[:n_b]), [model.held[j] for j in held]]),
        velocities=np.concatenate([row[n_b : 2 * n_b], np.zeros(len(held))]),
        accelerations=np.concatenate([row[2 * n_b :], np.zeros(len(held))]),
        balanced=np.concatenate([after[point], nan]),
        unbalanced=np.concatenate([before, nan]),
        point=point,
    )


class BalancedArm:
    """Pinocchio's model of a balanced URDF: frame positions and inertias at configurations."""

    def __init__(self, description: BalancedDescription, gravity: np.ndarray) -> None:
        self.model = pin.buildModelFromXML(description.urdf)
        self.model.gravity = pin.Motion(np.asarray(gravity, dtype=np.float64), np.zeros(3))
        self.data = self.model.createData()

    def configuration(self, joints: dict[str, float]) -> np.ndarray:
        """q of joint name -> position (rad or m); every other joint at 0."""
        q = pin.neutral(self.model)
        for name, value in joints.items():
            j = self.model.getJointId(name)
            start, size = self.model.idx_qs[j], self.model.nqs[j]
            q[start : start + size] = [value] if size == 1 else [math.cos(value), math.sin(value)]
        return q

    def frame_positions(self, joints: dict[str, float], frames: list[str]) -> np.ndarray:
        """(len(frames), 3): each frame's origin in the root frame (m)."""
        pin.framesForwardKinematics(self.model, self.data, self.configuration(joints))
        ids = [self.model.getFrameId(f) for f in frames]
        return np.array([self.data.oMf[i].translation for i in ids]).reshape(-1, 3)

    def joint_inertias(self, joints: dict[str, float], names: tuple[str, ...]) -> np.ndarray:
        """Diagonal of the joint-space mass matrix at the named joints (kg m^2)."""
        mass = pin.crba(self.model, self.data, self.configuration(joints))
        return np.array(
            [mass[i, i] for i in (self.model.idx_vs[self.model.getJointId(n)] for n in names)]
        )


def spring_tensions(
    arm: BalancedArm, springs: list[SpringEnds], model: UrdfModel
) -> list[tuple[float, float]]:
    """Each spring's (min, max) tension (N) over the model's grid points (held joints held)."""
    n_b = len(model.balanced_joints)
    angles = np.unique(model.points[:, :n_b], axis=0)
    lengths = np.empty((len(angles), len(springs)))
    frames = [f for s in springs for f in s.frames]
    for p, row in enumerate(angles):
        joints = dict(zip(model.balanced_joints, np.radians(row), strict=True)) | model.held
        ends = arm.frame_positions(joints, frames).reshape(len(springs), 2, 3)
        lengths[p] = np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
    out = []
    for k, s in enumerate(springs):
        tension = s.tension(lengths[:, k])
        out.append((float(tension.min()), float(tension.max())))
    return out
