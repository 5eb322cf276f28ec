"""Counterweight balancing of any serial arm described in URDF, vectorised over populations.

Pinocchio parses the URDF and runs the rigid-body algorithms. The balanced joints (revolute) move
over a grid (step in degrees, both limits included); every other joint is held at a given value
(0 by default) at rest. Each counterweight is a point mass m on a named link at s along a line of
that link's frame (origin o, unit direction d), so it adds to its body's inertial parameters
m phi(o) + m s phi1 + m s^2 phi2 (phi of a unit point mass, quadratic in its position). Joint
torques (Pinocchio's joint torque regressor) and joint reaction forces (the body regressor
carried to each joint's frame) are linear in the body parameters, hence linear in the design
quantities (1, m_c, m_c s_c, m_c s_c^2 per counterweight c): a population is a matrix product.

Design variables: the positions s_1..s_C (m) of the counterweights in their given order, then
their masses m_1..m_C (kg): for PUMA-560's two counterweights that is (x1, x2, x3, x4).

Work saved, all exact (tests compare with Pinocchio's RNEA and with brute force):

- the first balanced joint along the chain (the root, which must support every other balanced
  joint and every counterweight) only turns gravity in the frames of the bodies it carries: every
  load is K + G_c cos(q_root) + G_s sin(q_root), and the max over the root's grid is the grid
  angle nearest to (G_c, G_s) (as in ``models/puma560.py``). The joint force's gravity part is
  -M g rotated, so |F|^2 is linear in (cos, sin) too. The regressors are built per grid point of
  the other balanced joints only;
- the loads are even in the joint rates and affine in the accelerations, so per grid point they
  are K_gravity + sum_k ddq_k A_k + sum_{k<=l} dq_k dq_l C_kl (one regressor evaluation per term),
  states (dq, ddq) and (-dq, ddq) give the same loads, and the max over accelerations in
  {-a, 0, a} is at -a or a (|.| is convex in ddq).

Objectives: per balanced joint max |torque| (N m), then, with ``reaction_forces``, per balanced
joint max |force of the parent body on the joint's body| (N), over the grid and the states of the
profile: "trapezoidal" (every sign combination of the maximum speeds and accelerations, 4^n
states for n balanced joints) or "trapezoidal_phases" (each in {-max, 0, max}, 9^n states), as
the second seed's profile generalised in ``models/puma560.py``.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping, Sequence
from functools import cached_property
from typing import Any

import numpy as np
import pinocchio as pin

from balancing_ros.models.base import BalancingModel, Evaluation, floats, text_sha256
from balancing_ros.models.counterweight_basis import CounterweightBasis, strided
from balancing_ros.models.grid import (
    PROFILES,
    Arc,
    GridTooLarge,
    check_grid_size,
    joint_grid,
    profile_states,
)
from balancing_ros.models.urdf_check import DEFAULT_MAX_FILE_BYTES, check_urdf, read_urdf
from balancing_ros.models.urdf_criteria import Criteria
from balancing_ros.models.urdf_inputs import (
    Counterweight,
    UrdfInputError,
    number,
    pair,
    positive_number,
    settings_from_parameters,
    triple,
    vector,
)
from balancing_ros.models.urdf_payload import PayloadEnds, checked_range
from balancing_ros.models.urdf_spring_inputs import (
    QUANTITIES,
    Spring,
    checked_springs,
    spring_record,
)
from balancing_ros.models.urdf_spring_loads import SpringLoads

_CHUNK_BYTES = 4e6
_MAX_REST_POINTS = 2_000  # regressor set-up: one RNEA per term and point
_MAX_BASIS_VALUES = 40_000_000
_MIN_DIRECTION = 1e-9
_FULL_TURN_TOL = 1e-9

__all__ = ["Counterweight", "Spring", "UrdfInputError", "UrdfModel", "settings_from_parameters"]


def point_mass_parameters(origin: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """(10, 3): the inertial parameters of a unit point mass at origin + s direction are
    column 0 + s column 1 + s^2 column 2 (Pinocchio's dynamic-parameter order)."""

    def phi(p: np.ndarray) -> np.ndarray:
        return pin.Inertia(1.0, p, np.zeros((3, 3))).toDynamicParameters()

    at, ahead, behind = phi(origin), phi(origin + direction), phi(origin - direction)
    return np.stack([at, (ahead - behind) / 2, (ahead + behind) / 2 - at], axis=1)


def extreme_states(states: np.ndarray, max_acceleration: np.ndarray) -> np.ndarray:
    """The states that can hold a maximum of |load|, (r, 2n): accelerations at +-max only, one
    of (dq, ddq) and (-dq, ddq) (the loads are even in dq)."""
    n = states.shape[1] // 2
    dq, ddq = states[:, :n], states[:, n:]
    at_vertex = np.all(np.abs(ddq) == max_acceleration, axis=1)
    upper = np.triu_indices(n)
    keys = np.hstack([(dq[:, :, None] * dq[:, None, :])[:, upper[0], upper[1]], ddq])
    _, first = np.unique(np.round(keys[at_vertex], 12), axis=0, return_index=True)
    return states[at_vertex][np.sort(first)]


def term_weights(states: np.ndarray) -> np.ndarray:
    """(s, n_terms): each state's weight of the terms (ddq_k for k, then dq_k dq_l for k <= l)."""
    n = states.shape[1] // 2
    dq, ddq = states[:, :n], states[:, n:]
    pairs = [dq[:, k] * dq[:, m] for k in range(n) for m in range(k, n)]
    return np.column_stack([ddq, *pairs]) if pairs else ddq


def _load_kernel() -> Callable[..., Any] | None:
    """``urdf_kernel.objectives`` when numba is installed, else None."""
    try:
        from balancing_ros.models.urdf_kernel import objectives
    except ImportError:
        return None
    return objectives


def nonzero_blocks(basis: np.ndarray, width: int) -> np.ndarray:
    """(b, 3) int: the ranges (d, first, end) of columns, in blocks of ``width``, where row d of
    basis (D, K) is not 0, adjacent blocks merged, by d."""
    nonzero = np.any(basis.reshape(len(basis), -1, width) != 0, axis=2)
    ranges = []
    for d, row in enumerate(nonzero):
        edges = np.flatnonzero(np.diff(np.concatenate([[0], row.astype(np.int8), [0]])))
        ranges += [(d, first * width, end * width) for first, end in edges.reshape(-1, 2)]
    return np.array(ranges, dtype=np.intp).reshape(-1, 3)


class UrdfModel(BalancingModel):
    """Counterweight and spring balancing of an arm given as URDF (``file`` or ``description``).

    balanced_joints: revolute joint names (objective order); held: other joints' values (rad or
    m, default 0); counterweights: ``Counterweight``s (design variables: their positions, then
    their masses); payload_mass (kg) at the frame payload_frame; step_deg: grid step of the
    balanced joints; lower_deg, upper_deg: per balanced joint, default the URDF's limits;
    max_speed (rad/s), max_acceleration (rad/s^2): per balanced joint, default 0 (statics);
    profile: "trapezoidal" or "trapezoidal_phases"; reaction_forces: add max |joint force|
    objectives; gravity: (3,) in the URDF's root frame, m/s^2; max_file_bytes: the largest URDF
    accepted (bytes). The URDF must pass ``urdf_check.check_urdf`` (a tree, physical inertials).
    springs: ``Spring``s (``urdf_springs``; their free quantities are design variables after the
    counterweights'); payload_mass_range: (min, max) kg, the worst of both ends
    (``urdf_payload``); objectives, max_added_mass, max_added_inertia, max_effort_fraction: the
    chosen objectives and limits (``urdf_criteria``). At least one counterweight or spring.
    Loads, when asked: (n, n_points, n_b or 2 n_b) = torques (N m, signed), then |force| (N),
    point-major in the order of ``points``.
    """

    name = "urdf"

    def __init__(
        self,
        file: str | None = None,
        description: str | None = None,
        balanced_joints: Sequence[str] = (),
        counterweights: Sequence[Counterweight] = (),
        springs: Sequence[Spring] = (),
        held: Mapping[str, float] | None = None,
        payload_mass: float = 0.0,
        payload_frame: str = "",
        step_deg: float = 20.0,
        lower_deg: Sequence[float] | None = None,
        upper_deg: Sequence[float] | None = None,
        max_speed: Sequence[float] | None = None,
        max_acceleration: Sequence[float] | None = None,
        profile: str = "trapezoidal",
        reaction_forces: bool = False,
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        max_file_bytes: int = DEFAULT_MAX_FILE_BYTES,
        payload_mass_range: Sequence[float] | None = None,
        objectives: Sequence[str] = (),
        max_added_mass: float = 0.0,
        max_added_inertia: Sequence[float] = (),
        max_effort_fraction: float = 0.0,
    ) -> None:
        arguments = {k: v for k, v in locals().items() if k not in ("self", "__class__")}
        xml = read_urdf(file, description, max_file_bytes)
        joint_types = check_urdf(xml).joint_types  # Pinocchio is handed only a checked tree
        self.description = xml
        try:
            model = pin.buildModelFromXML(xml)
        except Exception as exc:  # the parser's failures are all bad input
            raise UrdfInputError(f"Pinocchio cannot build a model from the URDF: {exc}") from None
        if sum(inertia.mass for inertia in model.inertias) <= 0:
            raise UrdfInputError("the URDF has no inertials: every link's mass is zero")
        model.gravity = pin.Motion(vector("gravity", gravity, 3), np.zeros(3))
        for name, value, kind in (
            ("balanced_joints", balanced_joints, (list, tuple)),
            ("counterweights", counterweights, (list, tuple)),
            ("held", held or {}, Mapping),
            ("reaction_forces", reaction_forces, bool),
            ("profile", profile, str),
            ("payload_frame", payload_frame, str),
        ):
            if not isinstance(value, kind):
                raise UrdfInputError(f"{name} has the wrong type: {value!r}")
        self.balanced_joints = tuple(str(j) for j in balanced_joints)
        self._joint_ids = self._balanced_ids(model, joint_types)
        n_b = len(self._joint_ids)
        self.springs = checked_springs(springs)
        self.counterweights = self._checked_counterweights(model, counterweights)
        self.reaction_forces = reaction_forces
        self.payload_mass = number("payload_mass", payload_mass)
        self.payload_mass_range = checked_range(payload_mass_range, self.payload_mass)
        if self.payload_mass_range is not None:
            self.payload_mass = self.payload_mass_range[0]
            self._add_payload(model.copy(), payload_frame, self.payload_mass_range[1])
        self.payload_frame = payload_frame
        self.held = self._checked_held(model, joint_types, held or {})
        self._add_payload(model, payload_frame)
        self.step_deg = positive_number("step_deg", step_deg)
        self.lower_deg, self.upper_deg = self._limits(model, lower_deg, upper_deg)
        self.max_speed = self._per_joint("max_speed", max_speed)
        self.max_acceleration = self._per_joint("max_acceleration", max_acceleration)
        if profile not in PROFILES:
            raise UrdfInputError(
                f"unknown profile {profile!r}; choose one of {', '.join(PROFILES)}"
            )
        self.profile = profile
        check_grid_size(self.lower_deg, self.upper_deg, self.step_deg)
        self.states = profile_states(self.profile, self.max_speed, self.max_acceleration)
        self.reduced_states = extreme_states(self.states, self.max_acceleration)
        self.gravity = model.gravity.linear.copy()
        self.grids_deg = [
            joint_grid(lo, hi, self.step_deg)
            for lo, hi in zip(self.lower_deg, self.upper_deg, strict=True)
        ]
        self._root = self._root_index(model)
        self._model, self._data = model, model.createData()
        self._inertial = pin.Model(model)
        self._inertial.gravity = pin.Motion.Zero()
        self._inertial_data = self._inertial.createData()
        self._q_held = self._held_configuration(model)
        c = len(self.counterweights)
        self.variable_names = tuple(
            [f"{w.name}_position" for w in self.counterweights]
            + [f"{w.name}_mass" for w in self.counterweights]
        )
        self.units = ("m",) * c + ("kg",) * c
        self.lower_bounds = np.array(
            [w.position_bounds[0] for w in self.counterweights]
            + [w.mass_bounds[0] for w in self.counterweights]
        )
        self.upper_bounds = np.array(
            [w.position_bounds[1] for w in self.counterweights]
            + [w.mass_bounds[1] for w in self.counterweights]
        )
        self.objective_names = tuple(f"max_torque_{j}_Nm" for j in self.balanced_joints) + (
            tuple(f"max_force_{j}_N" for j in self.balanced_joints) if self.reaction_forces else ()
        )
        self.objective_units = ("N m",) * n_b + (("N",) * n_b if self.reaction_forces else ())
        self.load_names = tuple(f"tau_{j}" for j in self.balanced_joints) + (
            tuple(f"R_{j}" for j in self.balanced_joints) if self.reaction_forces else ()
        )
        self._n_out = 4 * n_b
        self._build_bases()
        self._spring_loads = (
            SpringLoads(self, self.springs, 2 * c, term_weights(self.states))
            if self.springs
            else None
        )
        if self._spring_loads is not None:
            spring_set = self._spring_loads.set
            self.variable_names += spring_set.variable_names
            self.units += spring_set.units
            self.lower_bounds = np.concatenate([self.lower_bounds, spring_set.lower_bounds])
            self.upper_bounds = np.concatenate([self.upper_bounds, spring_set.upper_bounds])
        self._payload_ends: PayloadEnds | None = None
        self._criteria: Criteria | None = None
        if self.payload_mass_range is not None:
            heavy: dict[str, object] = {"payload_mass": self.payload_mass_range[1]}
            heavy |= {"payload_mass_range": None, "objectives": (), "max_added_mass": 0.0}
            heavy |= {"max_added_inertia": (), "max_effort_fraction": 0.0}
            light = copy.copy(self)
            self._payload_ends = PayloadEnds(light, UrdfModel(**(arguments | heavy)))
        if objectives or max_added_mass or max_added_inertia or max_effort_fraction:
            self._criteria = Criteria(
                copy.copy(self), objectives, max_added_mass, max_added_inertia, max_effort_fraction
            )
            self.objective_names = self._criteria.names
            self.objective_units = self._criteria.units

    # --- input checks ---------------------------------------------------------------------

    def _balanced_ids(self, model: pin.Model, joint_types: dict[str, str]) -> list[int]:
        if not self.balanced_joints:
            raise UrdfInputError("balanced_joints is empty: name at least one revolute joint")
        if len(set(self.balanced_joints)) != len(self.balanced_joints):
            raise UrdfInputError(f"balanced_joints has duplicates: {list(self.balanced_joints)}")
        ids = []
        for joint in self.balanced_joints:
            if joint not in joint_types:
                raise UrdfInputError(
                    f"unknown joint {joint!r} in balanced_joints; the URDF's joints: "
                    f"{', '.join(joint_types)}"
                )
            if joint_types[joint] != "revolute":
                raise UrdfInputError(
                    f"balanced joint {joint!r} is {joint_types[joint]!r}; only revolute joints "
                    "(with limits) can be balanced"
                )
            ids.append(int(model.getJointId(joint)))
        return ids

    def _checked_counterweights(
        self, model: pin.Model, counterweights: Sequence[Counterweight]
    ) -> tuple[Counterweight, ...]:
        if not counterweights and not self.springs:
            raise UrdfInputError("no counterweights and no springs: give at least one")
        out = []
        for c, w in enumerate(counterweights):
            if not isinstance(w, Counterweight):
                raise UrdfInputError(f"counterweight {c} must be a Counterweight, got {w!r}")
            name = str(w.name) or f"cw{c + 1}"
            if not isinstance(w.link, str) or not model.existFrame(w.link, pin.FrameType.BODY):
                raise UrdfInputError(f"counterweight {name!r}: unknown link {w.link!r}")
            origin = vector(f"counterweight {name!r} origin", w.origin, 3)
            direction = vector(f"counterweight {name!r} direction", w.direction, 3)
            length = float(np.linalg.norm(direction))
            if length < _MIN_DIRECTION:
                raise UrdfInputError(
                    f"counterweight {name!r}: the direction of its line has zero length"
                )
            for kind, unit in (("position_bounds", "m"), ("mass_bounds", "kg")):
                lo, hi = vector(f"counterweight {name!r} {kind}", getattr(w, kind), 2)
                if lo > hi:
                    raise UrdfInputError(
                        f"counterweight {name!r}: {kind} upside down, min {lo} {unit} > max "
                        f"{hi} {unit}"
                    )
            if w.mass_bounds[0] < 0:
                raise UrdfInputError(f"counterweight {name!r}: mass_bounds must be >= 0 kg")
            out.append(
                Counterweight(
                    w.link,
                    triple(origin),
                    triple(direction / length),
                    pair(w.position_bounds),
                    pair(w.mass_bounds),
                    name,
                )
            )
        names = [w.name for w in out]
        if len(set(names)) != len(names):
            raise UrdfInputError(f"counterweight names must differ, got {names}")
        return tuple(out)

    def _checked_held(
        self, model: pin.Model, joint_types: dict[str, str], held: Mapping[str, float]
    ) -> dict[str, float]:
        out = {}
        for joint, value in held.items():
            if joint not in joint_types:
                raise UrdfInputError(f"unknown joint {joint!r} in held joints")
            if joint in self.balanced_joints:
                raise UrdfInputError(f"joint {joint!r} is balanced; it cannot also be held")
            if joint_types[joint] not in ("revolute", "continuous", "prismatic"):
                raise UrdfInputError(
                    f"held joint {joint!r} is {joint_types[joint]!r}; only revolute, continuous "
                    "and prismatic joints take a held position"
                )
            out[joint] = vector(f"held position of {joint!r}", [value], 1)[0]
        return out

    def _add_payload(self, model: pin.Model, frame: str, mass: float | None = None) -> None:
        mass = self.payload_mass if mass is None else mass
        if not math.isfinite(mass) or mass < 0:
            raise UrdfInputError(f"payload_mass must be >= 0 kg, got {mass}")
        if mass == 0:
            return
        if not model.existFrame(frame):
            raise UrdfInputError(f"unknown payload_frame {frame!r}")
        f = model.frames[model.getFrameId(frame)]
        point = pin.Inertia(mass, f.placement.translation, np.zeros((3, 3)))
        model.inertias[f.parentJoint] = model.inertias[f.parentJoint] + point

    def _limits(
        self, model: pin.Model, lower: Sequence[float] | None, upper: Sequence[float] | None
    ) -> tuple[np.ndarray, np.ndarray]:
        n_b = len(self._joint_ids)
        urdf_q = [model.idx_qs[j] for j in self._joint_ids]
        lo = np.degrees(model.lowerPositionLimit[urdf_q]) if lower is None else None
        hi = np.degrees(model.upperPositionLimit[urdf_q]) if upper is None else None
        lo = vector("lower_deg", lower, n_b) if lo is None else lo
        hi = vector("upper_deg", upper, n_b) if hi is None else hi
        for joint, a, b in zip(self.balanced_joints, lo, hi, strict=True):
            if not (math.isfinite(a) and math.isfinite(b)) or a > b:
                raise UrdfInputError(
                    f"joint {joint!r}: limits upside down or missing, lower {a} deg > upper {b} deg"
                )
        return lo, hi

    def _per_joint(self, name: str, values: Sequence[float] | None) -> np.ndarray:
        n_b = len(self._joint_ids)
        out = np.zeros(n_b) if values is None else vector(name, values, n_b)
        if np.any(out < 0):
            raise UrdfInputError(f"{name} must be >= 0 for every balanced joint, got {out}")
        return out

    def _root_index(self, model: pin.Model) -> int:
        """Index in balanced_joints of the joint carrying every balanced joint and counterweight."""
        parents = [
            model.frames[model.getFrameId(w.link, pin.FrameType.BODY)].parentJoint
            for w in self.counterweights
        ]
        roots = [
            k
            for k, j in enumerate(self._joint_ids)
            if set(self._joint_ids) <= set(model.subtrees[j])
        ]
        if not roots:
            raise UrdfInputError(
                "the balanced joints must lie on one chain: none of them carries all the others"
            )
        k = roots[0]
        subtree = set(model.subtrees[self._joint_ids[k]])
        for w, parent in zip(self.counterweights, parents, strict=True):
            if parent not in subtree:
                raise UrdfInputError(
                    f"counterweight {w.name!r} on link {w.link!r} is not moved by balanced joint "
                    f"{self.balanced_joints[k]!r}, so it changes none of the balanced loads"
                )
        if self.upper_deg[k] - self.lower_deg[k] >= 360.0 - _FULL_TURN_TOL:
            raise UrdfInputError(
                f"the range of joint {self.balanced_joints[k]!r} must span less than 360 degrees, "
                f"got [{self.lower_deg[k]}, {self.upper_deg[k]}]; set lower_deg and upper_deg"
            )
        return k

    def _held_configuration(self, model: pin.Model) -> np.ndarray:
        q = pin.neutral(model)
        for joint, value in self.held.items():
            j = model.getJointId(joint)
            start, size = model.idx_qs[j], model.nqs[j]
            q[start : start + size] = [value] if size == 1 else [math.cos(value), math.sin(value)]
        return q

    # --- regressors -------------------------------------------------------------------------

    def _loads(
        self, model: pin.Model, data: pin.Data, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray
    ) -> np.ndarray:
        """(D, 4 n_b): torques and joint forces (in each joint's frame) per design quantity
        (1, m_c, m_c s_c, m_c s_c^2 per counterweight) at one state; dq, ddq: (n_b,)."""
        v, a = np.zeros(model.nv), np.zeros(model.nv)
        idx_v = [model.idx_vs[j] for j in self._joint_ids]
        v[idx_v], a[idx_v] = dq, ddq
        tau = pin.rnea(model, data, q, v, a)
        out = np.zeros((1 + 3 * len(self.counterweights), self._n_out))
        n_b = len(self._joint_ids)
        out[0, :n_b] = tau[idx_v]
        out[0, n_b:] = np.concatenate([data.f[j].linear for j in self._joint_ids])
        bodies = [pin.bodyRegressor(data.v[j], data.a_gf[j]) for j in self._cw_joints]
        regressor = pin.computeJointTorqueRegressor(model, data, q, v, a)
        pin.forwardKinematics(model, data, q)
        for c, (j, phi) in enumerate(zip(self._cw_joints, self._cw_params, strict=True)):
            rows = slice(1 + 3 * c, 4 + 3 * c)
            out[rows, :n_b] = (regressor[idx_v, 10 * (j - 1) : 10 * j] @ phi).T
            force = bodies[c][:3] @ phi  # (3, 3): linear force in joint j's frame
            for b, i in enumerate(self._joint_ids):
                if j in self._subtrees[b]:
                    rotation = data.oMi[i].rotation.T @ data.oMi[j].rotation
                    out[rows, n_b + 3 * b : n_b + 3 * b + 3] = (rotation @ force).T
        return out

    def _point_terms(self, rest_deg: np.ndarray) -> tuple[np.ndarray, ...]:
        """At one grid point of the non-root balanced joints (deg, (n_b - 1,)): K0, Gc, Gs
        (D, 4 n_b), the gravity loads K0 + Gc cos q_root + Gs sin q_root, and the inertial terms
        (n_terms, D, 4 n_b) of ``term_weights``."""
        n_b, root = len(self._joint_ids), self._root
        others = [j for k, j in enumerate(self._joint_ids) if k != root]
        q = self._q_held.copy()
        for j, angle in zip(others, np.radians(rest_deg), strict=True):
            q[self._model.idx_qs[j]] = angle
        zero = np.zeros(n_b)
        gravity = []
        for angle in (0.0, math.pi / 2, math.pi):
            q[self._model.idx_qs[self._joint_ids[root]]] = angle
            gravity.append(self._loads(self._model, self._data, q, zero, zero))
        k0 = (gravity[0] + gravity[2]) / 2
        g_c, g_s = (gravity[0] - gravity[2]) / 2, gravity[1] - k0
        q[self._model.idx_qs[self._joint_ids[root]]] = 0.0
        model, data, unit = self._inertial, self._inertial_data, np.eye(n_b)
        accelerations = [self._loads(model, data, q, zero, unit[k]) for k in range(n_b)]
        squares = [self._loads(model, data, q, unit[k], zero) for k in range(n_b)]
        pairs = []
        for k in range(n_b):
            for m in range(k, n_b):
                if m == k:
                    pairs.append(squares[k])
                else:
                    both = self._loads(model, data, q, unit[k] + unit[m], zero)
                    pairs.append(both - squares[k] - squares[m])
        return k0, g_c, g_s, np.stack(accelerations + pairs)

    def _build_bases(self) -> None:
        model = self._model
        self._cw_joints, self._cw_params = [], []
        for w in self.counterweights:
            frame = model.frames[model.getFrameId(w.link, pin.FrameType.BODY)]
            placement = frame.placement
            origin = placement.act(np.array(w.origin))
            direction = placement.rotation @ np.array(w.direction)
            self._cw_joints.append(int(frame.parentJoint))
            self._cw_params.append(point_mass_parameters(origin, direction))
        self._subtrees = [set(model.subtrees[j]) for j in self._joint_ids]
        rest_grids = [g for k, g in enumerate(self.grids_deg) if k != self._root]
        n_rest, n_states = math.prod(len(g) for g in rest_grids), len(self.reduced_states)
        d = 1 + 3 * len(self.counterweights)
        if n_rest > _MAX_REST_POINTS or n_rest * n_states * self._n_out * d > _MAX_BASIS_VALUES:
            raise GridTooLarge(
                f"{n_rest} grid points of the non-root balanced joints x {n_states} states is too "
                f"many (at most {_MAX_REST_POINTS} points and {_MAX_BASIS_VALUES:.3g} basis "
                "values); use a larger step_deg, narrower limits or fewer balanced joints"
            )
        self.rest_deg = (
            np.array(np.meshgrid(*rest_grids, indexing="ij")).reshape(len(rest_grids), -1).T
            if rest_grids
            else np.zeros((1, 0))
        )
        terms = [self._point_terms(rest) for rest in self.rest_deg]
        self._k0 = np.stack([t[0] for t in terms])  # (R, D, out)
        self._gc = np.stack([t[1] for t in terms])
        self._gs = np.stack([t[2] for t in terms])
        self._terms = np.stack([t[3] for t in terms])  # (R, T, D, out)
        self._root_angles = np.radians(self.grids_deg[self._root])
        self._arc = Arc(self._root_angles)
        self._compact_basis()
        self._kernel = _load_kernel()

    def _compact_basis(self) -> None:
        """The bases of ``_objectives``: ``_basis`` (D, C J R + 2 n_b R) per load component c
        (the torques, then each balanced joint's force axes that are not identically 0), part j
        and rest point r, then the torques' (G_c, G_s) per rest point; ``_force_gravity``
        (D, 2 F R) the force axes' (G_c, G_s), ``_force_reach`` (n_b or 0, D) per balanced joint
        and design quantity the largest norm of its force's G_c, G_s. A state's loads are
        ``_mix`` (S, J) times the parts: the gravity constant and the terms every reduced state
        weighs alike, then one part per other term (or, when that is not fewer, one per
        state); ``_box`` (J - 1,) when the states are every sign of _box_j times part j."""
        n_b, d = len(self._joint_ids), self._k0.shape[1]
        weights = term_weights(self.reduced_states)
        same = np.all(weights == weights[:1], axis=0)
        constant = self._k0 + np.einsum("t,rtdo->rdo", weights[0, same], self._terms[:, same])
        parts = np.concatenate([constant[:, None], self._terms[:, ~same]], axis=1)
        mix = np.hstack([np.ones((len(weights), 1)), weights[:, ~same]])
        if mix.shape[1] >= len(weights):
            parts = np.einsum("st,rtdo->rsdo", weights, self._terms) + self._k0[:, None]
            mix = np.eye(len(weights))
        components, starts, counts = list(range(n_b)), [], []
        if self.reaction_forces:
            for b in range(n_b):
                axes = [
                    n_b + 3 * b + a
                    for a in range(3)
                    if np.any(parts[..., n_b + 3 * b + a])
                    or np.any(self._gc[..., n_b + 3 * b + a])
                    or np.any(self._gs[..., n_b + 3 * b + a])
                ]
                starts.append(len(components))
                counts.append(len(axes))
                components += axes
        gravity = np.stack([self._gc, self._gs], axis=-2)[..., components].transpose(1, 3, 2, 0)
        self._basis = np.hstack(  # (D, C J R + 2 n_b R)
            [
                parts[..., components].transpose(2, 3, 1, 0).reshape(d, -1),
                gravity[:, :n_b].reshape(d, -1),
            ]
        )
        self._blocks = nonzero_blocks(self._basis, len(self.rest_deg))
        forces = gravity[:, n_b:]  # (D, F, 2, R)
        self._force_gravity = forces.reshape(d, -1)
        self._force_reach = np.array(
            [
                np.linalg.norm(forces[:, start - n_b : start - n_b + count], axis=1).max(
                    axis=(1, 2)
                )
                for start, count in zip(starts, counts, strict=True)
            ]
        ).reshape(len(starts), d)
        self._mix = np.ascontiguousarray(mix)
        signs = mix[:, 1:]
        box = np.abs(signs[0]) if len(signs) else np.zeros(0)
        every_sign = len(np.unique(np.sign(signs), axis=0)) == 2 ** signs.shape[1] == len(mix)
        is_box = np.all(mix[:, 0] == 1) and np.all(np.abs(signs) == box) and np.all(box > 0)
        self._box = box if is_box and every_sign else np.zeros(0)
        self._force_start = np.array(starts, dtype=np.intp)
        self._force_count = np.array(counts, dtype=np.intp)

    @cached_property
    def _state_basis(self) -> np.ndarray:
        """(D, out * R * S): each reduced state's loads per design quantity, component-major
        (read by the springs' loads and by ``counterweight_basis``; built on first use)."""
        weights = term_weights(self.reduced_states)
        loads = np.einsum("st,rtdo->dors", weights, self._terms)
        loads += self._k0.transpose(1, 2, 0)[:, :, :, None]
        return loads.reshape(self._k0.shape[1], -1)

    @cached_property
    def _gravity_basis(self) -> np.ndarray:
        """(D, 2 * out * R): the gravity loads' (G_c, G_s) per design quantity (as
        ``_state_basis``, built on first use)."""
        gravity = np.stack([self._gc, self._gs]).transpose(2, 0, 3, 1)  # (D, 2, out, R)
        return gravity.reshape(self._k0.shape[1], -1)

    # --- evaluation -------------------------------------------------------------------------

    @property
    def n_points(self) -> int:
        return int(np.prod([len(g) for g in self.grids_deg])) * len(self.states)

    @property
    def points(self) -> np.ndarray:
        """(n_points, 3 n_b) = (angles [deg], dq [rad/s], ddq [rad/s^2]) of each load row."""
        grid = np.array(np.meshgrid(*self.grids_deg, indexing="ij"))
        angles = grid.reshape(len(self.grids_deg), -1).T
        repeated = np.repeat(angles, len(self.states), axis=0)
        return np.hstack([repeated, np.tile(self.states, (len(angles), 1))])

    def point(self, index: int) -> np.ndarray:
        """Row ``index`` of ``points`` (3 n_b,), without building the table."""
        grid, state = divmod(int(index), len(self.states))
        position = np.unravel_index(grid, [len(g) for g in self.grids_deg])
        angles = [g[i] for g, i in zip(self.grids_deg, position, strict=True)]
        return np.concatenate([np.asarray(angles, dtype=np.float64), self.states[state]])

    def fixed_parameters(self) -> dict[str, float]:
        out = {"step_deg": self.step_deg, "payload_mass": self.payload_mass}
        if self.payload_mass_range is not None:
            out["payload_mass_max"] = self.payload_mass_range[1]
        out |= {f"gravity_{axis}": float(g) for axis, g in zip("xyz", self.gravity, strict=True)}
        for k, joint in enumerate(self.balanced_joints):
            out[f"{joint}.lower_deg"] = float(self.lower_deg[k])
            out[f"{joint}.upper_deg"] = float(self.upper_deg[k])
            out[f"{joint}.max_speed"] = float(self.max_speed[k])
            out[f"{joint}.max_acceleration"] = float(self.max_acceleration[k])
        out |= {f"{joint}.held": value for joint, value in self.held.items()}
        for spring in self.springs:
            for quantity in (q for q in QUANTITIES if q not in spring.free()):
                out[f"{spring.name}.{quantity}"] = spring.bounds(quantity)[0]
        return out

    def fingerprint(self) -> dict[str, object]:
        """The URDF text's SHA-256 and every setting as the model applies it: joints,
        counterweights (direction normalised), payload, gravity, grid, profile, reaction forces;
        springs, a payload range and chosen objectives and limits when there are any."""
        out: dict[str, object] = {
            "urdf_sha256": text_sha256(self.description),
            "balanced_joints": list(self.balanced_joints),
            "held": {joint: float(value) for joint, value in sorted(self.held.items())},
            "counterweights": [
                {
                    "name": w.name,
                    "link": w.link,
                    "origin": floats(w.origin),
                    "direction": floats(w.direction),
                    "position_bounds": floats(w.position_bounds),
                    "mass_bounds": floats(w.mass_bounds),
                }
                for w in self.counterweights
            ],
            "payload_mass": float(self.payload_mass),
            "payload_frame": self.payload_frame if self.payload_mass else "",
            "gravity": floats(self.gravity),
            "step_deg": float(self.step_deg),
            "lower_deg": floats(self.lower_deg),
            "upper_deg": floats(self.upper_deg),
            "max_speed": floats(self.max_speed),
            "max_acceleration": floats(self.max_acceleration),
            "profile": self.profile,
            "reaction_forces": bool(self.reaction_forces),
        }
        if self.springs:
            out["springs"] = [spring_record(s) for s in self.springs]
        if self.payload_mass_range is not None:
            out["payload_mass_range"] = floats(self.payload_mass_range)
            out["payload_frame"] = self.payload_frame
        if self._criteria is not None:
            out["criteria"] = self._criteria.record()
        return out

    def spring_values(self, design: object) -> list[dict[str, Any]]:
        """Each spring's stiffness (N/m), free_length (m), initial_tension (N) and its ends
        (link_a, xyz_a, link_b, xyz_b: link names, points in the links' frames, m) for one design
        (n_variables,)."""
        if self._spring_loads is None:
            return []
        return self._spring_loads.set.spring_values(self.validate(design)[0])

    def counterweight_values(self, design: object) -> list[dict[str, Any]]:
        """Each counterweight's name, link, xyz (its point in the link's frame, m) and mass
        (kg) for one design (n_variables,)."""
        x, c = self.validate(design)[0], len(self.counterweights)
        return [
            {
                "name": w.name,
                "link": w.link,
                "xyz": floats(np.array(w.origin) + x[k] * np.array(w.direction)),
                "mass": float(x[c + k]),
            }
            for k, w in enumerate(self.counterweights)
        ]

    def design_quantities(self, designs: np.ndarray) -> np.ndarray:
        """(n, 1 + 3 C): 1, then m_c, m_c s_c, m_c s_c^2 per counterweight (kg, kg m, kg m^2)."""
        c = len(self.counterweights)
        s, m = designs[:, :c], designs[:, c : 2 * c]
        columns = np.stack([m, m * s, m * s * s], axis=2).reshape(len(designs), 3 * c)
        return np.hstack([np.ones((len(designs), 1)), columns])

    def joint_loads(
        self, designs: object, angles_deg: object, dq: object, ddq: object
    ) -> np.ndarray:
        """Torques (N m) and joint forces (N, in each balanced joint's frame) of each design at
        each state, (n, m, 4 n_b): tau_1..tau_n_b, then F_1 (3), ..., F_n_b (3).

        angles_deg, dq, ddq: (m, n_b) of the balanced joints (the others held).
        """
        q = self.design_quantities(self.validate(designs))
        angles, rates, accelerations = (
            np.atleast_2d(np.asarray(x, dtype=np.float64)) for x in (angles_deg, dq, ddq)
        )
        rest = np.delete(angles, self._root, axis=1)
        root = np.radians(angles[:, self._root])
        weights = term_weights(np.hstack([rates, accelerations]))
        out = np.empty((len(q), len(angles), self._n_out))
        for p in range(len(angles)):
            k0, g_c, g_s, terms = self._point_terms(rest[p])
            basis = k0 + g_c * math.cos(root[p]) + g_s * math.sin(root[p])
            basis = basis + np.tensordot(weights[p], terms, axes=1)
            out[:, p] = q @ basis
        if self._spring_loads is not None:
            out += self._spring_loads.joint_loads(self.validate(designs), angles)
        return out

    def _objectives(self, q: np.ndarray) -> np.ndarray:
        """Objectives of design quantities q (n, D), max over the root's grid in closed form:
        at each rest point and state a load is K + G_c cos q_root + G_s sin q_root, its max over
        the grid is at the grid angle nearest to (G_c, G_s), which is needed only where an upper
        bound (|G| added to K, (|L| + |G|)^2 for a force) reaches the best value (compiled in
        ``urdf_kernel`` when numba is installed)."""
        n, n_b = len(q), len(self._joint_ids)
        out = np.empty((n, self.n_objectives))
        arc, n_rest, n_parts = self._arc, len(self.rest_deg), self._mix.shape[1]
        if self._kernel is not None:
            self._kernel(
                q, self._basis, self._blocks, self._force_gravity, self._force_reach, self._mix,
                self._box, n_rest, n_b, self._force_start, self._force_count, arc.cos, arc.sin,
                arc.lower, arc.scale, out,
            )  # fmt: skip
            return out
        loads = q @ self._basis
        n_components = n_b + int(self._force_count.sum())
        split = n_components * n_parts * n_rest
        parts = loads[:, :split].reshape(n, n_components, n_parts, n_rest)
        states = parts.transpose(0, 1, 3, 2) @ self._mix.T  # (n, C, R, S)
        gravity = np.concatenate([loads[:, split:], q @ self._force_gravity], axis=1)
        gravity = gravity.reshape(n, n_components, 2, n_rest)
        g_c, g_s = gravity[:, :, 0], gravity[:, :, 1]
        for b in range(n_b):
            high = states[:, b].max(axis=2) + arc.support(g_c[:, b], g_s[:, b])
            low = arc.support(-g_c[:, b], -g_s[:, b]) - states[:, b].min(axis=2)
            out[:, b] = np.maximum(high, low).max(axis=1)
        for b, (start, count) in enumerate(zip(self._force_start, self._force_count, strict=True)):
            axes = slice(start, start + count)
            force, f_c, f_s = states[:, axes], g_c[:, axes], g_s[:, axes]
            squared = 2 * arc.support(
                np.einsum("nkrs,nkr->nrs", force, f_c), np.einsum("nkrs,nkr->nrs", force, f_s)
            )
            squared += (force * force).sum(axis=1) + (f_c * f_c).sum(axis=1)[..., None]
            out[:, n_b + b] = np.sqrt(np.maximum(squared.reshape(n, -1).max(axis=1), 0.0))
        return out

    def balanced_torques(self, design: np.ndarray) -> np.ndarray:
        """The balanced joints' torques of one design (n_variables,) at every point,
        (n_points, n_balanced) in N m: the first columns of its loads, computed alone."""
        designs = np.asarray(design, dtype=np.float64).reshape(1, self.n_variables)
        n_b = len(self._joint_ids)
        if self._criteria is None and self._payload_ends is None and self._spring_loads is None:
            return self._point_loads(self.design_quantities(designs), torques_only=True)[0]
        loads = self.evaluate(designs, return_loads=True).loads
        assert loads is not None  # asked for
        return loads[0, :, :n_b]

    def _point_loads(self, q: np.ndarray, torques_only: bool = False) -> np.ndarray:
        """Per-point torques and |forces| of design quantities q (n, D), (n, n_points, k)
        (only the torques, k = n_balanced, with ``torques_only``), computed in blocks of
        root-joint angles (temporaries of about _CHUNK_BYTES)."""
        n, n_b, n_states = len(q), len(self._joint_ids), len(self.states)
        kept = slice(0, n_b if torques_only else self._n_out)
        full = np.einsum("st,rtdo->rsdo", term_weights(self.states), self._terms[..., kept])
        full += self._k0[:, None, :, kept]
        inertial = np.einsum("nd,rsdo->nrso", q, full)[:, None]
        g_c = np.einsum("nd,rdo->nro", q, self._gc[..., kept])[:, None, :, None]
        g_s = np.einsum("nd,rdo->nro", q, self._gs[..., kept])[:, None, :, None]
        rest_shape = [len(g) for k, g in enumerate(self.grids_deg) if k != self._root]
        grid_shape = [len(g) for g in self.grids_deg]
        width = n_b if torques_only else self.n_objectives
        out = np.empty((n, *grid_shape, n_states, width))
        root_first = np.moveaxis(out, 1 + self._root, 1)
        per_angle = 8 * 3 * inertial.size
        block = max(1, int(_CHUNK_BYTES // per_angle))
        for start in range(0, len(self._root_angles), block):
            angles = self._root_angles[start : start + block].reshape(1, -1, 1, 1, 1)
            loads = inertial + np.cos(angles) * g_c + np.sin(angles) * g_s
            loads = loads.reshape(n, -1, *rest_shape, n_states, kept.stop)
            target = root_first[:, start : start + block]
            target[..., :n_b] = loads[..., :n_b]
            if self.reaction_forces and not torques_only:
                forces = loads[..., n_b:].reshape(*loads.shape[:-1], n_b, 3)
                target[..., n_b:] = np.linalg.norm(forces, axis=-1)
        return out.reshape(n, -1, width)

    def _evaluate(self, designs: np.ndarray, return_loads: bool) -> Evaluation:
        if self._criteria is not None:
            return self._criteria.evaluate(designs, return_loads)
        if self._payload_ends is not None:
            return self._payload_ends.evaluate(designs, return_loads)
        if self._spring_loads is not None:
            return self._spring_loads.evaluate(designs, return_loads)
        q = self.design_quantities(designs)
        columns = self._basis.shape[1] + self._force_gravity.shape[1]
        per_design = 8 * columns * (1 if self._kernel is not None else 3)
        chunk = max(1, int(_CHUNK_BYTES // per_design))
        objectives = np.concatenate(
            [self._objectives(q[i : i + chunk]) for i in range(0, len(q), chunk)]
        )
        loads = None
        if return_loads:
            per_point = 8 * self.n_points * self.n_objectives
            step = max(1, int(_CHUNK_BYTES // per_point))
            loads = np.concatenate(
                [self._point_loads(q[i : i + step]) for i in range(0, len(q), step)]
            )
        return Evaluation(objectives, self.bounds_violation(designs), loads)

    # --- the linear structure, read-only (exact optima and lower bounds) --------------------

    def counterweight_basis(self, max_values: int = 20_000_000) -> CounterweightBasis:
        """The loads as a ``CounterweightBasis``: points = root angles x grid points of the other
        balanced joints x extreme states; components: the balanced joints' torques, then with
        reaction_forces their joint forces (3 each). The root angles are thinned (complete
        False) when the array would exceed ``max_values`` floats. Raises UrdfInputError for a
        model with springs (their loads are not in the basis)."""
        if getattr(self, "springs", ()):
            raise UrdfInputError("the counterweight basis does not hold the springs' loads")
        d, n_b = self._state_basis.shape[0], len(self._joint_ids)
        n_rest, n_states = len(self.rest_deg), len(self.reduced_states)
        kept = list(range(self._n_out if self.reaction_forces else n_b))
        state = self._state_basis.reshape(d, self._n_out, n_rest, n_states)[:, kept]
        gravity = self._gravity_basis.reshape(d, 2, self._n_out, n_rest)[:, :, kept]
        per_angle = n_rest * n_states * len(kept) * d
        keep = strided(len(self._root_angles), max(2, max_values // max(1, per_angle)))
        angles = self._root_angles[keep][:, None, None, None, None]
        g_c = gravity[:, 0].transpose(2, 1, 0)[None, :, None]
        g_s = gravity[:, 1].transpose(2, 1, 0)[None, :, None]
        loads = state.transpose(2, 3, 1, 0)[None] + np.cos(angles) * g_c + np.sin(angles) * g_s
        groups: list[tuple[int, ...]] = [(b,) for b in range(n_b)]
        if self.reaction_forces:
            groups += [tuple(range(n_b + 3 * b, n_b + 3 * b + 3)) for b in range(n_b)]
        return CounterweightBasis(
            loads=loads.reshape(-1, len(kept), d),
            groups=tuple(groups),
            position_bounds=np.array([w.position_bounds for w in self.counterweights]),
            mass_bounds=np.array([w.mass_bounds for w in self.counterweights]),
            static=not (np.any(self.max_speed > 0) or np.any(self.max_acceleration > 0)),
            complete=len(keep) == len(self._root_angles),
        )

    # --- export -----------------------------------------------------------------------------

    def urdf_equivalent(self) -> UrdfModel:
        """The ``urdf`` model that evaluates this one's designs: itself."""
        return self
