"""The ``puma560`` model as a ``urdf`` model on config/puma560_two_link.urdf (no ROS).

The URDF holds the arm of eq. 8 (link masses, lengths, centres of mass and inertias); the
payload m3, gravity, joint limits, speeds and accelerations are the ``urdf`` model's settings, so
any of those may differ from the paper's. The design variables map one to one, as in
config/urdf_puma560.yaml: x1, x2 are the positions of counterweights ``x1x3`` (link 1) and
``x2x4`` (link 2) behind their joints, x3, x4 their masses.
"""

from __future__ import annotations

import os
import sys
from dataclasses import fields
from pathlib import Path
from typing import TYPE_CHECKING

from balancing_ros.models.base import ModelInputError
from balancing_ros.models.urdf import Counterweight, UrdfModel

if TYPE_CHECKING:
    from balancing_ros.models.puma560 import PUMA560Model

URDF_NAME = "puma560_two_link.urdf"
IN_FILE = ("m1", "m2", "l1", "l2", "e1", "e2", "j1", "j2")
"""Fixed parameters the URDF file holds (the others are settings of the urdf model)."""


def urdf_file() -> Path:
    """config/puma560_two_link.urdf, installed (share/balancing_ros/config) or in the sources."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    candidates = [Path(p) / "share" / "balancing_ros" / "config" / URDF_NAME for p in prefixes]
    candidates.append(Path(sys.prefix) / "share" / "balancing_ros" / "config" / URDF_NAME)
    candidates.append(Path(__file__).resolve().parents[2] / "config" / URDF_NAME)
    for path in candidates:
        if path.is_file():
            return path
    raise ModelInputError(f"{URDF_NAME} not found (searched {', '.join(map(str, candidates))})")


def urdf_model(model: PUMA560Model) -> UrdfModel:
    """The ``urdf`` model with the same designs, grid, profile and loads as ``model``.

    Raises ModelInputError for the "koski1990" variant (not rigid-body physics: no URDF gives
    it) and for fixed parameters the URDF file does not hold (``IN_FILE``).
    """
    if model.variant != "exact":
        raise ModelInputError(
            f"the {model.variant!r} variant is not rigid-body physics: no URDF reproduces its "
            "loads (use variant 'exact')"
        )
    p = model.params
    paper = type(p)()  # the paper's arm: the defaults
    differ = [
        f.name
        for f in fields(p)
        if f.name in IN_FILE and getattr(p, f.name) != getattr(paper, f.name)
    ]
    if differ:
        raise ModelInputError(
            f"{URDF_NAME} holds the arm of eq. 8; this model's {', '.join(differ)} differ from "
            "it, so the URDF would not give its loads"
        )
    lower, upper = model.lower_bounds, model.upper_bounds
    return UrdfModel(
        file=str(urdf_file()),
        balanced_joints=["joint1", "joint2"],
        counterweights=[
            Counterweight(
                "link1",
                (0.0, 0.0, 0.0),
                (-1.0, 0.0, 0.0),
                (lower[0], upper[0]),
                (lower[2], upper[2]),
                "x1x3",
            ),
            Counterweight(
                "link2",
                (0.0, 0.0, 0.0),
                (-1.0, 0.0, 0.0),
                (lower[1], upper[1]),
                (lower[3], upper[3]),
                "x2x4",
            ),
        ],
        payload_mass=p.m3,
        payload_frame="tool0",
        step_deg=model.step_deg,
        lower_deg=[p.theta1_min_deg, p.theta2_min_deg],
        upper_deg=[p.theta1_max_deg, p.theta2_max_deg],
        max_speed=[p.dq1_max, p.dq2_max],
        max_acceleration=[p.ddq1_max, p.ddq2_max],
        profile=model.profile,
        reaction_forces=True,
        gravity=[0.0, 0.0, -p.g],
    )
