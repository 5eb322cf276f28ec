"""What the optimiser shows of a design (no ROS): the counterweights as spheres and the springs
as lines, in the URDF's root frame at the design's worst configuration, and that configuration.

The spheres are sized by mass at a density (steel by default), as in the balanced URDF; the
positions come from Pinocchio's forward kinematics on the balanced URDF, so they are where the
written file puts them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from balancing_ros.export import STEEL_DENSITY
from balancing_ros.export.balanced_urdf import (
    describe_design,
    design_vector,
    model_springs,
    sphere_radius,
)
from balancing_ros.export.torques import BalancedArm, WorstConfiguration, worst_configuration
from balancing_ros.models import BalancingModel
from balancing_ros.models.urdf import UrdfModel


@dataclass(frozen=True)
class Sphere:
    """A counterweight: its name, centre (m, root frame), radius (m) and mass (kg)."""

    name: str
    centre: np.ndarray
    radius: float
    mass: float


@dataclass(frozen=True)
class SpringLine:
    """A spring: its name and its two ends (m, root frame)."""

    name: str
    end_a: np.ndarray
    end_b: np.ndarray


@dataclass(frozen=True)
class DesignScene:
    """A design at its worst configuration, in the frame ``frame`` (the URDF's root link)."""

    frame: str
    spheres: tuple[Sphere, ...]
    springs: tuple[SpringLine, ...]
    worst: WorstConfiguration


def design_scene(
    model: BalancingModel, urdf_model: UrdfModel, design: object, density: float = STEEL_DENSITY
) -> DesignScene:
    """The scene of one design of ``model`` (``urdf_model``: its ``export_model``)."""
    x = design_vector(model, design)
    description = describe_design(urdf_model, x, density)  # its variables are the model's
    worst = worst_configuration(urdf_model, x)
    arm = BalancedArm(description, urdf_model.gravity)
    joints = worst.angles()
    weights = urdf_model.counterweight_values(x)
    centres = arm.frame_positions(joints, list(description.counterweight_links))
    spheres = tuple(
        Sphere(str(w["name"]), centre, sphere_radius(float(w["mass"]), density), float(w["mass"]))
        for w, centre in zip(weights, centres, strict=True)
    )
    springs = model_springs(urdf_model, x)
    ends = arm.frame_positions(joints, [f for s in springs for f in s.frames]).reshape(-1, 2, 3)
    lines = tuple(
        SpringLine(s.name, pair[0], pair[1]) for s, pair in zip(springs, ends, strict=True)
    )
    return DesignScene(description.root_link, spheres, lines, worst)
