"""PUMA-560 two-link arm with counterweights: joint torques and joint forces, exact and vectorised.

A planar arm in a vertical plane (x horizontal, y up, gravity -g y). Joint 1 is fixed; theta1 is
link 1's angle from the horizontal, theta2 link 2's angle relative to link 1. Link i carries its
mass m_i as a point at e_i from its joint with centroidal inertia J_i; link 2 carries the payload
m3 at its end L2; counterweight x3 sits at distance x1 behind joint 1 on link 1's extension, x4
at x2 behind joint 2 on link 2's extension. Per design the arm reduces to seven quantities
(``design_quantities``), and every load is linear in them, so a population is evaluated as a
matrix product against per-state bases (``load_basis``).

With u1, n1 (u2, n2) the unit vectors along and normal to link 1 (2), c2, s2 = cos, sin theta2,
c1 = cos theta1, c12 = cos(theta1 + theta2), w = (w1, w2) the joint rates, a = (a1, a2) the joint
accelerations, W = w1 + w2, A = a1 + a2:

  tau2 = I2 A + L1 S2 c2 a1 + L1 S2v s2 w1^2 + g S2 c12
  tau1 = (I1 + I2 + M2 L1^2 + 2 L1 S2 c2) a1 + (I2 + L1 S2 c2) a2
         - L1 S2v s2 (2 w1 w2 + w2^2) + g (S1 + M2 L1) c1 + g S2 c12
  F2   = M2 L1 (a1 n1 - w1^2 u1) + S2 A n2 - S2v W^2 u2 + g M2 y     (force of link 1 on link 2)
  F1   = F2 + S1 (a1 n1 - w1^2 u1) + g M1 y                            (force of the base on link 1)

I1, I2 are the link inertias about their joints, S1, S2 the first moments of mass along the links,
M1, M2 the link masses (counterweights and payload included). S2v = S2 in the exact physics; the
literature-reproduction variant "koski1990" takes S2v = m2 e2 + m3 L2 + x4 x2, i.e. the link-2
counterweight's velocity-squared inertial force as if it sat at +x2 (see docs/puma560_model.md).

Objectives: f1, f2 = max |tau1|, |tau2|; f3, f4 = max |F1|, |F2| over the joint grid and the
velocity/acceleration states. The max over theta1 is taken in closed form: at fixed theta2 and
state every load is K + G . (cos theta1, sin theta1) (a force, in link-1 axes: |F|^2 = |H|^2 +
(g M)^2 + 2 g M H . (sin theta1, cos theta1)), and the max of a linear form over the grid's unit
vectors is at the grid angle nearest to the form's direction. The work per design is
O(n_theta2 x n_states) and the result equals the brute-force max over the grid to rounding.
That nearest angle (an atan2) is needed only where an upper bound of the value (|G| added to a
torque's constant part, (|H| + |W|)^2 for a force) can reach the exact value at the column of
the largest bound: a few columns per design. Engines: "numba" (a compiled loop per design,
``puma560_kernel``, default when numba is installed) and "numpy"; both give the same maxima.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from balancing_ros.models import puma560_table1
from balancing_ros.models.base import (
    BalancingModel,
    Evaluation,
    ModelInputError,
    check_parameters,
    parameters_as_dict,
)
from balancing_ros.models.counterweight_basis import CounterweightBasis, strided
from balancing_ros.models.grid import (
    ANGLE_TOL,
    PROFILES,
    Arc,
    check_grid_size,
    joint_grid,
    profile_states,
)
from balancing_ros.models.spec import ModelSpec, Setting, Values

ENGINES = ("auto", "numpy", "numba")
VARIANTS = ("exact", "koski1990")
WORLD_LOAD_NAMES = ("tau1", "tau2", "F1x", "F1y", "F2x", "F2y")
_CHUNK_BYTES = 20e6  # per population chunk (1-degree grid: 31 designs, work arrays near cache size)
_POINTS_PER_CHUNK = 50_000


@dataclass(frozen=True)
class PUMA560Params:
    """Fixed data of the arm (eq. 8 of the paper); SI units, joint limits in degrees.

    g is not printed in the paper; 9.81 m/s^2 reproduces Table 1.
    """

    m1: float = 17.0
    m2: float = 6.0
    m3: float = 2.0
    l1: float = 0.43
    l2: float = 0.43
    e1: float = 0.07
    e2: float = 0.14
    j1: float = 0.2619
    j2: float = 0.0924
    g: float = 9.81
    theta1_min_deg: float = -40.0
    theta1_max_deg: float = 220.0
    theta2_min_deg: float = -140.0
    theta2_max_deg: float = 140.0
    dq1_max: float = 2.0
    dq2_max: float = 4.0
    ddq1_max: float = 10.0
    ddq2_max: float = 20.0

    def __post_init__(self) -> None:
        check_parameters(
            self,
            non_negative=("m1", "m2", "m3", "j1", "j2", "g"),
            positive=("l1", "l2", "dq1_max", "dq2_max", "ddq1_max", "ddq2_max"),
        )


def design_quantities(
    designs: np.ndarray, params: PUMA560Params, variant: str = "exact"
) -> np.ndarray:
    """The seven quantities (I1, S1, M1, I2, S2, M2, S2v) of each design, shape (n, 7).

    designs: (n, 4) = (x1 [m], x2 [m], x3 [kg], x4 [kg]). Units: kg m^2, kg m, kg.
    """
    _check_choice("variant", variant, VARIANTS)
    p = params
    x1, x2, x3, x4 = designs.T
    s0 = p.m2 * p.e2 + p.m3 * p.l2
    s2 = s0 - x4 * x2
    s2v = s2 if variant == "exact" else s0 + x4 * x2
    return np.stack(
        [
            p.j1 + p.m1 * p.e1**2 + x3 * x1**2,
            p.m1 * p.e1 - x3 * x1,
            p.m1 + x3,
            p.j2 + p.m2 * p.e2**2 + p.m3 * p.l2**2 + x4 * x2**2,
            s2,
            p.m2 + p.m3 + x4,
            s2v,
        ],
        axis=1,
    )


def load_basis(
    theta1: np.ndarray, theta2: np.ndarray, dq: np.ndarray, ddq: np.ndarray, params: PUMA560Params
) -> np.ndarray:
    """Loads per unit of each design quantity, shape (m, 6, 7).

    theta1, theta2: (m,) joint angles in rad; dq, ddq: (m, 2) joint rates in rad/s and
    accelerations in rad/s^2. Axis 1 is (tau1, tau2, F1x, F1y, F2x, F2y) in N m and N (world
    frame), axis 2 the quantities of ``design_quantities``.
    """
    L1, g = params.l1, params.g
    c1, s1 = np.cos(theta1), np.sin(theta1)
    c2, s2 = np.cos(theta2), np.sin(theta2)
    c12, s12 = np.cos(theta1 + theta2), np.sin(theta1 + theta2)
    w1, w2 = dq[:, 0], dq[:, 1]
    a1, a2 = ddq[:, 0], ddq[:, 1]
    ww, aa = (w1 + w2) ** 2, a1 + a2
    zero = np.zeros_like(theta1)
    # link-1 motion per unit first moment: a1 n1 - w1^2 u1
    k1x, k1y = -a1 * s1 - w1**2 * c1, a1 * c1 - w1**2 * s1
    rows = {
        "tau1": (
            a1,
            g * c1,
            zero,
            aa,
            L1 * c2 * (2 * a1 + a2) + g * c12,
            L1**2 * a1 + g * L1 * c1,
            -L1 * s2 * (2 * w1 * w2 + w2**2),
        ),
        "tau2": (zero, zero, zero, aa, L1 * c2 * a1 + g * c12, zero, L1 * s2 * w1**2),
        "F2x": (zero, zero, zero, zero, -aa * s12, L1 * k1x, -ww * c12),
        "F2y": (zero, zero, zero, zero, aa * c12, L1 * k1y + g, -ww * s12),
    }
    f2x, f2y = rows["F2x"], rows["F2y"]
    rows["F1x"] = (zero, k1x, zero, *f2x[3:])
    rows["F1y"] = (zero, k1y, zero + g, *f2y[3:])
    return np.stack([np.stack(rows[name], axis=-1) for name in WORLD_LOAD_NAMES], axis=1)


def joint_loads(
    designs: np.ndarray,
    theta1: np.ndarray,
    theta2: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    params: PUMA560Params | None = None,
    variant: str = "exact",
) -> np.ndarray:
    """Joint torques and joint forces of each design at each state, shape (n, m, 6).

    designs: (n, 4); theta1, theta2: (m,) in rad; dq, ddq: (m, 2). Components (tau1, tau2, F1x,
    F1y, F2x, F2y): torques in N m, force of the base on link 1 and of link 1 on link 2 in N.
    """
    params = params or PUMA560Params()
    q = design_quantities(np.asarray(designs, dtype=np.float64).reshape(-1, 4), params, variant)
    basis = load_basis(
        np.asarray(theta1), np.asarray(theta2), np.asarray(dq), np.asarray(ddq), params
    )
    return np.einsum("nk,mlk->nml", q, basis)


def load_magnitudes(loads: np.ndarray) -> np.ndarray:
    """(tau1, tau2, |F1|, |F2|) from loads (..., 6) of ``joint_loads``, shape (..., 4)."""
    return np.stack(
        [
            loads[..., 0],
            loads[..., 1],
            np.hypot(loads[..., 2], loads[..., 3]),
            np.hypot(loads[..., 4], loads[..., 5]),
        ],
        axis=-1,
    )


def velocity_states(profile: str, params: PUMA560Params) -> np.ndarray:
    """Joint rate/acceleration states (dq1, dq2, ddq1, ddq2) of a profile, shape (s, 4).

    "trapezoidal": every sign combination of the maxima (16 states: both joints accelerating or
    decelerating at full speed, in both directions). "trapezoidal_phases": each joint in any
    phase of its trapezoid, dq in {-v, 0, v} x ddq in {-a, 0, a} (81 states).
    """
    _check_choice("profile", profile, PROFILES)
    p = params
    return profile_states(
        profile, np.array([p.dq1_max, p.dq2_max]), np.array([p.ddq1_max, p.ddq2_max])
    )


def equivalent_states(states: np.ndarray, mirror: bool) -> np.ndarray:
    """One representative of each class of states giving the same load magnitudes, (r, 4).

    The loads are even in the joint rates, so (dq, ddq) ~ (-dq, ddq). With ``mirror`` (a grid
    symmetric under theta1 -> 180 deg - theta1, theta2 -> -theta2, which reflects the arm in the
    vertical axis and negates all rates) also (dq, ddq) ~ (dq, -ddq).
    """
    dq1, dq2, a1, a2 = states.T
    keys = np.stack([dq1**2, dq2**2, dq1 * dq2, a1, a2], axis=1)
    if mirror:
        leading = np.where(a1 != 0, a1, a2)
        keys[:, 3:] *= np.where(leading < 0, -1.0, 1.0)[:, None]
    _, first = np.unique(np.round(keys, 12), axis=0, return_index=True)
    return states[np.sort(first)]


def _check_choice(name: str, value: object, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ModelInputError(f"unknown {name} {value!r}; choose one of {', '.join(choices)}")


def _load_kernel() -> Callable[..., Any] | None:
    """``puma560_kernel.objectives`` when numba is installed, else None."""
    try:
        from balancing_ros.models.puma560_kernel import objectives
    except ImportError:
        return None
    return objectives


def _row_max(
    exact: Callable[[np.ndarray, np.ndarray], np.ndarray],
    top: np.ndarray,
    candidates: Callable[[np.ndarray], np.ndarray],
) -> np.ndarray:
    """Row max of values known exactly only through ``exact(rows, columns)``, shape (n,).

    top (n,): a column per row whose exact value is a lower bound of the row max;
    candidates(lower) (n, c): True wherever a value may exceed ``lower`` (n,) (from an upper
    bound of every value). Only the candidates are evaluated exactly: usually a few per row.
    """
    lower = exact(np.arange(len(top)), top)
    r, c = np.nonzero(candidates(lower))
    np.maximum.at(lower, r, exact(r, c))
    return lower


class PUMA560Model(BalancingModel):
    """Counterweight balancing of the PUMA-560's first two links (Koski and Osyczka 1990).

    step_deg: grid step of both joints in degrees (20 as in the paper's GA; Table 1's values come
    from a 1-degree grid); both joint limits are always grid points. profile: "trapezoidal" (16
    states) or "trapezoidal_phases" (81 states), see ``velocity_states``. variant: "exact"
    (rigid-body dynamics) or "koski1990" (a literature-reproduction mode that is not physics).
    Loads, when asked: (n, n_grid * n_states, 4) = (tau1 [N m], tau2 [N m], |F1| [N], |F2| [N]),
    point-major in the order of ``points``; torques are signed. engine: "auto" (numba when
    installed, else numpy), "numpy" or "numba" (``engine`` tells which one is used).
    """

    name = "puma560"
    variable_names = ("x1", "x2", "x3", "x4")
    units = ("m", "m", "kg", "kg")
    objective_names = (
        "f1_max_torque_joint1_Nm",
        "f2_max_torque_joint2_Nm",
        "f3_max_force_joint1_N",
        "f4_max_force_joint2_N",
    )
    objective_units = ("N m", "N m", "N", "N")
    load_names = ("M1", "M2", "R1", "R2")
    lower_bounds = np.array([0.0, 0.0, 0.0, 0.0])
    upper_bounds = np.array([0.2, 0.2, 35.0, 15.0])

    def __init__(
        self,
        step_deg: float = 20.0,
        profile: str = "trapezoidal",
        variant: str = "exact",
        params: PUMA560Params | None = None,
        engine: str = "auto",
    ) -> None:
        _check_choice("engine", engine, ENGINES)
        self._kernel = _load_kernel() if engine in ("auto", "numba") else None
        if engine == "numba" and self._kernel is None:
            raise ModelInputError("engine='numba' needs the numba package")
        self.engine = "numba" if self._kernel is not None else "numpy"
        try:
            step = float(step_deg)
        except (TypeError, ValueError):
            raise ModelInputError(f"step_deg must be a number, got {step_deg!r}") from None
        _check_choice("profile", profile, PROFILES)
        _check_choice("variant", variant, VARIANTS)
        if params is not None and not isinstance(params, PUMA560Params):
            raise ModelInputError(f"params must be a PUMA560Params, got {type(params).__name__}")
        self.params = params or PUMA560Params()
        p = self.params
        if not p.theta1_max_deg - p.theta1_min_deg < 360.0:
            raise ModelInputError("the theta1 range must span less than 360 degrees")
        self.step_deg, self.profile, self.variant = step, profile, variant
        self._urdf_twin: BalancingModel | None = None  # urdf_equivalent, once built
        check_grid_size(
            (p.theta1_min_deg, p.theta2_min_deg), (p.theta1_max_deg, p.theta2_max_deg), step
        )
        self.theta1_deg = joint_grid(p.theta1_min_deg, p.theta1_max_deg, step)
        self.theta2_deg = joint_grid(p.theta2_min_deg, p.theta2_max_deg, step)
        self.states = velocity_states(profile, p)
        self.mirror_symmetric = bool(
            np.allclose(self.theta1_deg + self.theta1_deg[::-1], 180.0, atol=ANGLE_TOL)
            and np.allclose(self.theta2_deg + self.theta2_deg[::-1], 0.0, atol=ANGLE_TOL)
        )
        self.reduced_states = equivalent_states(self.states, self.mirror_symmetric)
        self._arc = Arc(np.radians(self.theta1_deg))
        gravity, inertial = self._theta2_bases()
        # one matrix (7, 6 r n2 + 4 n2): the inertial bases, then the gravity bases
        self._basis = np.concatenate([*inertial, *gravity], axis=1)
        self._n_state_columns = inertial.shape[2]

    @property
    def n_points(self) -> int:
        return len(self.theta1_deg) * len(self.theta2_deg) * len(self.states)

    @property
    def points(self) -> np.ndarray:
        """(n_points, 6) = (theta1 [deg], theta2 [deg], dq1, dq2, ddq1, ddq2) of each load row."""
        t1, t2 = np.meshgrid(self.theta1_deg, self.theta2_deg, indexing="ij")
        angles = np.repeat(np.stack([t1.ravel(), t2.ravel()], axis=1), len(self.states), axis=0)
        return np.hstack([angles, np.tile(self.states, (t1.size, 1))])

    def fixed_parameters(self) -> dict[str, float]:
        return parameters_as_dict(self.params)

    def fingerprint(self) -> dict[str, Any]:
        """Grid step and sizes, profile, variant, the kernel in use and every fixed parameter."""
        return {
            "step_deg": self.step_deg,
            "grid": [len(self.theta1_deg), len(self.theta2_deg)],
            "profile": self.profile,
            "variant": self.variant,
            "engine": self.engine,
            "fixed_parameters": parameters_as_dict(self.params),
        }

    def _theta2_bases(self) -> tuple[np.ndarray, np.ndarray]:
        """Bases of the theta1-free parts of the loads.

        Gravity torques G_c cos theta1 + G_s sin theta1 per theta2: (4, 7, n2) for (Gc1, Gs1,
        Gc2, Gs2). Inertial loads per (reduced state, theta2), state-major: (6, 7, r * n2), for
        (K1, K2, H1u, H1n, H2u, H2n), the torques and the forces in link-1 axes (along, normal)
        without gravity. At theta1 = 0 the link-1 axes are the world axes.
        """
        theta2, states = np.radians(self.theta2_deg), self.reduced_states
        zero, quarter = np.zeros_like(theta2), np.full_like(theta2, np.pi / 2)
        rest = np.zeros((len(theta2), 2))
        g_c = load_basis(zero, theta2, rest, rest, self.params)[:, :2]
        g_s = load_basis(quarter, theta2, rest, rest, self.params)[:, :2]
        gravity = np.stack([g_c[:, 0], g_s[:, 0], g_c[:, 1], g_s[:, 1]]).transpose(0, 2, 1)
        t2 = np.tile(theta2, len(states))
        st = np.repeat(states, len(theta2), axis=0)
        rest = np.zeros_like(st[:, :2])
        inertial = load_basis(0 * t2, t2, st[:, :2], st[:, 2:], self.params) - load_basis(
            0 * t2, t2, rest, rest, self.params
        )
        inertial = inertial.transpose(1, 2, 0).copy()
        return gravity.copy(), inertial

    def _objectives(self, q: np.ndarray) -> np.ndarray:
        """Objectives of design quantities q (n, 7), max over theta1 in closed form, (n, 4).

        Both torques are handled as 2 n rows (design, joint), both forces likewise. With the
        numba engine the same maxima come from ``puma560_kernel.objectives``.
        """
        n, n2, c = len(q), len(self.theta2_deg), self._n_state_columns
        loads = q @ self._basis
        if self._kernel is not None:
            out = np.empty((n, 4))
            weight = self.params.g * np.stack([q[:, 2] + q[:, 5], q[:, 5]], axis=1)
            a = self._arc
            self._kernel(loads, weight, a.cos, a.sin, a.lower, a.scale, n2, c, out)
            return out
        torque = loads[:, : 2 * c].reshape(n, 2, -1, n2)  # (design, joint, state, theta2)
        force = loads[:, 2 * c : 6 * c].reshape(n, 2, 2, c)  # (design, joint, u/n, column)
        gravity = loads[:, 6 * c :].reshape(n, 2, 2, n2)  # (design, joint, cos/sin, theta2)
        arc, out = self._arc, np.empty((n, 4))

        # max |torque| = the larger of max(torque) and max(-torque): both halves at once; at
        # fixed theta2 and state, torque = const + (G_c, G_s) . (cos theta1, sin theta1)
        const = np.concatenate([torque.max(axis=2), -torque.min(axis=2)], axis=2)
        const = const.reshape(2 * n, 2 * n2)
        g_c = np.concatenate([gravity[:, :, 0], -gravity[:, :, 0]], axis=2).reshape(2 * n, -1)
        g_s = np.concatenate([gravity[:, :, 1], -gravity[:, :, 1]], axis=2).reshape(2 * n, -1)
        bound = np.sqrt(g_c * g_c + g_s * g_s)
        bound += const

        def torque_exact(r: np.ndarray, k: np.ndarray) -> np.ndarray:
            return const[r, k] + arc.support(g_c[r, k], g_s[r, k])

        def torque_candidates(lower: np.ndarray) -> np.ndarray:
            margin = 1e-13 * (np.abs(lower) + bound.max(axis=1))
            return bound >= (lower - margin)[:, None]

        top = bound.argmax(axis=1)
        out[:, :2] = _row_max(torque_exact, top, torque_candidates).reshape(n, 2)

        # |F|^2 = |H|^2 + W^2 + 2 S, S the support of W (hn, hu) over theta1 (W = g mass);
        # |F| <= |H| + |W|, so only columns with |H| >= sqrt(lower) - |W| can hold the max
        hu, hn = force[:, :, 0], force[:, :, 1]
        h2 = hu * hu
        h2 += hn * hn
        h2 = h2.reshape(2 * n, c)
        weight = self.params.g * np.stack([q[:, 2] + q[:, 5], q[:, 5]], axis=1).ravel()

        def force_exact(r: np.ndarray, k: np.ndarray) -> np.ndarray:
            i, j, w = r // 2, r % 2, weight[r]
            support = arc.support(2.0 * w * force[i, j, 1, k], 2.0 * w * force[i, j, 0, k])
            return h2[r, k] + w * w + support

        def force_candidates(lower: np.ndarray) -> np.ndarray:
            reach = np.sqrt(np.maximum(lower, 0.0)) * (1.0 - 1e-12) - np.abs(weight)
            np.maximum(reach, 0.0, out=reach)
            return h2 >= (reach * reach)[:, None]

        squared = _row_max(force_exact, h2.argmax(axis=1), force_candidates)
        out[:, 2:] = np.sqrt(np.maximum(squared, 0.0)).reshape(n, 2)
        return out

    def _loads(self, q: np.ndarray) -> np.ndarray:
        """Per-point (tau1, tau2, |F1|, |F2|) of design quantities q (n, 7), (n, n_points, 4)."""
        pts, out = self.points, np.empty((len(q), self.n_points, 4))
        for start in range(0, len(pts), _POINTS_PER_CHUNK):
            chunk = pts[start : start + _POINTS_PER_CHUNK]
            basis = load_basis(
                np.radians(chunk[:, 0]),
                np.radians(chunk[:, 1]),
                chunk[:, 2:4],
                chunk[:, 4:6],
                self.params,
            )
            loads = (q @ basis.reshape(-1, 7).T).reshape(len(q), len(chunk), 6)
            out[:, start : start + len(chunk)] = load_magnitudes(loads)
        return out

    def urdf_equivalent(self) -> BalancingModel:
        """The ``urdf`` model on config/puma560_two_link.urdf with this model's designs and loads
        (``models/puma560_urdf.py``), built once (it can take a good part of a short run);
        raises ModelInputError when no URDF gives them."""
        from balancing_ros.models.puma560_urdf import urdf_model

        if self._urdf_twin is None:
            self._urdf_twin = urdf_model(self)
        return self._urdf_twin

    def _evaluate(self, designs: np.ndarray, return_loads: bool) -> Evaluation:
        q = design_quantities(designs, self.params, self.variant)
        per_design = 8 * 10 * self._basis.shape[1]
        chunk = max(1, int(_CHUNK_BYTES // per_design))
        objectives = np.concatenate(
            [self._objectives(q[i : i + chunk]) for i in range(0, len(q), chunk)]
        )
        loads = self._loads(q) if return_loads else None
        return Evaluation(objectives, self.bounds_violation(designs), loads)

    # --- the linear structure, read-only (lower bounds) ----------------------------------------

    def counterweight_basis(self, max_values: int = 8_000_000) -> CounterweightBasis:
        """The loads as a ``CounterweightBasis``: points = theta1 x theta2 grid x the reduced
        states, components (tau1, tau2, F1x, F1y, F2x, F2y), z = (1, x3, x3 x1, x3 x1^2, x4,
        x4 x2, x4 x2^2); theta1 thinned (complete False) above ``max_values`` floats."""
        p, states = self.params, self.reduced_states
        per_angle = len(self.theta2_deg) * len(states) * 6 * 7
        keep = strided(len(self.theta1_deg), max(2, max_values // per_angle))
        t1, t2, st = np.meshgrid(
            np.radians(self.theta1_deg[keep]),
            np.radians(self.theta2_deg),
            np.arange(len(states)),
            indexing="ij",
        )
        rates = states[st.ravel()]
        basis = load_basis(t1.ravel(), t2.ravel(), rates[:, :2], rates[:, 2:], p)
        s0 = p.m2 * p.e2 + p.m3 * p.l2
        to_q = np.zeros((7, 7))  # q = to_q @ z
        to_q[:, 0] = design_quantities(np.zeros((1, 4)), p, self.variant)[0]
        to_q[0, 3], to_q[1, 2], to_q[2, 1] = 1.0, -1.0, 1.0
        to_q[3, 6], to_q[4, 5], to_q[5, 4] = 1.0, -1.0, 1.0
        to_q[6, 5] = -1.0 if self.variant == "exact" else 1.0
        to_q[6, 0] = s0
        return CounterweightBasis(
            loads=basis @ to_q,
            groups=((0,), (1,), (2, 3), (4, 5)),
            position_bounds=np.stack([self.lower_bounds[:2], self.upper_bounds[:2]], axis=1),
            mass_bounds=np.stack([self.lower_bounds[2:], self.upper_bounds[2:]], axis=1),
            static=False,
            complete=len(keep) == len(self.theta1_deg),
        )


def _build(case: int, values: Values) -> PUMA560Model:
    return PUMA560Model(
        step_deg=values["step_deg"],
        variant=values["variant"],
        params=SPEC.fixed_parameters(values),
        engine=values["engine"],
    )


def _default_ideal(model: BalancingModel) -> str:
    """Table 1's f0 for the paper's arm (its fixed parameters), else the model's own.

    Table 1's f0 is free and reproduces the paper's criterion, but it is the ideal of the
    authors' model: on the exact physics f2 goes below the printed f0_2 = 29.59 N m (the GA's
    f2-optimal design gives 25.7 N m), and since eqs. (12)-(14) take |f0_i - f_i|, designs beating
    f0_i are penalised. Pass ideal="model" when a weight vector favours f2 that strongly.
    """
    paper = parameters_as_dict(PUMA560Params())
    return "table1" if model.fixed_parameters() == paper else "model"


SPEC = ModelSpec(
    name="puma560",
    summary="PUMA-560 counterweights (second seed): max torques and joint forces, 4 objectives",
    construct=PUMA560Model,
    build=_build,
    cases=(0,),
    # case_id 1 names the one case, so a configuration made for another model's default case 1
    # stays valid when its model becomes this one
    case_aliases={1: 0},
    settings=(
        Setting(
            "step_deg",
            "double",
            20.0,
            "PUMA-560 joint-angle grid step in degrees (20 as in the paper's GA)",
            low=0.25,
            high=60.0,
        ),
        Setting(
            "variant",
            "string",
            "exact",
            "PUMA-560 dynamics: 'exact' or 'koski1990' (literature reproduction)",
        ),
        Setting(
            "engine",
            "string",
            "auto",
            "PUMA-560 objective kernel: 'auto' (numba when installed), 'numpy' or 'numba'",
        ),
    ),
    params_type=PUMA560Params,
    # above every value in Table 1: N m, N m, N, N
    reference_point=(250.0, 50.0, 1000.0, 500.0),
    published_ideals={"table1": tuple(float(v) for v in puma560_table1.TABLE1_IDEAL)},
    default_ideal=_default_ideal,
    front_weights={"table1": puma560_table1.weight_vectors()},
)
"""The registry's entry: ``puma560.step_deg``, ``puma560.variant``, ``puma560.engine``,
``puma560.params.*``."""
