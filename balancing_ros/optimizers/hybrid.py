"""The project's hybrid method: a TLBO global phase, then local polishes of its best designs.

1. Global phase: TLBO as published (``tlbo.run``) on ``global_fraction`` of the budget B, i.e.
   floor((global_fraction B - n) / 2n) generations of a class of n learners; at least the first
   class is evaluated. ``global_fraction="auto"`` (default): 0 with least-squares polishes (the
   class of n random designs is only the pool of starts: on the first seed's spring problem the
   first polish from its best design usually ends at fav < 1e-6 N, a TLBO phase of 0.3 B only
   delays it), 0.3 otherwise.
2. Polishes, one after the other, from the designs of TLBO's final class in Deb's order (a
   design closer than ``restart_distance`` in the unit cube to an earlier start or polish end
   is skipped), until the budget is used or the starts run out. Each polish works in the unit
   cube u = (x - lower) / (upper - lower) and lasts at most ``polish_iterations`` batches:

   - ``"least_squares"`` (default for a one-objective model with per-point loads):
     bounded trust-region least squares (``scipy.optimize.least_squares``, "trf") on the
     residuals r = (loads.ravel() / sqrt(p), penalty * violation): the model's load components
     at its p points (e.g. forces in N) and the total constraint violation weighted by
     ``penalty`` (N per unit of violation, default 1e4: 1e3 let the polishes settle on
     infeasible compromises), so ||r||^2 = mean |F|^2 + (penalty v)^2 >= fav^2; fav = 0 with
     v = 0 is attainable. ``x_scale="jac"`` (default) scales the variables by the Jacobian's
     column norms (scipy's option of that name; "none": unscaled). The Jacobian is a forward
     difference of step ``fd_step`` in u (backward at the upper bound): every residual
     request evaluates the design and its m shifted copies as one batch of m + 1 designs,
     which serves the Jacobian when the step is accepted. If the end point is infeasible, one
     restoring batch evaluates the segment from the polish's best feasible point (else its
     start) to the end at t = 1 - 2^-k, k = 1..m + 1, so that a feasible design close to the
     end is found (Deb's rules keep it).
   - ``"nelder_mead"`` (default otherwise, e.g. for max-type, nonsmooth objectives and min-max
     criteria): Nelder-Mead (coefficients 1, 2, 1/2, 1/2) on the fitness with vertices clipped
     to the cube and ordered by Deb's rules. Each iteration evaluates the reflection,
     expansion and both contractions as one batch of 4, a shrink the m moved vertices as one
     batch. A simplex ends when its vertices lie within ``tol`` of the best (in u) and its
     values within ``tol`` (relative); the polish then restarts at the best vertex with a
     simplex 10 times smaller (edge 0.1 at first) as long as that improves.

Both phases evaluate through the same ``Problem`` (every design counted once, the best kept
under Deb's rules) and the budget is never exceeded: a batch the budget cannot cover is cut to
what is left and the run ends. The result is the best design evaluated. One generation of the
callback is one TLBO generation, then one polish batch (numbering continues after TLBO's).

Budget B: ``max_evaluations``; without it the evaluations TLBO would use in ``generations``,
(2 generations + 1) n (with both, the smaller). The seed drives TLBO; the polishes are
deterministic. Extra result fields: global_nfev (evaluations of the global phase),
polish_starts (polishes run).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from balancing_ros.models.base import BalancingModel
from balancing_ros.optimizers import marquardt, tlbo
from balancing_ros.optimizers.feasibility import deb_best, deb_better, deb_order
from balancing_ros.optimizers.problem import Batch, Problem
from balancing_ros.optimizers.progress import Progress
from balancing_ros.optimizers.result import OptimizeResult, Status
from balancing_ros.optimizers.settings import (
    MethodSpec,
    RunSettings,
    RunShape,
    as_choice,
    as_float,
    as_int,
)

POLISHES = ("auto", "levenberg_marquardt", "least_squares", "nelder_mead")
LOAD_POLISHES = ("levenberg_marquardt", "least_squares")
X_SCALES = ("jac", "none")
_HUGE = 1e150


class _Stop(Exception):
    """The budget is used up or the callback asked to stop."""


class _PolishDone(Exception):
    """A Nelder-Mead polish has used its ``polish_iterations`` batches."""


class _Evaluator:
    """Evaluates unit-cube designs through the problem within budget B, one report per batch."""

    def __init__(self, problem: Problem, progress: Progress, budget: int, generation: int) -> None:
        self.problem = problem
        self.progress = progress
        self.budget = budget
        self.generation = generation
        self.span = problem.upper - problem.lower

    @property
    def remaining(self) -> int:
        return self.budget - self.problem.nfev

    def to_x(self, U: np.ndarray) -> np.ndarray:
        return self.problem.lower + np.clip(U, 0.0, 1.0) * self.span

    def evaluate(self, U: np.ndarray, return_loads: bool = False) -> Batch:
        """Evaluate U (k, m) as one batch; raise _Stop if not all of it fits or on a stop."""
        if self.remaining <= 0:
            raise _Stop
        batch = self.problem.evaluate(self.to_x(U[: self.remaining]), return_loads=return_loads)
        self.generation += 1
        if self.progress.report(self.generation, batch.fitness) or len(batch) < len(U):
            raise _Stop
        return batch


class _LeastSquares:
    """Residuals and their batched forward-difference Jacobian for ``least_squares``.

    Remembers (fitness, violation) of every base point (``seen``) and the best base point under
    Deb's rules (``best_u``, its values ``best``).
    """

    def __init__(self, ev: _Evaluator, penalty: float, step: float, x_scale: str) -> None:
        self.ev = ev
        self.x_scale = x_scale
        self.penalty = penalty
        self.step = step
        self.scale = 1.0 / np.sqrt(max(1, ev.problem.model.n_points))
        self.seen: dict[bytes, tuple[float, float]] = {}
        self.best_u: np.ndarray | None = None
        self.best = (np.inf, np.inf)
        self._u: np.ndarray | None = None
        self._jac: np.ndarray | None = None

    def fun(self, u: np.ndarray) -> np.ndarray:
        """Residuals at u, (n_points * n_components + 1,); caches the Jacobian at u."""
        h = np.where(u + self.step <= 1.0, self.step, -self.step)
        batch = self.ev.evaluate(np.vstack([u, u + np.diag(h)]), return_loads=True)
        assert batch.loads is not None  # asked for
        loads = batch.loads.reshape(len(batch), -1)
        R = np.hstack([loads * self.scale, self.penalty * batch.violation[:, None]])
        R = np.where(np.isfinite(R), R, _HUGE)
        J = (R[1:] - R[0]).T / h
        self._u, self._jac = u.copy(), np.where(np.abs(J) < _HUGE, J, 0.0)
        f, v = float(batch.fitness[0]), float(batch.violation[0])
        self.seen[u.tobytes()] = (f, v)
        if self.best_u is None or deb_better(f, v, *self.best):
            self.best_u, self.best = u.copy(), (f, v)
        return R[0]

    def jac(self, u: np.ndarray, *_: Any) -> np.ndarray:
        if self._u is None or not np.array_equal(u, self._u):
            self.fun(u)
        assert self._jac is not None  # computed with the residuals at u
        return self._jac

    def polish(self, u0: np.ndarray, tol: float, iterations: int) -> np.ndarray:
        """Run least_squares from u0; return its end point."""
        from scipy.optimize import least_squares  # imported when used

        result = least_squares(
            self.fun,
            u0,
            jac=self.jac,
            bounds=(0.0, 1.0),
            method="trf",
            ftol=tol,
            xtol=tol,
            gtol=tol,
            max_nfev=iterations,
            x_scale="jac" if self.x_scale == "jac" else 1.0,
        )
        return result.x


class _Residuals:
    """Residuals (loads.ravel() / sqrt(p), penalty * violation) of unit-cube designs, batched;
    remembers (fitness, violation) of every design (``seen``) and the best one (``best_u``)."""

    def __init__(self, ev: _Evaluator, penalty: float) -> None:
        self.ev = ev
        self.penalty = penalty
        self.scale = 1.0 / np.sqrt(max(1, ev.problem.model.n_points))
        self.seen: dict[bytes, tuple[float, float]] = {}
        self.best_u: np.ndarray | None = None
        self.best = (np.inf, np.inf)

    def __call__(self, U: np.ndarray) -> np.ndarray:
        batch = self.ev.evaluate(U, return_loads=True)
        assert batch.loads is not None  # asked for
        loads = batch.loads.reshape(len(batch), -1)
        R = np.hstack([loads * self.scale, self.penalty * batch.violation[:, None]])
        for u, f, v in zip(U, batch.fitness.tolist(), batch.violation.tolist(), strict=True):
            self.seen[u.tobytes()] = (f, v)
        i = deb_best(batch.fitness, batch.violation) if len(batch) > 1 else 0
        f, v = float(batch.fitness[i]), float(batch.violation[i])
        if self.best_u is None or deb_better(f, v, *self.best):
            self.best_u, self.best = U[i].copy(), (f, v)
        return np.where(np.isfinite(R), R, _HUGE)


def _default_population(n_variables: int) -> int:
    """50 learners (the first seed's TLBO, 12 variables); 100 for problems of 4 variables or
    fewer, whose 50-learner global phase can collapse onto a face of the box and miss a narrow
    valley on some seeds (the second seed's counterweights: x4 = 0 and x2 = 0.2)."""
    return 100 if n_variables <= 4 else 50


def _key(fitness: np.ndarray, violation: np.ndarray) -> np.ndarray:
    """Deb's rules as one sortable number: fitness if feasible, else 1e200 (1 + violation)."""
    return np.where(violation > 0.0, 1e200 * (1.0 + violation), fitness)


class _NelderMead:
    """Batched Nelder-Mead in the unit cube, at most ``iterations`` batches in all."""

    def __init__(self, ev: _Evaluator, tol: float, iterations: int) -> None:
        self.ev = ev
        self.tol = tol
        self.left = iterations

    def _values(self, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.left <= 0:
            raise _PolishDone
        self.left -= 1
        U = np.clip(U, 0.0, 1.0)
        batch = self.ev.evaluate(U)
        return U, _key(batch.fitness, batch.violation)

    def simplex(self, u0: np.ndarray, size: float) -> tuple[np.ndarray, float]:
        """One simplex run from u0 with edge ``size``; return its best vertex and value."""
        step = np.where(u0 + size <= 1.0, size, -size)
        S, f = self._values(np.vstack([u0, u0 + np.diag(step)]))
        try:
            while True:
                order = np.argsort(f, kind="stable")
                S, f = S[order], f[order]
                flat = abs(f[-1] - f[0]) <= self.tol * max(1.0, abs(f[0]))
                if flat and np.abs(S[1:] - S[0]).max() <= self.tol:
                    break
                c = S[:-1].mean(axis=0)
                d = c - S[-1]
                C, fc = self._values(np.vstack([c + d, c + 2.0 * d, c + 0.5 * d, c - 0.5 * d]))
                fr, fe, foc, fic = fc
                new: int | None
                if fr < f[0]:
                    new = 1 if fe < fr else 0
                elif fr < f[-2]:
                    new = 0
                elif fr < f[-1]:
                    new = 2 if foc <= fr else None
                else:
                    new = 3 if fic < f[-1] else None
                if new is None:
                    S[1:], f[1:] = self._values(S[0] + 0.5 * (S[1:] - S[0]))
                else:
                    S[-1], f[-1] = C[new], fc[new]
        except _PolishDone:
            i = int(np.argmin(f))
            return S[i], float(f[i])
        return S[0], float(f[0])

    def polish(self, u0: np.ndarray) -> np.ndarray:
        """Simplex runs from u0, each 10 times smaller, while they improve; the end point."""
        u, value, size = np.clip(u0, 0.0, 1.0), np.inf, 0.1
        while self.left > 0:
            u_new, value_new = self.simplex(u, size)
            if value_new >= value:
                break
            u, value, size = u_new, value_new, size * 0.1
        return u


def _polish(ev: _Evaluator, method: str, u0: np.ndarray, o: Mapping[str, Any]) -> np.ndarray:
    """One polish from u0 (unit cube); return its end point."""
    if method == "nelder_mead":
        return _NelderMead(ev, o["tol"], o["polish_iterations"]).polish(u0)
    lsq: _Residuals | _LeastSquares
    if method == "levenberg_marquardt":
        lsq = _Residuals(ev, o["penalty"])
        end = marquardt.polish(lsq, u0, o["fd_step"], o["lm_steps"])
    else:
        squares = _LeastSquares(ev, o["penalty"], o["fd_step"], o["x_scale"])
        end = squares.polish(u0, o["tol"], o["polish_iterations"])
        lsq = squares
    _, violation = lsq.seen.get(end.tobytes(), lsq.best)
    if violation > 0.0:
        start = lsq.best_u if lsq.best[1] <= 0.0 else u0
        t = 1.0 - 0.5 ** np.arange(1, len(u0) + 2)
        ev.evaluate(start + t[:, None] * (end - start))
    return end


def _polish_method(problem: Problem, polish: str) -> str:
    if polish != "auto":
        return polish
    has_loads = problem.n_objectives == 1 and problem.model.n_points > 0
    return "levenberg_marquardt" if has_loads else "nelder_mead"


def _global_fraction(problem: Problem, o: Mapping[str, Any]) -> float:
    if o["global_fraction"] != "auto":
        return o["global_fraction"]
    return 0.0 if _polish_method(problem, o["polish"]) in LOAD_POLISHES else 0.3


def _budget(settings: RunSettings) -> int:
    """B: max_evaluations and/or the evaluations of TLBO's ``generations``, the smaller."""
    budgets = []
    if settings.max_evaluations is not None:
        budgets.append(settings.max_evaluations)
    if settings.generations is not None:
        budgets.append((2 * settings.generations + 1) * settings.population_size)
    return min(budgets)


def run(problem: Problem, settings: RunSettings, progress: Progress) -> OptimizeResult:
    """Run the hybrid method (see the module docstring)."""
    o = settings.options
    n = settings.population_size
    budget = _budget(settings)
    global_settings = RunSettings(
        method="tlbo",
        seed=settings.seed,
        generations=max(0, (int(_global_fraction(problem, o) * budget) - n) // (2 * n)),
        population_size=n,
        max_evaluations=None,
        options=tlbo.check_options(dict(tlbo.SPEC.options), problem.model, n),
    )
    found = tlbo.run(problem, global_settings, progress)
    global_nfev = problem.nfev
    ev = _Evaluator(problem, progress, budget, progress.nit)
    method = _polish_method(problem, o["polish"])
    f, v = found.population_fitness, found.population_violation
    U = np.clip((found.population - problem.lower) / ev.span, 0.0, 1.0)
    visited: list[np.ndarray] = []
    status = Status.BUDGET
    try:
        for i in deb_order(f, v):
            if progress.stopped or ev.remaining <= 0:
                break
            if any(np.linalg.norm(U[i] - w) < o["restart_distance"] for w in visited):
                continue
            visited.append(U[i])
            visited.append(_polish(ev, method, U[i], o))
        else:
            status = Status.CONVERGED
    except _Stop:
        pass
    starts = (len(visited) + 1) // 2
    return progress.result(status, global_nfev=global_nfev, polish_starts=starts)


def check_options(
    options: dict[str, Any], model: BalancingModel, population_size: int
) -> dict[str, Any]:
    """Normalise the hybrid method's options or raise ValueError."""
    out = dict(options)
    if out["global_fraction"] != "auto":
        out["global_fraction"] = as_float("global_fraction", out["global_fraction"], 0.0, 1.0)
    out["polish"] = as_choice("polish", out["polish"], POLISHES)
    if out["polish"] in LOAD_POLISHES and (model.n_objectives != 1 or model.n_points == 0):
        raise ValueError(
            f"polish={out['polish']!r} needs a one-objective model with per-point loads; "
            f"model {model.name!r} has {model.n_objectives} objective(s), "
            f"{model.n_points} point(s)"
        )
    out["penalty"] = as_float("penalty", out["penalty"], 0.0, np.inf)
    out["x_scale"] = as_choice("x_scale", out["x_scale"], X_SCALES)
    out["lm_steps"] = as_int("lm_steps", out["lm_steps"], 1)
    out["fd_step"] = as_float("fd_step", out["fd_step"], 0.0, 0.1, open_low=True)
    out["tol"] = as_float("tol", out["tol"], 0.0, 1.0, open_low=True)
    out["polish_iterations"] = as_int("polish_iterations", out["polish_iterations"], 1)
    out["restart_distance"] = as_float("restart_distance", out["restart_distance"], 0.0, 2.0)
    return out


def memory(shape: RunShape) -> dict[str, int]:
    """TLBO's, plus a polish: its batches of m + 1 designs with their loads, the residuals'
    Jacobian (points x load components + 1 residuals by m) with least squares' copies of it,
    and the designs a polish remembers."""
    m, o = shape.variables, shape.options
    residuals = shape.points * max(1, shape.loads) + 1
    steps = max(int(o.get("polish_iterations", 100)), int(o.get("lm_steps", 250)))
    return {
        **tlbo.memory(shape),
        "polish loads and Jacobian": (m + 4) * residuals * 8 * 10,
        "polish designs seen": steps * (m + 4) * (m * 8 + 256),
    }


SPEC = MethodSpec(
    run=run,
    options={
        "global_fraction": "auto",
        "polish": "auto",
        "penalty": 1e4,
        "fd_step": 1e-7,
        "tol": 1e-12,
        "polish_iterations": 100,
        "restart_distance": 1e-3,
        "x_scale": "jac",
        "lm_steps": 250,
    },
    min_population=2,
    default_population=_default_population,
    default_generations=100,
    check_options=check_options,
    memory=memory,
)
