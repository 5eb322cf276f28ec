"""The linear programme of static counterweight balancing, solved by cutting planes (HiGHS).

Variables y = (u_1..u_C, v_1..v_C, t_1..t_k, T): u = m and v = m s of each counterweight,
t_i >= max over the points of |load_i| (objective i's epigraph) and T the criterion. Every
constraint is linear: m_min <= u <= m_max, s_min u <= v <= s_max u, optionally sum u <= cap,
and +-(a_0 + a_u . u + a_v . v) <= t_i per point. The criterion (``Fitness``) is

- one objective i: minimise t_i;
- "minmax": minimise T with T >= w_i (t_i - f0_i) / f0_i and T >= 0;
- "weighted_sum": minimise sum_i w_i e_i / f0_i with e_i >= t_i - f0_i and e_i >= 0.

Both criteria take (f_i - f0_i)^+ for |f_i - f0_i|, so the optimum is a proven lower bound of
the run's fitness for any ideal f0, and its exact minimum when no design beats f0 (f0 at or
below each objective's own minimum, e.g. the exact ideal). Cutting planes: the LP is solved on
a subset of the points, the loads of its solution at every point (``loads @ z``) name the most
violated points, they join the subset, until no point exceeds its t_i by more than ``tol``
times the unbalanced loads' scale. The optimum of any subset is a lower bound of the whole
problem; the reported bound is HiGHS's dual objective of the last programme.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from balancing_ros.models.counterweight_basis import CounterweightBasis, strided

INITIAL_POINTS = 64
"""Points per objective in the first programme (spread over the grid)."""
ADDED_POINTS = 16
"""Most violated points added per objective and round."""
MAX_ROUNDS = 200
TOL = 1e-9


@dataclass(frozen=True)
class Fitness:
    """What is minimised: ``objective`` alone (an index), or ``criterion`` ("minmax" or
    "weighted_sum") of weights (k,) and ideal (k,)."""

    objective: int | None = None
    criterion: str = "minmax"
    weights: np.ndarray | None = None
    ideal: np.ndarray | None = None

    def active(self, k: int) -> list[int]:
        """The objectives the fitness depends on."""
        if self.objective is not None:
            return [self.objective]
        assert self.weights is not None
        return [i for i in range(k) if self.weights[i] > 0]

    def value(self, objectives: np.ndarray) -> float:
        """The relaxed fitness (f_i - f0_i)^+ of objective values (k,)."""
        f = np.asarray(objectives, dtype=np.float64)
        if self.objective is not None:
            return float(f[self.objective])
        assert self.weights is not None and self.ideal is not None
        terms = self.weights * np.maximum(f - self.ideal, 0.0) / self.ideal
        return float(terms.max() if self.criterion == "minmax" else terms.sum())


@dataclass(frozen=True)
class LpSolution:
    """design (2 C,): positions, then masses; value: the last programme's optimum (primal);
    dual_bound: its dual objective (a lower bound of the fitness over every design); status:
    HiGHS's message; optimal: solved to optimality with no point violated beyond tolerance;
    rounds: programmes solved; points: points in the last one; violation: the largest excess
    of a point's load over its t_i (N m); objectives: max |load| per objective of the design."""

    design: np.ndarray
    value: float
    dual_bound: float
    status: str
    optimal: bool
    rounds: int
    points: int
    violation: float
    objectives: np.ndarray


class Infeasible(ValueError):
    """The bounds and the mass cap leave no design."""


