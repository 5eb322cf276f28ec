"""Springs of the ``urdf`` model: the record, its checks, and the flat ``urdf.spring_*`` lists.

No Pinocchio, no ROS. The link names and the relative motion of a spring's two bodies are
checked by the model, which knows the URDF (``urdf_springs.SpringSet``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from balancing_ros.models.urdf_values import UrdfInputError, numbers, pair, triple, vector

QUANTITIES = ("stiffness", "free_length", "initial_tension", "end_a", "end_b")
"""A spring's quantities in the order its design variables take them."""

UNITS = {"stiffness": "N/m", "free_length": "m", "initial_tension": "N", "end_a": "m", "end_b": "m"}

_MIN_DIRECTION = 1e-9


@dataclass(frozen=True)
class Spring:
    """An extension spring from a point on ``link_a`` to a point on ``link_b``.

    End X (a or b) is at origin_x + s_x direction_x in link X's frame (m; the direction is
    normalised by the model), s_x within position_bounds_x (m). stiffness_bounds: k, N/m, >= 0;
    free_length_bounds: l0, m, >= 0 (0: zero free length); initial_tension_bounds: F0, N, >= 0.
    A quantity whose two bounds are equal is fixed, otherwise a design variable.
    length_limits: (L_min, L_max), m, over the whole grid, or None; max_force: F_max, N, or
    None. The URDF's root link is the fixed base.
    """

    link_a: str
    link_b: str
    stiffness_bounds: tuple[float, float]
    origin_a: tuple[float, float, float] = (0.0, 0.0, 0.0)
    direction_a: tuple[float, float, float] = (1.0, 0.0, 0.0)
    position_bounds_a: tuple[float, float] = (0.0, 0.0)
    origin_b: tuple[float, float, float] = (0.0, 0.0, 0.0)
    direction_b: tuple[float, float, float] = (1.0, 0.0, 0.0)
    position_bounds_b: tuple[float, float] = (0.0, 0.0)
    free_length_bounds: tuple[float, float] = (0.0, 0.0)
    initial_tension_bounds: tuple[float, float] = (0.0, 0.0)
    length_limits: tuple[float, float] | None = None
    max_force: float | None = None
    name: str = ""

    def bounds(self, quantity: str) -> tuple[float, float]:
        """(min, max) of one of ``QUANTITIES``."""
        field = {"end_a": "position_bounds_a", "end_b": "position_bounds_b"}.get(
            quantity, f"{quantity}_bounds"
        )
        return getattr(self, field)

    def free(self) -> tuple[str, ...]:
        """The quantities that are design variables (bounds not equal), in variable order."""
        return tuple(q for q in QUANTITIES if self.bounds(q)[0] != self.bounds(q)[1])


def _bounds(
    name: str, what: str, unit: str, values: object, low: float | None
) -> tuple[float, float]:
    lo, hi = vector(f"spring {name!r} {what}", values, 2)
    if lo > hi:
        raise UrdfInputError(
            f"spring {name!r}: {what} upside down, min {lo} {unit} > max {hi} {unit}"
        )
    if low is not None and lo < low:
        raise UrdfInputError(f"spring {name!r}: {what} must be >= {low} {unit}, got min {lo}")
    return (float(lo), float(hi))


def _direction(name: str, end: str, values: object) -> tuple[float, float, float]:
    direction = vector(f"spring {name!r} direction_{end}", values, 3)
    length = float(np.linalg.norm(direction))
    if length < _MIN_DIRECTION:
        raise UrdfInputError(f"spring {name!r}: the direction of end {end}'s line has zero length")
    return triple(direction / length)


def checked_spring(spring: object, index: int) -> Spring:
    """The spring with its numbers checked and its name and directions normalised, or
    UrdfInputError saying what is wrong (the links are checked against the URDF elsewhere)."""
    if not isinstance(spring, Spring):
        raise UrdfInputError(f"spring {index} must be a Spring, got {spring!r}")
    name = str(spring.name) or f"s{index + 1}"
    for end in ("a", "b"):
        link = getattr(spring, f"link_{end}")
        if not isinstance(link, str) or not link:
            raise UrdfInputError(f"spring {name!r}: link_{end} must be a link name, got {link!r}")
    limits = spring.length_limits
    if limits is not None:
        limits = _bounds(name, "length_limits", "m", limits, 0.0)
    max_force = spring.max_force
    if max_force is not None:
        max_force = vector(f"spring {name!r} max_force", [max_force], 1)[0]
        if max_force < 0:
            raise UrdfInputError(f"spring {name!r}: max_force must be >= 0 N, got {max_force}")
        max_force = float(max_force) if max_force > 0 else None
    return Spring(
        link_a=spring.link_a,
        link_b=spring.link_b,
        stiffness_bounds=_bounds(name, "stiffness_bounds", "N/m", spring.stiffness_bounds, 0.0),
        origin_a=triple(vector(f"spring {name!r} origin_a", spring.origin_a, 3)),
        direction_a=_direction(name, "a", spring.direction_a),
        position_bounds_a=_bounds(name, "position_bounds_a", "m", spring.position_bounds_a, None),
        origin_b=triple(vector(f"spring {name!r} origin_b", spring.origin_b, 3)),
        direction_b=_direction(name, "b", spring.direction_b),
        position_bounds_b=_bounds(name, "position_bounds_b", "m", spring.position_bounds_b, None),
        free_length_bounds=_bounds(name, "free_length_bounds", "m", spring.free_length_bounds, 0.0),
        initial_tension_bounds=_bounds(
            name, "initial_tension_bounds", "N", spring.initial_tension_bounds, 0.0
        ),
        length_limits=limits,
        max_force=max_force,
        name=name,
    )


