"""APR 20 spring balancing (Rao and Waghmare, first seed, section 3; after Segla 1998).

The robot reduces to a planar 2-DOF mechanism whose gripper joint C moves in the rectangle
E'F'G'H'. Two spring mechanisms (spring 1 on link 5, spring 2 on link 7 through a belt) are
designed so that the force F = (Fx, Fy) that must act on C to hold the robot is small over the
workspace; the objective is its mean magnitude fav (eq. 5).

The equations are the exact-statics reading of the OCR'd eqs. (6)-(24) given in issue 3 (two
signs of the printed text corrected, eq. 24 repaired); ``docs/apr20_model.md`` lists them and
the corrections. The forces equal the virtual-work forces J^-T grad V of the mechanism's
potential energy ``potential_energy`` (test/test_apr20.py shows it to 2e-13 of |F| at worst).

Vectorisation: the forces are written without any per-element trigonometry. With
psi1 = phi1 + phi10 and chi = 3 pi/2 - phi20 - (phi1 - phi2), every cosine or sine of a sum splits
into a design-only factor (cos/sin phi10, cos/sin phi20) times a point-only factor (cos/sin phi1,
cos/sin(phi1 - phi2), precomputed at construction), and the lever terms sin(beta1 + pi/2 - psi1),
sin(chi - beta2) with beta = atan2(...) reduce to ratios of linear forms over the spring lengths.
Per (point, design) element only products, sums and two square roots remain; the work arrays are
laid out (points, designs), with the population on the contiguous axis.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from balancing_ros.models.base import (
    BalancingModel,
    Evaluation,
    ModelInputError,
    check_parameters,
    parameters_as_dict,
)
from balancing_ros.models.spec import ModelSpec, Setting, Values

#: (d [m], m7 [kg]) of the paper's three cases. The text of section 3 prints d = 0.122236 for
#: case 3 once and 0.12236 in section 4; 0.12236 is used (issue 3).
CASES: dict[int, tuple[float, float]] = {
    1: (0.2225, 97.43),
    2: (0.0, 97.43),
    3: (0.12236, 87.43),
}

VARIABLE_NAMES: tuple[str, ...] = (
    "k1", "l01", "lx1", "ly1", "phi10", "k2", "l02", "lx2", "ly2", "phi20", "e1", "e2",
)  # fmt: skip
UNITS: tuple[str, ...] = ("N/m", "m", "m", "m", "rad", "N/m", "m", "m", "m", "rad", "m", "m")

#: Table 1 search intervals.
LOWER_BOUNDS = np.array(
    [0.0, 0.15, -0.08, 0.035, -0.3491, 0.0, 0.1, -0.04, 0.024, 2.7925, 0.075, 0.075]
)
UPPER_BOUNDS = np.array(
    [4.0e6, 0.4, 0.08, 0.234, 0.3491, 6.0e5, 0.45, 0.04, 0.18, 3.4906, 0.125, 0.125]
)
LOWER_BOUNDS.flags.writeable = False
UPPER_BOUNDS.flags.writeable = False

CONSTRAINT_SETS = ("none", "deflection")

#: Work-array size (elements of one (points, designs) block) per chunk of the population.
_CHUNK_ELEMENTS = 32768

#: Geometry identities under which the printed statics (6)-(7) are exact (b = l6: the belt
#: parallelogram; l8 = l5 - a: the parallelogram ACBD). Tolerance in metres.
_GEOMETRY_TOL = 1e-9


@dataclass(frozen=True)
class APR20Params:
    """Fixed parameters of the APR 20 model, SI units; defaults are the paper's (section 3).

    ``d`` and ``m7`` default to None, meaning "take them from the case" (see ``CASES``); set them
    to describe another payload. The workspace rectangle of point C is part of the parameters.
    The printed statics assume the parallelogram geometry b = l6 and l8 = l5 - a (true of the
    paper's values); other values are rejected. a and l6 may differ (the kinematics are general).
    The paper's l7 = 1.098 m enters no equation and is not a parameter.
    """

    m5: float = 57.0
    m6: float = 1.0
    m7: float | None = None
    m8: float = 5.16
    a: float = 0.18
    b: float = 0.18
    c: float = 0.458
    d: float | None = None
    p: float = 0.5
    q: float = 0.105
    l5: float = 1.098
    l6: float = 0.18
    l8: float = 0.918
    g: float = 9.81
    tm1: float = 0.15
    tm2: float = 0.1
    x_min: float = 0.115
    x_max: float = 0.295
    y_min: float = -0.025
    y_max: float = 0.155

    def __post_init__(self) -> None:
        check_parameters(
            self,
            optional=("d", "m7"),
            non_negative=("m5", "m6", "m7", "m8", "g"),
            positive=("a", "b", "l5", "l6", "l8", "tm1", "tm2"),
        )
        if not (self.x_min < self.x_max and self.y_min < self.y_max):
            raise ModelInputError(
                "APR20Params workspace must have x_min < x_max and y_min < y_max, got "
                f"x in [{self.x_min}, {self.x_max}], y in [{self.y_min}, {self.y_max}]"
            )
        if abs(self.b - self.l6) > _GEOMETRY_TOL:
            raise ModelInputError(
                f"APR20Params: the statics (6)-(7) hold only for b = l6, got b={self.b}, "
                f"l6={self.l6}"
            )
        if abs(self.l5 - self.a - self.l8) > _GEOMETRY_TOL:
            raise ModelInputError(
                f"APR20Params: the statics (6)-(7) hold only for l8 = l5 - a, got l5={self.l5}, "
                f"a={self.a}, l8={self.l8}"
            )

    @classmethod
    def for_case(cls, case: int, **overrides: float) -> APR20Params:
        """The paper's parameters for case 1, 2 or 3 (d and m7 set), with optional overrides."""
        d, m7 = CASES[_check_case(case)]
        return cls(**{"d": d, "m7": m7, **overrides})


def _check_case(case: object) -> int:
    if isinstance(case, bool) or not isinstance(case, int | np.integer) or int(case) not in CASES:
        raise ModelInputError(f"APR 20 case must be 1, 2 or 3, got {case!r}")
    return int(case)


def resolve_params(params: APR20Params | None = None, case: int = 1) -> APR20Params:
    """Parameters with d and m7 filled in from ``case`` where ``params`` leaves them None."""
    case = _check_case(case)
    if params is None:
        params = APR20Params()
    elif not isinstance(params, APR20Params):
        raise ModelInputError(f"params must be an APR20Params, got {type(params).__name__}")
    d, m7 = CASES[case]
    return dataclasses.replace(
        params,
        d=d if params.d is None else params.d,
        m7=m7 if params.m7 is None else params.m7,
    )


# --------------------------------------------------------------------------- kinematics


def workspace_points(grid: int | None = None, params: APR20Params | None = None) -> np.ndarray:
    """Points C of the workspace rectangle, shape (p, 2) of (x, y) in m.

    grid None: the 4 corners (the paper's); grid n >= 2: an n x n grid, end points included.
    The 4 corners come in the same order as ``grid=2``: (x_min, y_min), (x_max, y_min),
    (x_min, y_max), (x_max, y_max); a grid runs over x fastest.
    """
    if params is None:
        params = APR20Params()
    n = 2 if grid is None else grid
    if isinstance(n, bool) or not isinstance(n, int | np.integer):
        raise ModelInputError(f"grid must be None or an integer >= 2, got {grid!r}")
    if n < 2:
        raise ModelInputError(f"grid must be >= 2 (an n x n grid over the workspace), got {n}")
    xs = np.linspace(params.x_min, params.x_max, int(n))
    ys = np.linspace(params.y_min, params.y_max, int(n))
    gx, gy = np.meshgrid(xs, ys)
    return np.column_stack((gx.ravel(), gy.ravel()))


def _as_points(points: object) -> np.ndarray:
    try:
        array = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ModelInputError(f"points must be numeric: {exc}") from None
    if array.ndim == 1 and array.size == 2:
        array = array.reshape(1, 2)
    if array.ndim != 2 or array.shape[1] != 2 or array.shape[0] == 0:
        raise ModelInputError(f"points must have shape (p, 2) of (x, y), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ModelInputError("points must be finite")
    return array


def point_to_angles(
    points: object, params: APR20Params | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles (phi1, phi2), each shape (p,), of points C, shape (p, 2).

    Eqs. (8)-(9) generalised to a != l6: phi2 is the elbow angle, 0 < phi2 < pi, from
    |C|^2 = a^2 + l6^2 - 2 a l6 cos phi2, and phi1 = pi - atan2(y, x)
    - atan2(l6 sin phi2, a - l6 cos phi2). For a = l6 this is exactly the paper's
    phi2 = 2 asin(r / 2a), phi1 = pi/2 + phi2/2 - asin(y / r) (atan2 instead of asin keeps it
    right for x < 0 too). Raises ModelInputError for a point outside the open reach annulus
    |a - l6| < r < a + l6 (at its edges sin phi2 = 0 and the statics are singular).
    """
    if params is None:
        params = APR20Params()
    pts = _as_points(points)
    x, y = pts[:, 0], pts[:, 1]
    r = np.hypot(x, y)
    a, l6 = params.a, params.l6
    inner, outer = abs(a - l6), a + l6
    bad = ~((r > inner) & (r < outer))
    if np.any(bad):
        i = int(np.argmax(bad))
        raise ModelInputError(
            f"point C = ({x[i]}, {y[i]}) m is outside the arm's reach: need "
            f"{inner} < |C| < {outer} m, got |C| = {r[i]}"
        )
    # half-angle form, accurate over the whole reach (no acos/asin near +-1)
    phi2 = 2.0 * np.arctan2(np.sqrt((r - inner) * (r + inner)), np.sqrt((outer - r) * (outer + r)))
    phi1 = np.pi - np.arctan2(y, x) - np.arctan2(l6 * np.sin(phi2), a - l6 * np.cos(phi2))
    return phi1, phi2


def angles_to_point(phi1: object, phi2: object, params: APR20Params | None = None) -> np.ndarray:
    """Point C of joint angles: C = a(-cos phi1, sin phi1) + l6(cos psi, sin psi), psi = phi2-phi1.

    Broadcasts phi1 against phi2; returns shape (..., 2). Complex input is allowed (the tests
    differentiate it by complex step).
    """
    if params is None:
        params = APR20Params()
    phi1 = np.asarray(phi1)
    phi2 = np.asarray(phi2)
    psi = phi2 - phi1
    x = -params.a * np.cos(phi1) + params.l6 * np.cos(psi)
    y = params.a * np.sin(phi1) + params.l6 * np.sin(psi)
    return np.stack(np.broadcast_arrays(x, y), axis=-1)


# --------------------------------------------------------------------------- statics


def _as_designs(designs: object) -> np.ndarray:
    try:
        array = np.asarray(designs, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ModelInputError(f"designs must be numeric: {exc}") from None
    if array.ndim == 1 and array.size == len(VARIABLE_NAMES):
        array = array.reshape(1, -1)
    if array.ndim != 2 or array.shape[1] != len(VARIABLE_NAMES) or array.shape[0] == 0:
        raise ModelInputError(
            f"designs must have shape (n, {len(VARIABLE_NAMES)}), got {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        raise ModelInputError("designs must be finite")
    return array


def _gravity_coefficients(P: APR20Params) -> tuple[float, float, float, float]:
    """K5, K7, H of the force equations and G8 (N)."""
    assert P.m7 is not None and P.d is not None  # resolved from the case
    G5, G6, G7, G8 = (m * P.g for m in (P.m5, P.m6, P.m7, P.m8))
    K5 = G5 * P.p / P.a + G6 + P.l5 * G7 / P.a + P.l5 * G8 * P.c / (P.a * P.l8)
    K7 = G6 * P.q / P.l6 + G7 * P.d / P.b
    H = G8 * P.c / P.l8
    return K5, K7, H, G8


class _PointTerms:
    """Point-only quantities of the force equations, each a column of shape (p, 1).

    The core works in a (points, designs) layout: the inner, contiguous axis is the population,
    which keeps numpy's broadcasting loops long (a (n, 4) layout is 3-4x slower).
    """

    def __init__(self, points: object, params: APR20Params) -> None:
        phi1, phi2 = point_to_angles(points, params)
        self.phi1 = phi1
        self.phi2 = phi2
        cf1, sf1, sf2 = np.cos(phi1), np.sin(phi1), np.sin(phi2)
        cv, sv = np.cos(phi1 - phi2), np.sin(phi1 - phi2)
        K5, K7, H, G8 = _gravity_coefficients(params)
        a, b = params.a, params.b

        def col(v: np.ndarray) -> np.ndarray:
            return np.ascontiguousarray(v, dtype=np.float64).reshape(-1, 1)

        self.cf1, self.sf1, self.cv, self.sv = col(cf1), col(sf1), col(cv), col(sv)
        # F = A + c5 M5P + c7 M7P, componentwise
        self.ax = col(cf1 * cv * (K5 - K7 - H) / sf2)
        self.ay = col((cf1 * sv * (H - K5) + sf1 * cv * K7) / sf2 + G8)
        self.cx5 = col(cv / (a * sf2))
        self.cx7 = col(cf1 / (b * sf2))
        self.cy5 = col(-sv / (a * sf2))
        self.cy7 = col(-sf1 / (b * sf2))
        self.n_points = int(phi1.size)


def _core_t(
    XT: np.ndarray, T: _PointTerms, P: APR20Params
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Fx, Fy, delta1, delta2, each (p, n), for validated designs given transposed, XT (12, n)."""
    k1, l01, lx1, ly1, phi10, k2, l02, lx2, ly2, phi20, e1, e2 = XT
    cf1, sf1, cv, sv = T.cf1, T.sf1, T.cv, T.sv

    # spring 1 (link 5): psi1 = phi1 + phi10
    c10, s10 = np.cos(phi10), np.sin(phi10)
    e1c, e1s = e1 * c10, e1 * s10
    b1 = cf1 * e1c  # b1 = e1 cos psi1 - lx1
    b1 -= sf1 * e1s
    b1 -= lx1
    b2 = sf1 * e1c  # b2 = -e1 sin psi1 + ly1
    b2 += cf1 * e1s
    np.subtract(ly1, b2, out=b2)
    L1 = b1 * b1
    L1 += b2 * b2
    np.sqrt(L1, out=L1)
    delta1 = L1 + (l01 - (np.sqrt(lx1 * lx1 + ly1 * ly1) + P.tm1))
    # sin(beta1 + pi/2 - psi1) = (ly1 cos psi1 - lx1 sin psi1) / L1, beta1 = atan2(b1, b2)
    lever1 = cf1 * (ly1 * c10 - lx1 * s10)
    lever1 -= sf1 * (ly1 * s10 + lx1 * c10)
    if L1.min() == 0.0:  # collapsed spring: atan2(0, 0) = 0 as in the printed formula
        cos_psi1 = np.broadcast_to(cf1 * c10 - sf1 * s10, L1.shape)
        lever1 = np.where(L1 == 0.0, cos_psi1, lever1 / np.where(L1 == 0.0, 1.0, L1))
    else:
        lever1 /= L1
    lever1 *= delta1
    lever1 *= -k1 * e1
    M5P = lever1

    # spring 2 (link 7): chi = 3 pi/2 - phi20 - (phi1 - phi2)
    c20, s20 = np.cos(phi20), np.sin(phi20)
    e2c, e2s = e2 * c20, e2 * s20
    a1 = cv * e2s  # a1 = e2 cos chi + ly2
    a1 += sv * e2c
    np.subtract(ly2, a1, out=a1)
    a2 = cv * e2c  # a2 = e2 sin chi + lx2
    a2 -= sv * e2s
    np.subtract(lx2, a2, out=a2)
    L2 = a1 * a1
    L2 += a2 * a2
    np.sqrt(L2, out=L2)
    e2ly2 = e2 + ly2
    delta2 = L2 + (l02 - (np.sqrt(e2ly2 * e2ly2 + lx2 * lx2) + P.tm2))
    # sin(chi - beta2) = (ly2 sin chi - lx2 cos chi) / L2, beta2 = atan2(a2, a1)
    lever2 = cv * (lx2 * s20 - ly2 * c20)
    lever2 += sv * (ly2 * s20 + lx2 * c20)
    if L2.min() == 0.0:
        sin_chi = np.broadcast_to(sv * s20 - cv * c20, L2.shape)
        lever2 = np.where(L2 == 0.0, sin_chi, lever2 / np.where(L2 == 0.0, 1.0, L2))
    else:
        lever2 /= L2
    lever2 *= delta2
    lever2 *= k2 * e2
    M7P = lever2

    Fx = T.cx5 * M5P
    Fx += T.ax
    Fx += T.cx7 * M7P
    Fy = T.cy5 * M5P
    Fy += T.ay
    Fy += T.cy7 * M7P
    return Fx, Fy, delta1, delta2


def _transposed(X: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(X.T)


def forces(
    designs: object, points: object, params: APR20Params | None = None, case: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Forces on C and spring deflections at each point.

    designs (n, 12), points (p, 2) in m. Returns (F, deflections), each (n, p, 2):
    F[..., 0] = Fx, F[..., 1] = Fy in N; deflections[..., i] = delta_{i+1} in m.
    d and m7 come from ``case`` unless ``params`` sets them.
    """
    P = resolve_params(params, case)
    Fx, Fy, d1, d2 = _core_t(_transposed(_as_designs(designs)), _PointTerms(points, P), P)
    return np.stack((Fx.T, Fy.T), axis=-1), np.stack((d1.T, d2.T), axis=-1)


def average_force(
    designs: object, points: object, params: APR20Params | None = None, case: int = 1
) -> np.ndarray:
    """fav (eq. 5): the mean over the points of |F|, shape (n,) in N."""
    P = resolve_params(params, case)
    Fx, Fy, _, _ = _core_t(_transposed(_as_designs(designs)), _PointTerms(points, P), P)
    return _mean_norm(Fx, Fy)


def _mean_norm(Fx: np.ndarray, Fy: np.ndarray) -> np.ndarray:
    """Mean over the points (axis 0) of sqrt(Fx^2 + Fy^2); overwrites Fx."""
    Fx *= Fx
    Fx += Fy * Fy
    np.sqrt(Fx, out=Fx)
    return Fx.sum(axis=0) * (1.0 / Fx.shape[0])


def potential_energy(
    designs: object,
    phi1: object,
    phi2: object,
    params: APR20Params | None = None,
    case: int = 1,
) -> np.ndarray:
    """Total potential energy V of the mechanism (J), shape (n, p).

    V = (G5 p + G6 a + G7 l5 + G8 (a + c)) sin phi1 + (G6 q + G7 d + G8 l6) sin psi
        + k1 delta1^2 / 2 + k2 delta2^2 / 2,  psi = phi2 - phi1,
    with delta1, delta2 written literally from eqs. (16)-(17), (20)-(21), (23)-(24) as corrected
    (not from the simplified forms used in ``forces``). phi1, phi2: (p,) arrays, real or complex
    (complex-step differentiation).
    """
    P = resolve_params(params, case)
    X = _as_designs(designs)
    k1, l01, lx1, ly1, phi10, k2, l02, lx2, ly2, phi20, e1, e2 = (
        X[:, i : i + 1] for i in range(12)
    )
    f1 = np.atleast_1d(np.asarray(phi1)).reshape(1, -1)
    f2 = np.atleast_1d(np.asarray(phi2)).reshape(1, -1)
    psi1 = f1 + phi10
    b1 = e1 * np.cos(psi1) - lx1
    b2 = -e1 * np.sin(psi1) + ly1
    delta1 = l01 - (np.sqrt(lx1**2 + ly1**2) + P.tm1 - np.sqrt(b1 * b1 + b2 * b2))
    chi = 1.5 * np.pi - phi20 - f1 + f2
    a1 = e2 * np.cos(chi) + ly2
    a2 = e2 * np.sin(chi) + lx2
    delta2 = l02 - (np.sqrt((e2 + ly2) ** 2 + lx2**2) + P.tm2 - np.sqrt(a1 * a1 + a2 * a2))
    assert P.m7 is not None and P.d is not None  # resolved from the case
    G5, G6, G7, G8 = (m * P.g for m in (P.m5, P.m6, P.m7, P.m8))
    gravity = (G5 * P.p + G6 * P.a + G7 * P.l5 + G8 * (P.a + P.c)) * np.sin(f1) + (
        G6 * P.q + G7 * P.d + G8 * P.l6
    ) * np.sin(f2 - f1)
    return gravity + 0.5 * k1 * delta1**2 + 0.5 * k2 * delta2**2


def zero_free_length_design(
    case: int = 1,
    params: APR20Params | None = None,
    rho1: float = 0.16,
    e1: float = 0.125,
    ly2: float = 0.024,
    e2: float = 0.075,
) -> np.ndarray:
    """A design that balances the mechanism exactly (F = 0 at every point of the reach).

    Both springs act as zero-free-length springs (delta_i equals the spring length: l0i = liT)
    with their fixed pivots on the lines that make the spring energies linear in sin phi1 and
    sin psi: lx1 = 0, phi10 = 0, ly1 = rho1; lx2 = 0, phi20 = pi. Then
    k1 e1 rho1 = G5 p + G6 a + G7 l5 + G8 (a + c) and k2 e2 ly2 = G6 q + G7 d + G8 l6 cancel the
    gravity terms of V, so V is constant and F = J^-T grad V = 0. The defaults are inside the
    Table 1 bounds and keep 0 <= delta_i <= tm_i over the paper's workspace.
    """
    P = resolve_params(params, case)
    assert P.m7 is not None and P.d is not None  # resolved from the case
    G5, G6, G7, G8 = (m * P.g for m in (P.m5, P.m6, P.m7, P.m8))
    A1 = G5 * P.p + G6 * P.a + G7 * P.l5 + G8 * (P.a + P.c)
    A2 = G6 * P.q + G7 * P.d + G8 * P.l6
    k1 = A1 / (e1 * rho1)
    k2 = A2 / (e2 * ly2)
    l01 = rho1 + P.tm1
    l02 = (e2 + ly2) + P.tm2
    return np.array([k1, l01, 0.0, rho1, 0.0, k2, l02, 0.0, ly2, np.pi, e1, e2])


# --------------------------------------------------------------------------- published data

#: The designs of Tables 3-5 of the first seed as printed, with their printed fav (N).
#: (case, method, design in VARIABLE_NAMES order, printed fav)
PUBLISHED_DESIGNS: tuple[tuple[int, str, tuple[float, ...], float], ...] = (
    (1, "Segla", (64957.72, 0.3595802, -0.04250812, 0.2047589, 0.2047383, 23157.98, 0.299869,
                  -0.01765858, 0.08741526, 3.331267, 0.1, 0.1), 36.68841365),
    (1, "DE", (76215.15629, 0.292022486, 0.016286408, 0.14144445, -0.116328825, 19614.97714,
               0.332661699, 0.010128801, 0.115916625, 3.071067042, 0.124999991, 0.075000054),
     16.52231619),
    (1, "TLBO", (81834.37846, 0.317847382, 0.011389923, 0.015795403, -0.1848926, 18493.25784,
                 0.353795773, 0.009826437, 0.127464335, 3.015784678, 0.124999999, 0.075000001),
     16.36783591),
    (2, "Segla", (77470.14, 0.325919, 0.01328951, 0.17534, -0.07568362, 6885.527, 0.1778149,
                  0.001941306, 0.02669327, 3.143471, 0.1, 0.1), 35.56356433),
    (2, "DE", (74815.38456, 0.294678383, 0.000632288, 0.145051132, -0.006002453, 62203.58799,
               0.104730401, 0.022781915, 0.026304254, 3.460829819, 0.125, 0.075000025),
     16.48118857),
    (2, "TLBO", (73248.47826, 0.302748823, -0.000016753, 0.136895461, -0.003216754, 68709.53797,
                 0.100045744, 0.024994635, 0.026218378, 3.480167922, 0.124999998, 0.075),
     16.32845249),
    (3, "Segla", (60332.34, 0.3582281, 0.07142384, 0.1961656, -0.3489188, 9764.061, 0.331819,
                  0.004234375, 0.09313436, 3.061444, 0.1, 0.1), 42.40874757),
    (3, "DE", (71147.47273, 0.289520497, 0.015650483, 0.138887075, -0.113532087, 8548.302991,
               0.373253457, 0.022364905, 0.056932774, 2.792500368, 0.125, 0.125), 11.9821382),
    (3, "TLBO", (78753.28535, 0.283778434, 0.012679357, 0.115673479, -0.173911432, 8264.624757,
                 0.384256705, 0.030167546, 0.048356728, 2.717442461, 0.124999978, 0.124999997),
     11.61893467),
)  # fmt: skip


# --------------------------------------------------------------------------- model


class APR20Model(BalancingModel):
    """APR 20 spring balancing: minimise fav over the workspace (one objective).

    case: 1-3 (sets d, m7 unless ``params`` does); grid: None for the paper's 4 corners, n >= 2
    for an n x n grid; constraints: "deflection" (default) adds sum over points of the
    violations of 0 <= delta_i <= tm_i (m) to the Table 1 bounds violation, "none" reports the
    bounds violation only. loads: (Fx, Fy) in N at every point, shape (n, n_points, 2).
    """

    name = "apr20"
    variable_names = VARIABLE_NAMES
    units = UNITS
    objective_names = ("fav",)
    objective_units = ("N",)
    objectives_nonnegative = True  # fav is a mean of force magnitudes
    load_names = ("Fx", "Fy")
    lower_bounds = LOWER_BOUNDS
    upper_bounds = UPPER_BOUNDS

    def __init__(
        self,
        case: int = 1,
        grid: int | None = None,
        constraints: str = "deflection",
        params: APR20Params | None = None,
    ) -> None:
        self.case = _check_case(case)
        if constraints not in CONSTRAINT_SETS:
            raise ModelInputError(
                f"unknown constraint set {constraints!r}; known: {', '.join(CONSTRAINT_SETS)}"
            )
        self.constraints = constraints
        self.params = resolve_params(params, self.case)
        self.grid = grid
        self.points = workspace_points(grid, self.params)
        self.points.flags.writeable = False
        self._terms = _PointTerms(self.points, self.params)
        self.phi1 = self._terms.phi1
        self.phi2 = self._terms.phi2
        self._lower_t = np.asarray(self.lower_bounds, dtype=np.float64).reshape(-1, 1)
        self._upper_t = np.asarray(self.upper_bounds, dtype=np.float64).reshape(-1, 1)

    @property
    def n_points(self) -> int:
        return self._terms.n_points

    def fixed_parameters(self) -> dict[str, float]:
        return parameters_as_dict(self.params)

    def fingerprint(self) -> dict[str, Any]:
        """Case, grid, constraint set and every fixed parameter (the case's d and m7 filled in)."""
        return {
            "case": self.case,
            "grid": self.grid,
            "constraints": self.constraints,
            "fixed_parameters": parameters_as_dict(self.params),
        }

    def forces(self, designs: object) -> tuple[np.ndarray, np.ndarray]:
        """(F, deflections), each (n, n_points, 2), for this model's points and parameters."""
        Fx, Fy, d1, d2 = _core_t(_transposed(self.validate(designs)), self._terms, self.params)
        return np.stack((Fx.T, Fy.T), axis=-1), np.stack((d1.T, d2.T), axis=-1)

    def deflection_violation(self, deflections: np.ndarray) -> np.ndarray:
        """Sum over points and springs of the distance of delta_i outside [0, tm_i], (n,), m.

        deflections: (n, n_points, 2) as returned by ``forces``.
        """
        d = np.asarray(deflections, dtype=np.float64)
        return _deflection_violation_t(d[..., 0].T, d[..., 1].T, self.params)

    def _evaluate(self, designs: np.ndarray, return_loads: bool) -> Evaluation:
        n = designs.shape[0]
        XT = _transposed(designs)
        # the same as self.bounds_violation(designs), computed in the faster transposed layout
        violations = _bounds_violation_t(XT, self._lower_t, self._upper_t)
        fav = np.empty(n)
        loads = np.empty((n, self.n_points, 2)) if return_loads else None
        # chunks of designs keep the (points, chunk) work arrays in cache on fine grids
        step = max(1, _CHUNK_ELEMENTS // self.n_points)
        for start in range(0, n, step):
            part = slice(start, min(n, start + step))
            Fx, Fy, d1, d2 = _core_t(XT[:, part], self._terms, self.params)
            if loads is not None:
                loads[part, :, 0] = Fx.T
                loads[part, :, 1] = Fy.T
            fav[part] = _mean_norm(Fx, Fy)
            if self.constraints == "deflection":
                violations[part] += _deflection_violation_t(d1, d2, self.params)
        return Evaluation(objectives=fav[:, None], violations=violations, loads=loads)


def _deflection_violation_t(d1: np.ndarray, d2: np.ndarray, P: APR20Params) -> np.ndarray:
    """Sum over points (axis 0) of the distances of delta_i, (p, n), outside [0, tm_i]."""
    total = np.zeros(d1.shape[1])
    for delta, tm in ((d1, P.tm1), (d2, P.tm2)):
        # max(-delta, 0) + max(delta - tm, 0) = max(|delta - tm/2| - tm/2, 0)
        v = np.abs(delta - 0.5 * tm)
        v -= 0.5 * tm
        np.maximum(v, 0.0, out=v)
        total += v.sum(axis=0)
    return total


def _bounds_violation_t(XT: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """BalancingModel.bounds_violation for transposed designs XT (n_variables, n)."""
    below = np.subtract(lower, XT)
    np.maximum(below, 0.0, out=below)
    above = np.subtract(XT, upper)
    np.maximum(above, 0.0, out=above)
    below += above
    return below.sum(axis=0)


def _build(case: int, values: Values) -> APR20Model:
    grid = values["grid"]
    if isinstance(grid, bool) or not isinstance(grid, int) or grid == 1 or grid < 0:
        raise ModelInputError(f"apr20.grid must be 0 (the 4 corners) or at least 2, got {grid!r}")
    return APR20Model(
        case=case,
        grid=grid or None,
        constraints=values["constraints"],
        params=SPEC.fixed_parameters(values),
    )


SPEC = ModelSpec(
    name="apr20",
    summary="APR 20 spring balancing (first seed): fav over the workspace, one objective",
    construct=APR20Model,
    build=_build,
    cases=tuple(CASES),
    settings=(
        Setting(
            "grid",
            "integer",
            0,
            "APR 20 workspace points: 0 for the paper's 4 corners, n >= 2 for an n x n grid",
            low=0,
            high=201,
        ),
        Setting(
            "constraints",
            "string",
            "deflection",
            "APR 20 constraint set: 'deflection' (spring deflection limits) or 'none'",
        ),
    ),
    params_type=APR20Params,
)
"""The registry's entry: settings ``apr20.grid``, ``apr20.constraints``, ``apr20.params.*``."""


__all__ = [
    "CASES",
    "CONSTRAINT_SETS",
    "LOWER_BOUNDS",
    "PUBLISHED_DESIGNS",
    "SPEC",
    "UNITS",
    "UPPER_BOUNDS",
    "VARIABLE_NAMES",
    "APR20Model",
    "APR20Params",
    "angles_to_point",
    "average_force",
    "forces",
    "point_to_angles",
    "potential_energy",
    "resolve_params",
    "workspace_points",
    "zero_free_length_design",
]
