"""Joint grids, their size limit, exact maxima over a grid of angles and speed profiles.

Shared by the counterweight models (``puma560``, ``urdf``). No ROS, no Pinocchio.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from balancing_ros.models.base import ModelInputError
from balancing_ros.service.refusals import ErrorCode

PROFILES = ("trapezoidal", "trapezoidal_phases")
"""Speed profiles: every sign of the maxima, or each joint in any phase of its trapezoid."""

ANGLE_TOL = 1e-9
"""Relative tolerance (of a range in degrees) below which a grid step divides the range."""

MAX_GRID_ANGLES = 100_000
"""Most grid angles of one joint."""

MAX_GRID_VALUES = 10_000_000
"""Most grid points times balanced joints of one model: a model above it is refused before
anything is allocated."""


class GridTooLarge(ModelInputError):
    """A grid above ``MAX_GRID_VALUES`` (or one joint above ``MAX_GRID_ANGLES``); ``code`` is
    ``ErrorCode.TOO_LARGE``."""

    code = ErrorCode.TOO_LARGE


def grid_count(lower_deg: float, upper_deg: float, step_deg: float) -> int:
    """Number of angles of ``joint_grid(lower_deg, upper_deg, step_deg)``, computed without
    building the grid; raises ModelInputError for a bad step or range, GridTooLarge above
    ``MAX_GRID_ANGLES``."""
    if not (math.isfinite(step_deg) and step_deg > 0):
        raise ModelInputError(f"step_deg must be a finite positive number, got {step_deg!r}")
    span = upper_deg - lower_deg
    if not (math.isfinite(span) and span >= 0):
        raise ModelInputError(f"joint range [{lower_deg}, {upper_deg}] is empty")
    intervals = math.floor(span / step_deg + ANGLE_TOL)
    if intervals + 1 > MAX_GRID_ANGLES:
        raise GridTooLarge(
            f"step_deg {step_deg} over [{lower_deg}, {upper_deg}] deg gives {intervals + 1} grid "
            f"angles, more than the limit of {MAX_GRID_ANGLES} per joint"
        )
    shorter_last = span - step_deg * intervals > ANGLE_TOL * max(1.0, span)
    return int(intervals) + 1 + int(shorter_last)


def joint_grid(lower_deg: float, upper_deg: float, step_deg: float) -> np.ndarray:
    """Angles lower, lower + step, ... in degrees, with upper always included (the last
    interval is shorter when step does not divide the range)."""
    count = grid_count(lower_deg, upper_deg, step_deg)
    intervals = math.floor((upper_deg - lower_deg) / step_deg + ANGLE_TOL)
    grid = lower_deg + step_deg * np.arange(intervals + 1)
    return np.append(grid, upper_deg) if count > intervals + 1 else grid


def check_grid_size(
    lower_deg: Sequence[float] | np.ndarray,
    upper_deg: Sequence[float] | np.ndarray,
    step_deg: float,
) -> int:
    """The number of grid points of joints with these ranges (deg) at ``step_deg``; raises
    GridTooLarge when points times joints exceed ``MAX_GRID_VALUES`` (nothing is allocated)."""
    counts = [grid_count(lo, hi, step_deg) for lo, hi in zip(lower_deg, upper_deg, strict=True)]
    points = math.prod(counts)
    if points * len(counts) > MAX_GRID_VALUES:
        raise GridTooLarge(
            f"step_deg {step_deg} gives {' x '.join(map(str, counts))} = {points:.3g} grid "
            f"points over {len(counts)} joints, {points * len(counts):.3g} grid values, above "
            f"the limit of {MAX_GRID_VALUES:.3g}; use a larger step_deg or narrower limits"
        )
    return points


def profile_states(profile: str, max_speed: np.ndarray, max_acceleration: np.ndarray) -> np.ndarray:
    """States (dq_1..dq_n, ddq_1..ddq_n) of a profile, (s, 2n), product order over dq_1, ...,
    ddq_n (last fastest), each distinct state once: "trapezoidal" takes every sign of the
    maxima (4^n states), "trapezoidal_phases" each of {-max, 0, max} (9^n); maxima of 0 give
    fewer distinct states (all 0: the one state at rest)."""
    if profile not in PROFILES:
        raise ModelInputError(f"unknown profile {profile!r}; choose one of {', '.join(PROFILES)}")
    levels = (-1.0, 1.0) if profile == "trapezoidal" else (-1.0, 0.0, 1.0)
    signs = np.array(list(itertools.product(levels, repeat=2 * len(max_speed))))
    states = signs * np.concatenate([max_speed, max_acceleration]) + 0.0  # no -0.0
    _, first = np.unique(states, axis=0, return_index=True)
    return states[np.sort(first)]


class Arc:
    """A grid of angles (rad, ascending, span < 2 pi) as unit vectors, for exact support values.

    n: number of angles; cos, sin: (n,); lower, scale: the first angle in [-pi, pi) and the
    number of uniform steps per radian, as the compiled kernels take them.
    """

    def __init__(self, angles: np.ndarray) -> None:
        self.n = len(angles)
        self.cos, self.sin = np.cos(angles), np.sin(angles)
        self.lower = np.mod(angles[0] + np.pi, 2 * np.pi) - np.pi
        self.scale = (self.n - 2) / (angles[-2] - angles[0]) if self.n >= 3 else 0.0

    def support(self, vx: np.ndarray, vy: np.ndarray) -> np.ndarray:
        """Max over the grid angles a of vx cos a + vy sin a (same shape as vx).

        Exact: the max of cos(a - alpha) is at the grid angle nearest to alpha = atan2(vy, vx),
        which is the rounded index on the uniform part of the grid or one of the two ends (the
        last interval may be shorter, and an alpha outside the arc is nearest to an end).
        """
        cos, sin = self.cos, self.sin
        best = np.maximum(vx * cos[0] + vy * sin[0], vx * cos[-1] + vy * sin[-1])
        if self.n < 3:
            return best
        index = np.arctan2(vy, vx)
        index -= self.lower
        np.add(index, 2 * np.pi, out=index, where=index < 0)
        index *= self.scale
        np.rint(index, out=index)
        np.fmin(index, self.n - 1, out=index)  # a NaN direction picks the last angle, stays NaN
        k = index.astype(np.intp)
        nearest = vx * cos[k]
        nearest += vy * sin[k]
        return np.maximum(best, nearest, out=best)


def grid_support(vx: np.ndarray, vy: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Max over the grid ``angles`` (rad, ascending, span < 2 pi) of vx cos a + vy sin a, exact."""
    return Arc(angles).support(vx, vy)
