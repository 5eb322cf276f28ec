"""Inputs of the ``urdf`` model: counterweights, numbers, flat (ROS-style) parameters.

No ROS: ``settings_from_parameters`` takes the flat ``urdf.*`` names of a params file.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from balancing_ros.models.base import ModelInputError


class UrdfInputError(ModelInputError):
    """A URDF or a setting of the ``urdf`` model that cannot be used (says what and where)."""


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
    from balancing_ros.models.urdf_spring_inputs import springs_from_parameters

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


def triple(values: Any) -> tuple[float, float, float]:
    """Three values as a tuple of floats."""
    a, b, c = values
    return (float(a), float(b), float(c))


def pair(values: Any) -> tuple[float, float]:
    """Two values as a tuple of floats."""
    a, b = values
    return (float(a), float(b))


def numbers(name: str, values: Any) -> list[float]:
    """values as a list of finite floats, or UrdfInputError naming ``name``."""
    try:
        out = [float(v) for v in values]
    except (TypeError, ValueError):
        raise UrdfInputError(f"{name} must be a list of numbers, got {values!r}") from None
    if not all(math.isfinite(v) for v in out):
        raise UrdfInputError(f"{name} must be finite, got {out}")
    return out


def vector(name: str, values: object, length: int) -> np.ndarray:
    """values as a float array of shape (length,), or UrdfInputError naming ``name``."""
    out = np.array(numbers(name, values))
    if out.shape != (length,):
        raise UrdfInputError(f"{name} must be {length} numbers, got {len(out)}")
    return out


def number(name: str, value: object) -> float:
    """value as a finite float, or UrdfInputError naming ``name``."""
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise UrdfInputError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise UrdfInputError(f"{name} must be finite, got {value!r}")
    return out


def positive_number(name: str, value: object) -> float:
    """value as a finite float > 0, or UrdfInputError naming ``name``."""
    out = number(name, value)
    if out <= 0:
        raise UrdfInputError(f"{name} must be a finite positive number, got {value!r}")
    return out
