"""What an engineer weighs, as objectives or constraints of the ``urdf`` model.

Quantities (``CRITERIA``), each per balanced joint or one per design:

- ``torque``: max |torque| over the grid and the states (N m), per joint;
- ``force``: max |force of the parent on the joint's body| (N), per joint (reaction_forces);
- ``added_mass``: the counterweights' total mass (kg; springs are massless);
- ``added_inertia``: max over the grid of the increase of the joint's diagonal entry of the
  joint-space mass matrix, sum over counterweights of m |J_k(p)|^2 (kg m^2), per joint; with p
  on its line, m |J_k|^2 is m (a0 + a1 s + a2 s^2) per grid point, a linear form in the design
  quantities (m, m s, m s^2);
- ``spring_force``: the largest tension of any spring over the grid (N);
- ``effort_fraction``: max |torque| / the URDF's effort limit of the joint, per joint.

Constraints: max_added_mass (kg), max_added_inertia (kg m^2 per joint), max_effort_fraction;
each 0 or empty for none. Their excess is added to the violations.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from balancing_ros.models.base import Evaluation
from balancing_ros.models.urdf_values import UrdfInputError, number, numbers

if TYPE_CHECKING:
    from balancing_ros.models.urdf import UrdfModel

CRITERIA = ("torque", "force", "added_mass", "added_inertia", "spring_force", "effort_fraction")
_PER_JOINT = {"torque", "force", "added_inertia", "effort_fraction"}
_UNITS = {
    "torque": "N m",
    "force": "N",
    "added_mass": "kg",
    "added_inertia": "kg m^2",
    "spring_force": "N",
    "effort_fraction": "1",
}


def objective_name(criterion: str, joint: str) -> str:
    return {
        "torque": f"max_torque_{joint}_Nm",
        "force": f"max_force_{joint}_N",
        "added_mass": "added_mass_kg",
        "added_inertia": f"added_inertia_{joint}_kgm2",
        "spring_force": "max_spring_force_N",
        "effort_fraction": f"effort_fraction_{joint}",
    }[criterion]


class Criteria:
    """Chosen objectives and limits over an inner model (the same arm, objectives: torques,
    then with reaction_forces joint forces) whose evaluations they transform."""

    def __init__(
        self,
        inner: UrdfModel,
        objectives: Sequence[str],
        max_added_mass: float,
        max_added_inertia: Sequence[float],
        max_effort_fraction: float,
    ) -> None:
        if isinstance(objectives, str) or not all(isinstance(o, str) for o in objectives):
            raise UrdfInputError(f"objectives must be a list of names, got {objectives!r}")
        self.chosen = tuple(objectives) or (
            ("torque", "force") if inner.reaction_forces else ("torque",)
        )
        unknown = [o for o in self.chosen if o not in CRITERIA]
        if unknown or len(set(self.chosen)) != len(self.chosen):
            raise UrdfInputError(
                f"objectives {list(self.chosen)}: each at most once, out of {', '.join(CRITERIA)}"
            )
        if "force" in self.chosen and not inner.reaction_forces:
            raise UrdfInputError("objective 'force' needs reaction_forces true")
        if "spring_force" in self.chosen and not inner.springs:
            raise UrdfInputError("objective 'spring_force' needs at least one spring")
        self.inner = inner
        n_b = len(inner.balanced_joints)
        self.max_added_mass = number("max_added_mass", max_added_mass)
        limits = numbers("max_added_inertia", max_added_inertia)
        if limits and len(limits) != n_b:
            raise UrdfInputError(
                f"max_added_inertia needs one number per balanced joint ({n_b}), got {len(limits)}"
            )
        self.max_added_inertia = np.array(limits)
        self.max_effort_fraction = number("max_effort_fraction", max_effort_fraction)
        for name, value in (
            ("max_added_mass", self.max_added_mass),
            ("max_effort_fraction", self.max_effort_fraction),
            ("max_added_inertia", min(limits, default=0.0)),
        ):
            if value < 0:
                raise UrdfInputError(f"{name} must be >= 0 (0: none), got {value}")
        model = inner._model
        idx_v = [model.idx_vs[j] for j in inner._joint_ids]
        self.effort = np.array(model.effortLimit)[idx_v]
        if ("effort_fraction" in self.chosen or self.max_effort_fraction) and not np.all(
            np.isfinite(self.effort) & (self.effort > 0)
        ):
            raise UrdfInputError(
                f"effort_fraction needs a finite effort limit > 0 of every balanced joint in the "
                f"URDF, got {self.effort.tolist()}"
            )
        self.names = tuple(
            objective_name(c, j)
            for c in self.chosen
            for j in (inner.balanced_joints if c in _PER_JOINT else ("",))
        )
        self.units = tuple(
            _UNITS[c] for c in self.chosen for _ in (range(n_b) if c in _PER_JOINT else (0,))
        )
        needs_inertia = "added_inertia" in self.chosen or self.max_added_inertia.size
        self._inertia = inertia_basis(inner) if needs_inertia else None

    def added_inertia(self, designs: np.ndarray) -> np.ndarray:
        """(n, n_b): max over the grid of the increase of each balanced joint's M_kk, kg m^2."""
        assert self._inertia is not None
        quantities = self.inner.design_quantities(designs)[:, 1:]
        n = len(designs)
        return (quantities @ self._inertia).reshape(n, len(self.inner._joint_ids), -1).max(axis=2)

    def evaluate(self, designs: np.ndarray, return_loads: bool) -> Evaluation:
        inner = self.inner.evaluate_validated(designs, return_loads)
        n_b, c = len(self.inner._joint_ids), len(self.inner.counterweights)
        torque = inner.objectives[:, :n_b]
        mass = designs[:, c : 2 * c].sum(axis=1)
        inertia = self.added_inertia(designs) if self._inertia is not None else None
        fraction = torque / self.effort
        columns = {
            "torque": torque,
            "force": inner.objectives[:, n_b:],
            "added_mass": mass[:, None],
            "added_inertia": inertia,
            "effort_fraction": fraction,
        }
        if "spring_force" in self.chosen:
            columns["spring_force"] = self.spring_force(designs)[:, None]
        objectives = np.hstack([columns[name] for name in self.chosen])
        violations = inner.violations.copy()
        if self.max_added_mass:
            violations += np.maximum(mass - self.max_added_mass, 0.0)
        if self.max_effort_fraction:
            violations += np.maximum(fraction - self.max_effort_fraction, 0.0).sum(axis=1)
        if self.max_added_inertia.size and inertia is not None:
            violations += np.maximum(inertia - self.max_added_inertia, 0.0).sum(axis=1)
        return Evaluation(objectives, violations, inner.loads)

    def spring_force(self, designs: np.ndarray) -> np.ndarray:
        """(n,): the largest tension of any spring over the grid, N."""
        springs = self.inner._spring_loads
        assert springs is not None
        out = np.empty(len(designs))
        step = max(1, int(4e6 // (8 * 4 * len(springs.set.springs) * springs.grid.n_points)))
        for start in range(0, len(designs), step):
            part = designs[start : start + step]
            tensions = springs.set.loads(springs.grid, springs.set.values(part))[3]
            out[start : start + step] = tensions.reshape(len(part), -1).max(axis=1)
        return out

    def record(self) -> dict[str, object]:
        """The choices as JSON values (for the fingerprint)."""
        return {
            "objectives": list(self.chosen),
            "max_added_mass": self.max_added_mass,
            "max_added_inertia": [float(v) for v in self.max_added_inertia],
            "max_effort_fraction": self.max_effort_fraction,
        }


def inertia_basis(model: UrdfModel) -> np.ndarray:
    """(3 C, n_b G): per counterweight the coefficients of m, m s, m s^2 in m |J_k(p)|^2 at
    every grid point (root angle fastest) and balanced joint (joint-major)."""
    pin_model, data = model._model, model._model.createData()
    joint_ids = model._joint_ids
    idx_v = [pin_model.idx_vs[j] for j in joint_ids]
    grids = np.meshgrid(*[np.radians(g) for g in model.grids_deg], indexing="ij")
    angles = np.stack([g.ravel() for g in grids], axis=1)
    qs = np.repeat(model._q_held[None, :], len(angles), axis=0)
    qs[:, [pin_model.idx_qs[j] for j in joint_ids]] = angles
    lines = []
    for w in model.counterweights:
        frame = pin_model.frames[pin_model.getFrameId(w.link, pin.FrameType.BODY)]
        carried = np.array([frame.parentJoint in pin_model.subtrees[j] for j in joint_ids])
        origin, direction = (
            frame.placement.act(np.array(w.origin)),
            frame.placement.rotation @ w.direction,
        )
        lines.append((int(frame.parentJoint), origin, direction, carried))
    g, n_b, n_c = len(qs), len(joint_ids), len(lines)
    linear, angular = np.empty((g, n_b, 3)), np.empty((g, n_b, 3))
    points, directions = np.empty((n_c, g, 3)), np.empty((n_c, g, 3))
    for p, q in enumerate(qs):
        pin.computeJointJacobians(pin_model, data, q)
        twists = np.asarray(data.J).reshape(6, -1)[:, idx_v]
        linear[p], angular[p] = twists[:3].T, twists[3:].T
        for c, (joint, origin, direction, _) in enumerate(lines):
            points[c, p] = data.oMi[joint].act(origin)
            directions[c, p] = data.oMi[joint].rotation @ direction
    out = np.empty((n_c, 3, n_b, g))
    for c, (_, _, _, carried) in enumerate(lines):
        at = (linear + np.cross(angular, points[c][:, None, :])) * carried[None, :, None]
        along = np.cross(angular, directions[c][:, None, :]) * carried[None, :, None]
        out[c, 0] = np.einsum("gki,gki->kg", at, at)
        out[c, 1] = 2 * np.einsum("gki,gki->kg", at, along)
        out[c, 2] = np.einsum("gki,gki->kg", along, along)
    return out.reshape(3 * n_c, n_b * g)
