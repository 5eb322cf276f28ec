"""Evaluation of a ``urdf`` model with springs: counterweight loads plus spring loads, every
grid point explicitly (a spring's torque is not a sinusoid of the root angle).

The counterweight part comes from the model's bases: per grid point of the non-root joints
the inertial loads of each state, and the gravity loads Gc cos q + Gs sin q of the root angle
q. A massless spring adds the same load at every state of a grid point, so the max over the
states of |inertial_s + gravity + spring| is max(hi + y, -(lo + y)) with hi, lo the max and
min of the inertial loads over the states (exact: they are affine in the accelerations and
even in the rates, so the model's reduced states hold them). Joint forces and per-point loads
take every state.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from balancing_ros.models.base import Evaluation
from balancing_ros.models.urdf_spring_inputs import Spring
from balancing_ros.models.urdf_springs import SpringSet, configurations

if TYPE_CHECKING:
    from balancing_ros.models.urdf import UrdfModel

_CHUNK_BYTES = 4e6


class SpringLoads:
    """The spring evaluation of one ``UrdfModel`` (built after the model's bases)."""

    def __init__(
        self,
        model: UrdfModel,
        springs: tuple[Spring, ...],
        offset: int,
        state_weights: np.ndarray,
    ) -> None:
        """offset: the springs' first design variable; state_weights: (S, n_terms), the
        weights of the model's inertial terms at each of its states (``urdf.term_weights``)."""
        self.model = model
        self._state_weights = state_weights
        self.n_objectives = len(model._joint_ids) * (2 if model.reaction_forces else 1)
        pin_model = model._model
        self.set = SpringSet(pin_model, springs, model._joint_ids, model.balanced_joints, offset)
        n_b, root = len(model._joint_ids), model._root
        angles = model._root_angles
        rest = np.radians(model.rest_deg)  # (R, n_b - 1)
        grid = np.empty((len(rest), len(angles), n_b))
        grid[:, :, root] = angles[None, :]
        others = [k for k in range(n_b) if k != root]
        grid[:, :, others] = rest[:, None, :]
        self._shape = (len(rest), len(angles))
        qs = configurations(pin_model, model._q_held, model._joint_ids, grid.reshape(-1, n_b))
        self.grid = self.set.kinematics(qs, forces=model.reaction_forces)
        d = model._state_basis.shape[0]
        n_rest, n_states = self._shape[0], len(model.reduced_states)
        states = model._state_basis.reshape(d, model._n_out, n_rest, n_states)
        self._states = np.ascontiguousarray(states[:, :n_b]).reshape(d, -1)
        gravity = model._gravity_basis.reshape(d, 2, model._n_out, n_rest)
        self._gravity = np.ascontiguousarray(gravity[:, :, :n_b]).reshape(d, -1)

    def evaluate(self, designs: np.ndarray, return_loads: bool) -> Evaluation:
        """Objectives, violations (bounds, spring lengths and forces) and, when asked, loads."""
        model = self.model
        n_b, (n_rest, n_angles) = len(model._joint_ids), self._shape
        n_states = len(model.reduced_states)
        per_design = 8 * (n_b * n_rest * (n_states + 2) + (6 + 4 * n_b) * n_rest * n_angles)
        chunk = max(1, int(_CHUNK_BYTES // per_design))
        objectives = np.empty((len(designs), self.n_objectives))
        violations = model.bounds_violation(designs)
        for start in range(0, len(designs), chunk):
            part = slice(start, start + chunk)
            torques, violations[part] = self._torques(designs[part], violations[part])
            objectives[part, :n_b] = torques
        loads = None
        if return_loads or model.reaction_forces:
            per_point = 8 * model.n_points * (model._n_out + self.n_objectives) * 2
            step = max(1, int(_CHUNK_BYTES // per_point))
            blocks = [self.point_loads(designs[i : i + step]) for i in range(0, len(designs), step)]
            all_loads = np.concatenate(blocks)
            if model.reaction_forces:
                objectives[:, n_b:] = np.abs(all_loads[..., n_b:]).max(axis=1)
            loads = all_loads if return_loads else None
        return Evaluation(objectives, violations, loads)

    def _torques(self, designs: np.ndarray, violations: np.ndarray) -> tuple[np.ndarray, ...]:
        """Max |torque| per balanced joint (n, n_b) and the violations with the springs'."""
        model, (n_rest, n_angles) = self.model, self._shape
        n, n_b = len(designs), len(model._joint_ids)
        q = model.design_quantities(designs)
        inertial = (q @ self._states).reshape(n, n_b, n_rest, -1)
        hi, lo = inertial.max(axis=3), inertial.min(axis=3)
        gravity = (q @ self._gravity).reshape(n, 2, n_b, n_rest, 1)
        angles = model._root_angles
        total = gravity[:, 0] * np.cos(angles) + gravity[:, 1] * np.sin(angles)
        torques, _, lengths, tensions = self.set.loads(self.grid, self.set.values(designs))
        total += torques.reshape(n, n_b, n_rest, n_angles)
        upper = (total + hi[..., None]).reshape(n, n_b, -1).max(axis=2)
        lower = (total + lo[..., None]).reshape(n, n_b, -1).min(axis=2)
        return np.maximum(upper, -lower), violations + self.set.violations(lengths, tensions)

    def point_loads(self, designs: np.ndarray) -> np.ndarray:
        """(n, n_points, n_objectives): torques (N m) and |joint forces| (N) of every grid
        point and state, in the order of the model's ``points``."""
        model, (n_rest, n_angles) = self.model, self._shape
        n, n_b = len(designs), len(model._joint_ids)
        q = model.design_quantities(designs)
        full = np.einsum("st,rtdo->rsdo", self._state_weights, model._terms)
        full += model._k0[:, None]
        inertial = np.einsum("nd,rsdo->nrso", q, full)  # (n, R, S, out)
        g_c = np.einsum("nd,rdo->nro", q, model._gc)[:, :, None]
        g_s = np.einsum("nd,rdo->nro", q, model._gs)[:, :, None]
        angles = model._root_angles[None, None, :, None]
        static = g_c * np.cos(angles) + g_s * np.sin(angles)  # (n, R, A, out)
        torques, forces, _, _ = self.set.loads(self.grid, self.set.values(designs))
        static[..., :n_b] += torques.reshape(n, n_b, n_rest, n_angles).transpose(0, 2, 3, 1)
        if forces is not None:
            moved = forces.reshape(n, 3 * n_b, n_rest, n_angles).transpose(0, 2, 3, 1)
            static[..., n_b:] += moved
        total = inertial[:, :, None] + static[:, :, :, None]  # (n, R, A, S, out)
        out = np.empty((*total.shape[:-1], self.n_objectives))
        out[..., :n_b] = total[..., :n_b]
        if model.reaction_forces:
            vectors = total[..., n_b:].reshape(*total.shape[:-1], n_b, 3)
            out[..., n_b:] = np.linalg.norm(vectors, axis=-1)
        rest_shape = [len(g) for k, g in enumerate(model.grids_deg) if k != model._root]
        out = out.reshape(n, *rest_shape, n_angles, *out.shape[3:])
        out = np.moveaxis(out, 1 + len(rest_shape), 1 + model._root)
        return out.reshape(n, -1, self.n_objectives)

    def joint_loads(self, designs: np.ndarray, angles_deg: np.ndarray) -> np.ndarray:
        """The springs' part of ``UrdfModel.joint_loads``: (n, m, 4 n_b) at configurations
        with the balanced joints at angles_deg (m, n_b)."""
        model = self.model
        n, n_b = len(designs), len(model._joint_ids)
        qs = configurations(model._model, model._q_held, model._joint_ids, np.radians(angles_deg))
        grid = self.set.kinematics(qs, forces=True)
        torques, forces, _, _ = self.set.loads(grid, self.set.values(designs))
        assert forces is not None
        out = np.empty((n, len(qs), 4 * n_b))
        out[..., :n_b] = torques.transpose(0, 2, 1)
        out[..., n_b:] = forces.reshape(n, 3 * n_b, len(qs)).transpose(0, 2, 1)
        return out
