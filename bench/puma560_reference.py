"""The PUMA-560 objectives as computed before the pruned maxima: the closed-form max over
theta1 with the exact support (one atan2) at every (theta2, state) column. Kept as the speed
reference of bench/puma560_speed.py; equal to the model's objectives to rounding."""

from __future__ import annotations

import numpy as np

from balancing_ros.models.puma560 import PUMA560Model, design_quantities, load_basis


def _grid_support(vx: np.ndarray, vy: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Max over the grid angles of vx cos a + vy sin a (nearest grid angle to atan2(vy, vx))."""
    cos, sin = np.cos(angles), np.sin(angles)
    best = np.maximum(vx * cos[0] + vy * sin[0], vx * cos[-1] + vy * sin[-1])
    n = len(angles)
    if n < 3:
        return best
    lower = np.mod(angles[0] + np.pi, 2 * np.pi) - np.pi
    index = np.arctan2(vy, vx)
    index -= lower
    np.add(index, 2 * np.pi, out=index, where=index < 0)
    index *= (n - 2) / (angles[-2] - angles[0])
    np.rint(index, out=index)
    np.fmin(index, n - 1, out=index)
    k = index.astype(np.intp)
    return np.maximum(best, vx * cos[k] + vy * sin[k], out=best)


class ReferenceObjectives:
    """objectives(designs (n, 4)) -> (n, 4) of a model, the previous way, in chunks of 925."""

    def __init__(self, model: PUMA560Model) -> None:
        self.model = model
        theta2, states = np.radians(model.theta2_deg), model.reduced_states
        zero, quarter = np.zeros_like(theta2), np.full_like(theta2, np.pi / 2)
        rest = np.zeros((len(theta2), 2))
        g_c = load_basis(zero, theta2, rest, rest, model.params)[:, :2]
        g_s = load_basis(quarter, theta2, rest, rest, model.params)[:, :2]
        self.gravity = np.stack([g_c[:, 0], g_s[:, 0], g_c[:, 1], g_s[:, 1]]).transpose(0, 2, 1)
        t2 = np.repeat(theta2, len(states))
        st = np.tile(states, (len(theta2), 1))
        rest = np.zeros_like(st[:, :2])
        inertial = load_basis(0 * t2, t2, st[:, :2], st[:, 2:], model.params) - load_basis(
            0 * t2, t2, rest, rest, model.params
        )
        self.inertial = inertial.transpose(1, 2, 0).copy()
        self.theta1 = np.radians(model.theta1_deg)

    def __call__(self, designs: np.ndarray) -> np.ndarray:
        q = design_quantities(np.asarray(designs, dtype=np.float64), self.model.params,
                              self.model.variant)  # fmt: skip
        return np.concatenate([self._objectives(q[i : i + 925]) for i in range(0, len(q), 925)])

    def _objectives(self, q: np.ndarray) -> np.ndarray:
        n, n2 = len(q), len(self.model.theta2_deg)
        gravity = [q @ basis for basis in self.gravity]
        inertial = [q @ basis for basis in self.inertial]
        out = np.empty((n, 4))
        for j in range(2):
            torque = inertial[j].reshape(n, n2, -1)
            g_c, g_s = gravity[2 * j], gravity[2 * j + 1]
            high = torque.max(axis=2) + _grid_support(g_c, g_s, self.theta1)
            low = -torque.min(axis=2) + _grid_support(-g_c, -g_s, self.theta1)
            out[:, j] = np.maximum(high, low).max(axis=1)
        for j, mass in enumerate((q[:, 2] + q[:, 5], q[:, 5])):
            hu, hn = inertial[2 + 2 * j], inertial[3 + 2 * j]
            weight = self.model.params.g * mass[:, None]
            squared = 2 * _grid_support(weight * hn, weight * hu, self.theta1)
            squared += hu**2 + hn**2 + weight**2
            out[:, 2 + j] = np.sqrt(np.maximum(squared.max(axis=1), 0.0))
        return out