def checked_springs(springs: object) -> tuple[Spring, ...]:
    """Every spring checked (``checked_spring``), names unique."""
    if not isinstance(springs, list | tuple):
        raise UrdfInputError(f"springs has the wrong type: {springs!r}")
    out = tuple(checked_spring(s, i) for i, s in enumerate(springs))
    names = [s.name for s in out]
    if len(set(names)) != len(names):
        raise UrdfInputError(f"spring names must differ, got {names}")
    return out


# --- flat parameters ------------------------------------------------------------------------

_WIDTHS = {
    "origins_a": 3,
    "directions_a": 3,
    "position_bounds_a": 2,
    "origins_b": 3,
    "directions_b": 3,
    "position_bounds_b": 2,
    "stiffness_bounds": 2,
    "free_length_bounds": 2,
    "initial_tension_bounds": 2,
    "length_limits": 2,
    "max_force": 1,
}
"""Numbers per spring of each ``spring_<key>`` list."""

FLAT_KEYS = ("names", "links_a", "links_b", *_WIDTHS)
"""The ``spring_<key>`` settings."""


def springs_from_parameters(params: dict[str, Any]) -> list[Spring]:
    """The springs of the flat ``spring_*`` lists, popped from params (one entry, or 2 or 3
    numbers, per spring; the count is that of ``spring_links_a``; an empty list: its default,
    except ``spring_links_b`` and ``spring_stiffness_bounds``, which every spring needs)."""
    lists = {key: params.pop(f"spring_{key}", None) or [] for key in FLAT_KEYS}
    links_a, links_b = list(lists["links_a"]), list(lists["links_b"])
    n = len(links_a)
    for key in ("names", "links_b"):
        if (lists[key] or key == "links_b") and len(lists[key]) != n:
            raise UrdfInputError(
                f"spring_{key} has {len(lists[key])} entries for {n} spring_links_a"
            )
    flat = {key: numbers(f"spring_{key}", lists[key]) for key in _WIDTHS}
    for key, width in _WIDTHS.items():
        required = key == "stiffness_bounds"
        if (flat[key] or required) and len(flat[key]) != width * n:
            raise UrdfInputError(
                f"spring_{key} needs {width} number{'s' if width > 1 else ''} per spring "
                f"({width * n} for {n}), got {len(flat[key])}"
            )

    def part(key: str, i: int) -> list[float] | None:
        width = _WIDTHS[key]
        return flat[key][width * i : width * i + width] if flat[key] else None

    springs = []
    for i in range(n):
        given: dict[str, Any] = {}
        for key in ("origins_a", "directions_a", "origins_b", "directions_b"):
            if (values := part(key, i)) is not None:
                given[key.replace("origins", "origin").replace("directions", "direction")] = triple(
                    values
                )
        for key in ("position_bounds_a", "position_bounds_b", "free_length_bounds"):
            if (values := part(key, i)) is not None:
                given[key] = pair(values)
        if (values := part("initial_tension_bounds", i)) is not None:
            given["initial_tension_bounds"] = pair(values)
        if (values := part("length_limits", i)) is not None:
            given["length_limits"] = pair(values)
        if (values := part("max_force", i)) is not None:
            given["max_force"] = values[0]
        springs.append(
            Spring(
                link_a=str(links_a[i]),
                link_b=str(links_b[i]),
                stiffness_bounds=pair(flat["stiffness_bounds"][2 * i : 2 * i + 2]),
                name=str(lists["names"][i]) if lists["names"] else "",
                **given,
            )
        )
    return springs


def spring_record(spring: Spring) -> dict[str, object]:
    """A checked spring as JSON values (for the fingerprint)."""

    def numbers_of(values: Sequence[float] | None) -> list[float] | None:
        return None if values is None else [float(v) for v in values]

    return {
        "name": spring.name,
        "link_a": spring.link_a,
        "origin_a": numbers_of(spring.origin_a),
        "direction_a": numbers_of(spring.direction_a),
        "position_bounds_a": numbers_of(spring.position_bounds_a),
        "link_b": spring.link_b,
        "origin_b": numbers_of(spring.origin_b),
        "direction_b": numbers_of(spring.direction_b),
        "position_bounds_b": numbers_of(spring.position_bounds_b),
        "stiffness_bounds": numbers_of(spring.stiffness_bounds),
        "free_length_bounds": numbers_of(spring.free_length_bounds),
        "initial_tension_bounds": numbers_of(spring.initial_tension_bounds),
        "length_limits": numbers_of(spring.length_limits),
        "max_force": None if spring.max_force is None else float(spring.max_force),
    }
