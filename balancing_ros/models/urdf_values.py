"""Numbers and the error of the ``urdf`` model's inputs (no Pinocchio, no ROS)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from balancing_ros.models.base import ModelInputError


class UrdfInputError(ModelInputError):
    """A URDF or a setting of the ``urdf`` model that cannot be used (says what and where)."""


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
