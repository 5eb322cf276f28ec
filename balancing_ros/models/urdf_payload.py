"""A payload anywhere in a range of masses: the worst case is at one of its two ends.

Every load of the ``urdf`` model (torques, joint forces, at every point) is affine in the
payload mass, so |load| is convex in it and its max over [min, max] is at min or max, exactly.
A model with a range evaluates the arm at both ends and keeps, per design, objective and load,
the larger magnitude.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from balancing_ros.models.base import Evaluation
from balancing_ros.models.urdf_values import UrdfInputError, vector

if TYPE_CHECKING:
    from balancing_ros.models.urdf import UrdfModel


def checked_range(
    values: Sequence[float] | None, payload_mass: float
) -> tuple[float, float] | None:
    """(min, max) in kg from ``payload_mass_range`` (None or empty: no range), or
    UrdfInputError; a range and a payload_mass other than 0 are refused together."""
    if values is None or (isinstance(values, list | tuple) and len(values) == 0):
        return None
    low, high = vector("payload_mass_range", values, 2)
    if low < 0 or low > high:
        raise UrdfInputError(
            f"payload_mass_range must be [min, max] with 0 <= min <= max kg, got [{low}, {high}]"
        )
    if payload_mass != 0:
        raise UrdfInputError(
            f"payload_mass {payload_mass} kg and payload_mass_range [{low}, {high}] are both "
            "set: give one of them (payload_mass 0 with a range)"
        )
    return (float(low), float(high))


class PayloadEnds:
    """The arm at the two ends of its payload range: light (min) and heavy (max) models."""

    def __init__(self, light: UrdfModel, heavy: UrdfModel) -> None:
        self.light, self.heavy = light, heavy

    def evaluate(self, designs: np.ndarray, return_loads: bool) -> Evaluation:
        """The worst of the two ends: objectives and violations elementwise max, each load the
        one of larger magnitude (so the objectives stay the max |load| over the points)."""
        light = self.light.evaluate_validated(designs, return_loads)
        heavy = self.heavy.evaluate_validated(designs, return_loads)
        loads = None
        if light.loads is not None and heavy.loads is not None:
            loads = np.where(np.abs(heavy.loads) > np.abs(light.loads), heavy.loads, light.loads)
        return Evaluation(
            np.maximum(light.objectives, heavy.objectives),
            np.maximum(light.violations, heavy.violations),
            loads,
        )
