"""A proven lower bound of dynamic counterweight problems: a convex relaxation (clarabel).

With u = m, v = m s, w = m s^2 every load is linear in (u, v, w) (``CounterweightBasis``); the
designs are the points with w u = v^2. The relaxation keeps the convex hull of that set per
counterweight: m_min <= u <= m_max, s_min u <= v <= s_max u, v^2 <= u w (a rotated
second-order cone) and w <= (s_min + s_max) v - s_min s_max u (the chord of s^2). Torque
objectives are epigraphs of |load| (linear), force objectives of the Euclidean norm of the
force (second-order cones), and the criterion is ``counterweight_lp.Fitness``'s (with
(f_i - f0_i)^+ for |f_i - f0_i|). Its optimum is a lower bound of the run's fitness over every
design; on a static problem it is the exact minimum. Cutting planes over the grid points as in
``counterweight_lp``, at most ``max_rounds`` conic programmes: the bound of any subset of points
is valid, so a run that stops early still reports a proven (weaker) bound.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from balancing_ros.models.counterweight_basis import CounterweightBasis, strided
from balancing_ros.optimizers.counterweight_lp import (
    ADDED_POINTS,
    INITIAL_POINTS,
    Fitness,
)

MAX_ROUNDS = 40
TOL = 1e-6
MARGIN = 1e-6
LOAD_MARGIN = 1e-7
"""Safety margins taken off the solver's objective: MARGIN of it, and LOAD_MARGIN of the
unbalanced loads carried into the criterion (the solver's gap and feasibility tolerances are
1e-9); every fitness here is >= 0, so the bound is at least 0."""


@dataclass(frozen=True)
class Relaxation:
    """bound: a lower bound of the fitness (the smaller of clarabel's primal and dual
    objectives of the last programme, less the margins, at least 0); status: clarabel's;
    converged: no point of the basis violated beyond tolerance; rounds, points: programmes
    solved, points in the last one; z (1 + 3 C,): the relaxed design quantities."""

    bound: float
    status: str
    converged: bool
    rounds: int
    points: int
    z: np.ndarray


def solve(
    basis: CounterweightBasis,
    fitness: Fitness,
    max_added_mass: float | None = None,
    tol: float = TOL,
    max_rounds: int = MAX_ROUNDS,
) -> Relaxation:
    """Minimise the relaxed fitness over the relaxed designs (see the module)."""
    import clarabel  # imported when used, as scipy.sparse (slow to import)
    from scipy import sparse

    loads = basis.loads
    n_points, _, d = loads.shape
    k, c = len(basis.groups), basis.n_counterweights
    active = fitness.active(k)
    n = 3 * c + 2 * k + 1  # u, v, w, t, T, e
    t0, big_t, e0 = 3 * c, 3 * c + k, 3 * c + k + 1
    to_y = np.zeros((d, n))  # z = (1, u1, v1, w1, ...): column j of z is y's variable
    for j in range(c):
        to_y[1 + 3 * j, j], to_y[2 + 3 * j, c + j], to_y[3 + 3 * j, 2 * c + j] = 1, 1, 1
    linear_rows, linear_b = _linear_rows(basis, fitness, active, max_added_mass, n, t0, e0, big_t)
    cone_rows, cone_b, cones = _hull_cones(c, n)
    cost = np.zeros(n)
    if fitness.objective is not None:
        cost[t0 + fitness.objective] = 1.0
    elif fitness.criterion == "minmax":
        cost[big_t] = 1.0
    else:
        assert fitness.weights is not None and fitness.ideal is not None
        cost[e0 : e0 + k] = fitness.weights / fitness.ideal
    scale = max(float(max(basis.objectives(_at_rest(d))[:, i].max() for i in active)), 1e-12)
    chosen = {i: set(strided(n_points, INITIAL_POINTS).tolist()) for i in active}
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-9
    for rounds in range(1, max_rounds + 1):
        rows, rhs, point_cones = [], [], []
        point_rows, point_b = [], []
        for i in active:
            group = list(basis.groups[i])
            p = np.fromiter(sorted(chosen[i]), dtype=np.intp)
            g = loads[p][:, group, :]  # (q, len(group), d)
            if len(group) == 1:
                block = g[:, 0, :] @ to_y
                block[:, t0 + i] = -1.0
                rows += [block, -block]
                rows[-1][:, t0 + i] = -1.0
                rhs += [-g[:, 0, 0], g[:, 0, 0]]
            else:  # (t_i, F) in the second-order cone: s = b - A y
                for q_rows in g:
                    head = np.zeros((1, n))
                    head[0, t0 + i] = -1.0
                    point_rows += [head, -(q_rows @ to_y)]
                    point_b += [np.zeros(1), q_rows[:, 0]]
                    point_cones.append(clarabel.SecondOrderConeT(1 + len(group)))
        a_lin = np.vstack([linear_rows, *rows])
        b_lin = np.concatenate([linear_b, *rhs])
        A = sparse.csc_matrix(np.vstack([a_lin, cone_rows, *point_rows]))
        b = np.concatenate([b_lin, cone_b, *point_b])
        all_cones = [clarabel.NonnegativeConeT(len(b_lin)), *cones, *point_cones]
        solver = clarabel.DefaultSolver(sparse.csc_matrix((n, n)), cost, A, b, all_cones, settings)
        solution = solver.solve()
        status = str(solution.status)
        if "Solved" not in status:
            raise RuntimeError(f"clarabel did not solve the relaxation: {status}")
        y = np.asarray(solution.x)
        z = to_y @ y
        z[0] = 1.0
        excess = basis.objectives(z) - y[t0 : t0 + k]
        worst = max(float(excess[:, i].max()) for i in active)
        done = worst <= tol * scale
        if not done:
            for i in active:
                over = np.flatnonzero(excess[:, i] > tol * scale)
                chosen[i].update(over[np.argsort(excess[over, i])[::-1][:ADDED_POINTS]].tolist())
        if done or rounds == max_rounds:
            break
    value = min(float(solution.obj_val), float(solution.obj_val_dual))
    gain = 1.0  # fitness per unit of load
    if fitness.objective is None:
        assert fitness.weights is not None and fitness.ideal is not None
        gain = float(np.max(fitness.weights / fitness.ideal))
    return Relaxation(
        bound=max(0.0, value - MARGIN * abs(value) - LOAD_MARGIN * scale * gain),
        status=status,
        converged=bool(done),
        rounds=rounds,
        points=sum(len(v) for v in chosen.values()),
        z=z,
    )


def _at_rest(d: int) -> np.ndarray:
    z = np.zeros(d)
    z[0] = 1.0
    return z


def _linear_rows(
    basis: CounterweightBasis,
    fitness: Fitness,
    active: list[int],
    max_added_mass: float | None,
    n: int,
    t0: int,
    e0: int,
    big_t: int,
) -> tuple[np.ndarray, np.ndarray]:
    """A y <= b: mass bounds, s_min u <= v <= s_max u, the chord, signs, cap, criterion."""
    c, k = basis.n_counterweights, len(basis.groups)
    rows, rhs = [], []

    def row(entries: dict[int, float], bound: float) -> None:
        r = np.zeros(n)
        for j, value in entries.items():
            r[j] = value
        rows.append(r)
        rhs.append(bound)

    for j in range(c):
        u, v, w = j, c + j, 2 * c + j
        (m_lo, m_hi), (low, high) = basis.mass_bounds[j], basis.position_bounds[j]
        row({u: -1.0}, -m_lo)
        row({u: 1.0}, m_hi)
        row({u: low, v: -1.0}, 0.0)
        row({v: 1.0, u: -high}, 0.0)
        row({w: 1.0, v: -(low + high), u: low * high}, 0.0)
        row({w: -1.0}, 0.0)
    for j in [*range(t0, t0 + k), big_t, *range(e0, e0 + k)]:
        row({j: -1.0}, 0.0)
    if max_added_mass is not None:
        row(dict.fromkeys(range(c), 1.0), max_added_mass)
    if fitness.objective is None:
        assert fitness.weights is not None and fitness.ideal is not None
        for i in active:
            if fitness.criterion == "minmax":
                row(
                    {t0 + i: fitness.weights[i] / fitness.ideal[i], big_t: -1.0}, fitness.weights[i]
                )
            else:
                row({t0 + i: 1.0, e0 + i: -1.0}, float(fitness.ideal[i]))
    return np.array(rows), np.array(rhs)


def _hull_cones(c: int, n: int) -> tuple[np.ndarray, np.ndarray, list[object]]:
    """v^2 <= u w per counterweight: (u + w, 2 v, u - w) in the second-order cone."""
    import clarabel

    rows = []
    for j in range(c):
        u, v, w = j, c + j, 2 * c + j
        block = np.zeros((3, n))
        block[0, u], block[0, w] = -1.0, -1.0
        block[1, v] = -2.0
        block[2, u], block[2, w] = -1.0, 1.0
        rows.append(block)
    return np.vstack(rows), np.zeros(3 * c), [clarabel.SecondOrderConeT(3) for _ in range(c)]
