"""Inputs of the ``urdf`` model: the URDF text, counterweights, flat (ROS-style) parameters.

No ROS: ``settings_from_parameters`` takes the flat ``urdf.*`` names of a params file.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ElementTree
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from balancing_ros.models.base import BalancingModel, ModelInputError
from balancing_ros.models.spec import ModelSpec, Setting, Values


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
    ``counterweight_mass_bounds``; ``held_joints`` pairs with ``held_positions``. Other keys are
    passed on unchanged; empty lists mean "not given".
    """
    rest: dict[str, Any] = dict(params)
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
            origin=_triple(flat["origins"][3 * c : 3 * c + 3]),
            direction=_triple(flat["directions"][3 * c : 3 * c + 3]),
            position_bounds=_pair(flat["position_bounds"][2 * c : 2 * c + 2]),
            mass_bounds=_pair(flat["mass_bounds"][2 * c : 2 * c + 2]),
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


def _triple(values: Any) -> tuple[float, float, float]:
    a, b, c = values
    return (float(a), float(b), float(c))


def _pair(values: Any) -> tuple[float, float]:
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


def read_urdf(file: str | None, description: str | None) -> str:
    """The URDF text from a file path or from the XML itself; exactly one must be given."""
    if bool(file) == bool(description):
        raise UrdfInputError("give exactly one of file (a URDF path) and description (URDF XML)")
    if description:
        return str(description)
    path = Path(str(file))
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UrdfInputError(f"URDF file {str(path)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UrdfInputError(f"URDF file {str(path)!r} cannot be read: {exc}") from None


def urdf_joint_types(xml: str) -> dict[str, str]:
    """Joint name -> URDF joint type; raises UrdfInputError for malformed XML or no <robot>."""
    try:
        root = ElementTree.fromstring(xml)
    except ElementTree.ParseError as exc:
        raise UrdfInputError(f"the URDF is not well-formed XML: {exc}") from None
    if root.tag != "robot":
        raise UrdfInputError(f"the URDF's root element must be <robot>, got <{root.tag}>")
    return {j.get("name", ""): j.get("type", "") for j in root.findall("joint") if j.get("name")}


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


def _ready(values: Values) -> bool:
    """A model can be built once the URDF is given (a file or its text, e.g. from a topic)."""
    return bool(values.get("file")) or bool(values.get("description"))


_SOURCES = ("file", "description", "description_topic")


def _check(values: Values) -> None:
    given = [f"urdf.{key}" for key in _SOURCES if values.get(key)]
    if len(given) > 1:
        raise UrdfInputError(
            f"{' and '.join(given)} are set: give only one of urdf.file, urdf.description and "
            "urdf.description_topic"
        )


def _construct(**kwargs: object) -> BalancingModel:
    from balancing_ros.models.urdf import UrdfModel  # Pinocchio is imported when first needed

    return UrdfModel(**kwargs)  # type: ignore[arg-type]


def _build(case: int, values: Values) -> BalancingModel:
    flat = {k: v for k, v in values.items() if k != "description_topic"}
    for key in ("file", "description"):
        if not flat[key]:
            flat[key] = None
    return _construct(**settings_from_parameters(flat))


def _strings(name: str, description: str) -> Setting:
    return Setting(name, "string_array", [], description)


def _doubles(name: str, description: str, default: list[float] | None = None) -> Setting:
    return Setting(name, "double_array", default or [], description)


SPEC = ModelSpec(
    name="urdf",
    summary="counterweight balancing of any serial arm given as URDF (Pinocchio regressors)",
    construct=_construct,
    build=_build,
    cases=(0,),
    ready=_ready,
    check=_check,
    topic_setting=("description_topic", "description"),
    settings=(
        Setting("file", "string", "", "URDF file path (relative: from the working directory)"),
        Setting("description", "string", "", "URDF XML instead of a file (exactly one of them)"),
        Setting(
            "description_topic",
            "string",
            "",
            "std_msgs/String topic (transient local) whose URDF fills description, e.g. "
            "/robot_description of robot_state_publisher; empty: none",
        ),
        _strings("balanced_joints", "revolute joints to balance, in objective order"),
        _strings("held_joints", "other movable joints given a position (default 0)"),
        _doubles("held_positions", "positions of held_joints, rad or m"),
        _strings("counterweight_names", "one name per counterweight (default cw1, cw2, ...)"),
        _strings("counterweight_links", "the link each counterweight is mounted on"),
        _doubles("counterweight_origins", "3 per counterweight: its line's origin, m, link frame"),
        _doubles("counterweight_directions", "3 per counterweight: its line's direction"),
        _doubles("counterweight_position_bounds", "2 per counterweight: min, max along it, m"),
        _doubles("counterweight_mass_bounds", "2 per counterweight: min >= 0, max mass, kg"),
        Setting("payload_mass", "double", 0.0, "payload point mass at payload_frame, kg", low=0.0),
        Setting("payload_frame", "string", "", "frame of the payload"),
        Setting(
            "step_deg",
            "double",
            20.0,
            "grid step of the balanced joints, degrees",
            low=0.01,
            high=360.0,
        ),
        _doubles("lower_deg", "per balanced joint, degrees (empty: the URDF's limits)"),
        _doubles("upper_deg", "per balanced joint, degrees (empty: the URDF's limits)"),
        _doubles("max_speed", "per balanced joint, rad/s (empty: 0, statics)"),
        _doubles("max_acceleration", "per balanced joint, rad/s^2 (empty: 0, statics)"),
        Setting("profile", "string", "trapezoidal", "'trapezoidal' or 'trapezoidal_phases'"),
        Setting("reaction_forces", "bool", False, "also minimise max |joint force| per joint"),
        _doubles("gravity", "m/s^2 in the URDF's root frame", [0.0, 0.0, -9.81]),
    ),
)
"""The registry's entry: the ``urdf.*`` settings (``docs/urdf_model.md``)."""