def solve(
    basis: CounterweightBasis,
    fitness: Fitness,
    max_added_mass: float | None = None,
    tol: float = TOL,
    max_rounds: int = MAX_ROUNDS,
) -> LpSolution:
    """Minimise ``fitness`` over the designs of a static torque-only basis (see module)."""
    from scipy.optimize import linprog  # imported when used (scipy.optimize is slow to import)

    if not basis.static or any(len(g) != 1 for g in basis.groups):
        raise ValueError("the linear programme needs static loads and torque objectives only")
    loads = basis.loads[:, [g[0] for g in basis.groups], :]  # (P, k, D)
    n_points, k, _ = loads.shape
    c = basis.n_counterweights
    active = fitness.active(k)
    u_cols, v_cols = 1 + 3 * np.arange(c), 2 + 3 * np.arange(c)
    a0, au, av = loads[:, :, 0], loads[:, :, u_cols], loads[:, :, v_cols]
    unbalanced = np.abs(a0[:, active]).max(axis=0)
    scale = max(float(unbalanced.max()), 1e-12)
    chosen = {i: set(strided(n_points, INITIAL_POINTS).tolist()) for i in active}
    for i in active:
        chosen[i].add(int(np.abs(a0[:, i]).argmax()))
    n = 2 * c + k + 1 + k  # u, v, t, T, e
    cost = np.zeros(n)
    t0, big_t, e0 = 2 * c, 2 * c + k, 2 * c + k + 1
    fixed_rows, fixed_b = _fixed_rows(basis, fitness, active, max_added_mass, n, t0, big_t, e0)
    if fitness.objective is not None:
        cost[t0 + fitness.objective] = 1.0
    elif fitness.criterion == "minmax":
        cost[big_t] = 1.0
    else:
        assert fitness.weights is not None and fitness.ideal is not None
        cost[e0 + np.arange(k)] = fitness.weights / fitness.ideal
    bounds: list[tuple[float | None, float | None]] = [
        (float(lo), float(hi)) for lo, hi in basis.mass_bounds
    ]
    bounds += [(None, None)] * c
    bounds += [(0.0, None)] * k + [(0.0, None)] + [(0.0, None)] * k
    for rounds in range(1, max_rounds + 1):
        rows, rhs = [fixed_rows], [fixed_b]
        for i in active:
            p = np.fromiter(sorted(chosen[i]), dtype=np.intp)
            block = np.zeros((len(p), n))
            block[:, :c], block[:, c : 2 * c], block[:, t0 + i] = au[p, i], av[p, i], -1.0
            rows += [block, -block]
            rows[-1][:, t0 + i] = -1.0
            rhs += [-a0[p, i], a0[p, i]]
        A, b = np.vstack(rows), np.concatenate(rhs)
        result = linprog(cost, A_ub=A, b_ub=b, bounds=bounds, method="highs")
        if result.status == 2:
            raise Infeasible(
                "no design satisfies the bounds and the mass cap: " + str(result.message)
            )
        if result.status != 0:
            raise RuntimeError(f"HiGHS did not solve the programme: {result.message}")
        y = result.x
        z = _quantities(y[:c], y[c : 2 * c])
        values = np.abs(loads @ z)  # (P, k)
        excess = values - y[t0 : t0 + k]
        worst = max(float(excess[:, i].max()) for i in active)
        done = worst <= tol * scale
        if not done:
            for i in active:
                over = np.flatnonzero(excess[:, i] > tol * scale)
                top = over[np.argsort(excess[over, i])[::-1][:ADDED_POINTS]]
                chosen[i].update(top.tolist())
        if done or rounds == max_rounds:
            break
    return LpSolution(
        design=_design(basis, y[:c], y[c : 2 * c]),
        value=float(result.fun),
        dual_bound=_dual_objective(result, b, bounds),
        status=str(result.message),
        optimal=bool(done),
        rounds=rounds,
        points=sum(len(v) for v in chosen.values()),
        violation=max(0.0, worst),
        objectives=values.max(axis=0),
    )


def _fixed_rows(
    basis: CounterweightBasis,
    fitness: Fitness,
    active: list[int],
    max_added_mass: float | None,
    n: int,
    t0: int,
    big_t: int,
    e0: int,
) -> tuple[np.ndarray, np.ndarray]:
    """The position bounds s_min u - v <= 0 <= s_max u - v, the mass cap and the criterion."""
    c = basis.n_counterweights
    rows, rhs = [], []
    for j, (low, high) in enumerate(basis.position_bounds):
        lower, upper = np.zeros(n), np.zeros(n)
        lower[j], lower[c + j] = low, -1.0
        upper[j], upper[c + j] = -high, 1.0
        rows += [lower, upper]
        rhs += [0.0, 0.0]
    if max_added_mass is not None:
        cap = np.zeros(n)
        cap[:c] = 1.0
        rows.append(cap)
        rhs.append(max_added_mass)
    if fitness.objective is None:
        assert fitness.weights is not None and fitness.ideal is not None
        for i in active:
            row = np.zeros(n)
            if fitness.criterion == "minmax":  # w_i t_i / f0_i - T <= w_i
                row[t0 + i], row[big_t] = fitness.weights[i] / fitness.ideal[i], -1.0
                rhs.append(float(fitness.weights[i]))
            else:  # t_i - e_i <= f0_i
                row[t0 + i], row[e0 + i] = 1.0, -1.0
                rhs.append(float(fitness.ideal[i]))
            rows.append(row)
    return np.array(rows), np.array(rhs)


def _quantities(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """z = (1, u_1, v_1, 0, ...) (statics: the m s^2 column carries no load)."""
    z = np.zeros(1 + 3 * len(u))
    z[0], z[1::3], z[2::3] = 1.0, u, v
    return z


def _design(basis: CounterweightBasis, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(positions, masses) of (u, v): s = v / u inside its bounds (s_min for no mass)."""
    low, high = basis.position_bounds[:, 0], basis.position_bounds[:, 1]
    m = np.clip(u, basis.mass_bounds[:, 0], basis.mass_bounds[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(m > 1e-12 * max(1.0, float(basis.mass_bounds.max())), v / m, low)
    return np.concatenate([np.clip(s, low, high), m])


def _dual_objective(
    result: Any, b_ub: np.ndarray, bounds: list[tuple[float | None, float | None]]
) -> float:
    """b_ub . y + lower . mu_l + upper . mu_u from HiGHS's marginals (finite bounds only)."""
    value = float(np.dot(b_ub, result.ineqlin.marginals))
    for j, (low, high) in enumerate(bounds):
        if low is not None:
            value += low * float(result.lower.marginals[j])
        if high is not None:
            value += high * float(result.upper.marginals[j])
    return value
