"""Inputs of the ``urdf`` model: counterweights, numbers, flat (ROS-style) parameters.

No ROS: ``settings_from_parameters`` takes the flat ``urdf.*`` names of a params file.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from balancing_ros.models.urdf_spring_inputs import springs_from_parameters
from balancing_ros.models.urdf_values import (
    UrdfInputError,
    number,
    numbers,
    pair,
    positive_number,
    triple,
    vector,
)

__all__ = [
    "Counterweight",
    "UrdfInputError",
    "number",
    "numbers",
    "pair",
    "positive_number",
    "settings_from_parameters",
    "triple",
    "vector",
]


@dataclass(frozen=True)
class Counterweight:
    """A point mass on ``link`` at origin + s * direction (link frame, m), s and mass bounded.

    position_bounds: (min, max) of s in m; mass_bounds: (min, max) in kg, min >= 0. The
    direction is normalised, so s is a distance in m.
    """

    link: str
    origin: tuple[float, float, float]
    direction: tuple[float, float, float]
    position_bounds: tuple[float, float]
    mass_bounds: tuple[float, float]
    name: str = ""


def settings_from_parameters(params: Mapping[str, Any]) -> dict[str, Any]:
    """``UrdfModel`` keyword arguments from flat parameters (the ROS ``urdf.*`` names, unprefixed).

    Counterweight c is given by the c-th entry of ``counterweight_links`` (and of
    ``counterweight_names``, optional) and entries 3c..3c+2 of ``counterweight_origins`` and
    ``counterweight_directions``, 2c..2c+1 of ``counterweight_position_bounds`` and
    ``counterweight_mass_bounds``; the ``spring_*`` lists give ``springs``
    (``urdf_spring_inputs.springs_from_parameters``); ``held_joints`` pairs with
    ``held_positions``. Other keys are
    passed on unchanged; empty lists mean "not given".
    """
    rest: dict[str, Any] = dict(params)
    rest["springs"] = springs_from_parameters(rest)
    links = list(rest.pop("counterweight_links", None) or [])
    names = list(rest.pop("counterweight_names", None) or [])
    flat = {
        key: numbers(key, rest.pop(f"counterweight_{key}", None) or [])
        for key in ("origins", "directions", "position_bounds", "mass_bounds")
    }
    if names and len(names) != len(links):
        raise UrdfInputError(
            f"counterweight_names has {len(names)} entries for {len(links)} counterweight_links"
        )
    widths = {"origins": 3, "directions": 3, "position_bounds": 2, "mass_bounds": 2}
    for key, width in widths.items():
        if len(flat[key]) != width * len(links):
            raise UrdfInputError(
                f"counterweight_{key} needs {width} numbers per counterweight "
                f"({width * len(links)} for {len(links)}), got {len(flat[key])}"
            )
    rest["counterweights"] = [
        Counterweight(
            link=str(link),
            origin=triple(flat["origins"][3 * c : 3 * c + 3]),
            direction=triple(flat["directions"][3 * c : 3 * c + 3]),
            position_bounds=pair(flat["position_bounds"][2 * c : 2 * c + 2]),
            mass_bounds=pair(flat["mass_bounds"][2 * c : 2 * c + 2]),
            name=str(names[c]) if names else "",
        )
        for c, link in enumerate(links)
    ]
    joints = list(rest.pop("held_joints", None) or [])
    positions = numbers("held_positions", rest.pop("held_positions", None) or [])
    if len(joints) != len(positions):
        raise UrdfInputError(
            f"held_joints has {len(joints)} entries, held_positions {len(positions)}"
        )
    rest["held"] = dict(zip(joints, positions, strict=True))
    for key in ("lower_deg", "upper_deg", "max_speed", "max_acceleration"):
        if key in rest and not rest[key]:
            rest[key] = None
    return rest
