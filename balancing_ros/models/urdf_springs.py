"""Springs of the ``urdf`` model over a grid of configurations, vectorised over populations.

A spring's end X is the point P_X = P0_X + s_X D_X (world frame) of a line fixed in its link;
P0_X, D_X and their derivatives with respect to each balanced joint (the joint's world twist
acting on the point; zero unless the joint carries the link) are taken from Pinocchio once per
grid point. With C = P_B - P_A, both L^2 = |C|^2 and L dL/dq_k = C . dC/dq_k are quadratic
forms in (s_a, s_b): per grid point six coefficients (monomials 1, s_a, s_b, s_a^2, s_b^2,
s_a s_b), so a population is a matrix product per spring. The tension is
T = F0 + k (L - l0) while L >= l0 and 0 below (slack); the spring's potential is
1/2 k (L - l0)^2 + F0 L, so it adds T dL/dq_k to the static torque of joint k (what the joint
must supply), at every state of the profile alike (a spring has no mass). The force of the
parent on each balanced joint's body gains T/L (in_B - in_A) R_k^T C, in_X = 1 when the joint
carries end X.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from balancing_ros.models.grid import GridTooLarge
from balancing_ros.models.urdf_spring_inputs import QUANTITIES, UNITS, Spring
from balancing_ros.models.urdf_values import UrdfInputError

MAX_SPRING_VALUES = 40_000_000
"""Most coefficients the springs of one model keep over its grid."""


def configurations(
    model: pin.Model, q_held: np.ndarray, joint_ids: Sequence[int], angles_rad: np.ndarray
) -> np.ndarray:
    """(m, nq): the held configuration with the balanced (revolute) joints at angles (m, n_b)."""
    qs = np.repeat(q_held[None, :], len(angles_rad), axis=0)
    qs[:, [model.idx_qs[j] for j in joint_ids]] = angles_rad
    return qs


class SpringSet:
    """Checked springs of one arm, their design variables and their loads.

    model: the arm (Pinocchio); springs: checked ``Spring``s; joint_ids: the balanced joints;
    offset: index of the springs' first design variable.
    """

    def __init__(
        self,
        model: pin.Model,
        springs: Sequence[Spring],
        joint_ids: Sequence[int],
        joint_names: Sequence[str],
        offset: int,
    ) -> None:
        self.springs = tuple(springs)
        self._model, self._data = model, model.createData()
        self._joint_ids = list(joint_ids)
        subtrees = [set(model.subtrees[j]) for j in self._joint_ids]
        self._ends = []
        for s in self.springs:
            ends = []
            for end in ("a", "b"):
                link = getattr(s, f"link_{end}")
                if not model.existFrame(link, pin.FrameType.BODY):
                    raise UrdfInputError(f"spring {s.name!r}: unknown link {link!r} of end {end}")
                frame = model.frames[model.getFrameId(link, pin.FrameType.BODY)]
                joint = int(frame.parentJoint)
                origin = frame.placement.act(np.array(getattr(s, f"origin_{end}")))
                direction = frame.placement.rotation @ np.array(getattr(s, f"direction_{end}"))
                carried = np.array([joint in sub for sub in subtrees], dtype=float)
                ends.append((joint, origin, direction, carried))
            if np.array_equal(ends[0][3], ends[1][3]):
                raise UrdfInputError(
                    f"spring {s.name!r}: links {s.link_a!r} and {s.link_b!r} never move relative "
                    f"to each other (no balanced joint among {list(joint_names)} lies between "
                    "them), so its length never changes"
                )
            self._ends.append(ends)
        self.variables = [(i, q) for i, s in enumerate(self.springs) for q in s.free()]
        self.offset = offset
        self.variable_names = tuple(f"{self.springs[i].name}_{q}" for i, q in self.variables)
        self.units = tuple(UNITS[q] for _, q in self.variables)
        self.lower_bounds = np.array([self.springs[i].bounds(q)[0] for i, q in self.variables])
        self.upper_bounds = np.array([self.springs[i].bounds(q)[1] for i, q in self.variables])

    # --- design values ------------------------------------------------------------------

    def values(self, designs: np.ndarray) -> dict[str, np.ndarray]:
        """Per quantity (``QUANTITIES``) its value for each design and spring, (n, n_springs)."""
        n = len(designs)
        out = {
            q: np.tile([s.bounds(q)[0] for s in self.springs], (n, 1)).astype(float)
            for q in QUANTITIES
        }
        for column, (i, q) in enumerate(self.variables):
            out[q][:, i] = designs[:, self.offset + column]
        return out

    def spring_values(self, design: np.ndarray) -> list[dict[str, object]]:
        """For one design (n_variables,): each spring's k (N/m), l0 (m), F0 (N) and its two ends
        (link name, xyz in the link's frame, m)."""
        values = self.values(np.atleast_2d(design))
        out = []
        for i, s in enumerate(self.springs):
            record: dict[str, object] = {
                "name": s.name,
                "stiffness": float(values["stiffness"][0, i]),
                "free_length": float(values["free_length"][0, i]),
                "initial_tension": float(values["initial_tension"][0, i]),
            }
            for end in ("a", "b"):
                origin = np.array(getattr(s, f"origin_{end}"))
                direction = np.array(getattr(s, f"direction_{end}"))
                point = origin + values[f"end_{end}"][0, i] * direction
                record[f"link_{end}"] = getattr(s, f"link_{end}")
                record[f"xyz_{end}"] = [float(v) for v in point]
            out.append(record)
        return out

    # --- kinematics over configurations -------------------------------------------------

    def kinematics(self, qs: np.ndarray, forces: bool) -> SpringGrid:
        """The springs' coefficients at configurations qs (G, nq); forces: also those of the
        joint forces."""
        n_b, n_s, g = len(self._joint_ids), len(self.springs), len(qs)
        per_spring = 6 + 6 * n_b + (9 * n_b if forces else 0)
        if per_spring * n_s * g > MAX_SPRING_VALUES:
            raise GridTooLarge(
                f"{n_s} springs over {g} grid points need {per_spring * n_s * g:.3g} "
                f"coefficients, above the limit of {MAX_SPRING_VALUES:.3g}; use a larger "
                "step_deg or narrower limits"
            )
        model, data = self._model, self._data
        idx_v = [model.idx_vs[j] for j in self._joint_ids]
        # per end: P0, D (G, 3) and their derivatives (G, n_b, 3), world frame
        p0 = np.empty((n_s, 2, g, 3))
        d = np.empty((n_s, 2, g, 3))
        linear, angular = np.empty((g, n_b, 3)), np.empty((g, n_b, 3))
        rotations = np.empty((g, n_b, 3, 3))
        for p, q in enumerate(qs):
            pin.computeJointJacobians(model, data, q)
            twists = np.asarray(data.J).reshape(6, -1)[:, idx_v]  # world: linear (at 0), angular
            linear[p], angular[p] = twists[:3].T, twists[3:].T
            for k, j in enumerate(self._joint_ids):
                rotations[p, k] = data.oMi[j].rotation
            for i, ends in enumerate(self._ends):
                for e, (joint, origin, direction, _) in enumerate(ends):
                    placement = data.oMi[joint]
                    p0[i, e, p] = placement.act(origin)
                    d[i, e, p] = placement.rotation @ direction
        carried = np.array([[end[3] for end in ends] for ends in self._ends])  # (n_s, 2, n_b)
        carried = carried[:, :, None, :, None]
        dp0 = carried * (linear + np.cross(angular, p0[:, :, :, None, :]))
        dd = carried * np.cross(angular, d[:, :, :, None, :])
        c0 = p0[:, 1] - p0[:, 0]  # (n_s, G, 3)
        da, db = d[:, 0], d[:, 1]
        f0 = dp0[:, 1] - dp0[:, 0]  # (n_s, G, n_b, 3)
        fa, fb = dd[:, 0], dd[:, 1]

        def dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
            return np.einsum("...i,...i->...", x, y)

        # monomials 1, s_a, s_b, s_a^2, s_b^2, s_a s_b
        squared = np.stack(
            [dot(c0, c0), -2 * dot(c0, da), 2 * dot(c0, db), dot(da, da), dot(db, db),
             -2 * dot(da, db)], axis=1,
        )  # fmt: skip
        c0k, dak, dbk = c0[:, :, None], da[:, :, None], db[:, :, None]
        rate = np.stack(
            [
                dot(c0k, f0),
                -(dot(c0k, fa) + dot(dak, f0)),
                dot(c0k, fb) + dot(dbk, f0),
                dot(dak, fa),
                dot(dbk, fb),
                -(dot(dak, fb) + dot(dbk, fa)),
            ],
            axis=1,
        )  # fmt: skip  (n_s, 6, G, n_b)
        rate = rate.transpose(0, 1, 3, 2).reshape(n_s, 6, n_b * g)
        local = None
        if forces:
            sign = np.stack([e[1][3] - e[0][3] for e in self._ends])  # (n_s, n_b)
            rotated = np.stack(
                [np.einsum("gkji,sgj->sgki", rotations, x) for x in (c0, -da, db)], axis=1
            )  # (n_s, 3, G, n_b, 3): R_k^T of C's linear terms
            local = rotated * sign[:, None, None, :, None]
            local = local.transpose(0, 1, 3, 4, 2).reshape(n_s, 3, n_b * 3 * g)
        return SpringGrid(squared, rate, local, n_b, g)

    # --- loads --------------------------------------------------------------------------

    def loads(
        self, grid: SpringGrid, values: dict[str, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray]:
        """Spring loads of n designs over a grid: torques (n, n_b, G) (N m); joint forces
        (n, n_b, 3, G) in each balanced joint's frame (N), or None; lengths and tensions
        (n, n_springs, G) (m, N)."""
        n, n_b, g = len(values["stiffness"]), grid.n_b, grid.n_points
        torques = np.zeros((n, n_b * g))
        forces = np.zeros((n, n_b * 3 * g)) if grid.local is not None else None
        lengths = np.empty((n, len(self.springs), g))
        tensions = np.empty_like(lengths)
        for i in range(len(self.springs)):
            sa, sb = values["end_a"][:, i : i + 1], values["end_b"][:, i : i + 1]
            monomials = np.hstack([np.ones_like(sa), sa, sb, sa * sa, sb * sb, sa * sb])
            length = lengths[:, i]
            np.matmul(monomials, grid.squared[i], out=length)
            np.maximum(length, 0.0, out=length)
            np.sqrt(length, out=length)
            k, l0 = values["stiffness"][:, i : i + 1], values["free_length"][:, i : i + 1]
            tension = tensions[:, i]
            np.subtract(length, l0, out=tension)
            slack = tension < 0.0
            tension *= k
            tension += values["initial_tension"][:, i : i + 1]
            tension[slack] = 0.0
            ratio = np.divide(tension, length, out=np.zeros_like(length), where=length > 0)
            rate = (monomials @ grid.rate[i]).reshape(n, n_b, g)
            rate *= ratio[:, None, :]
            torques += rate.reshape(n, -1)
            if forces is not None and grid.local is not None:
                linear = (monomials[:, :3] @ grid.local[i]).reshape(n, n_b * 3, g)
                linear *= ratio[:, None, :]
                forces += linear.reshape(n, -1)
        return (
            torques.reshape(n, n_b, g),
            None if forces is None else forces.reshape(n, n_b, 3, g),
            lengths,
            tensions,
        )

    def violations(self, lengths: np.ndarray, tensions: np.ndarray) -> np.ndarray:
        """(n,): per spring the distance of its length outside [L_min, L_max] (m) and of its
        tension above F_max (N) at the worst grid point, summed."""
        out = np.zeros(len(lengths))
        for i, s in enumerate(self.springs):
            if s.length_limits is not None:
                low, high = s.length_limits
                out += np.maximum(low - lengths[:, i].min(axis=1), 0.0)
                out += np.maximum(lengths[:, i].max(axis=1) - high, 0.0)
            if s.max_force is not None:
                out += np.maximum(tensions[:, i].max(axis=1) - s.max_force, 0.0)
        return out


class SpringGrid:
    """The springs' coefficients over G configurations: squared (n_s, 6, G) of L^2, rate
    (n_s, 6, n_b G) of L dL/dq (joint-major), local (n_s, 3, n_b 3 G) of the joint forces'
    direction terms (or None)."""

    def __init__(
        self,
        squared: np.ndarray,
        rate: np.ndarray,
        local: np.ndarray | None,
        n_b: int,
        n_points: int,
    ) -> None:
        self.squared, self.rate, self.local = squared, rate, local
        self.n_b, self.n_points = n_b, n_points
