"""The project's hybrid method: a TLBO global phase, then local polishes of its best designs.

1. Global phase: TLBO as published (``tlbo.run``) for ``global_fraction`` of the budget, i.e.
   g = floor((global_fraction B - n) / 2n) generations of a class of n learners.
2. Polish, from the best distinct designs of TLBO's final class (Deb's order; a design closer
   than ``restart_distance`` in the unit cube to an earlier start or polish end is skipped), one
   after the other until the budget is used or the starts run out:

   - ``"least_squares"`` (default for one-objective models, i.e. APR 20): bounded trust-region
     least squares (``scipy.optimize.least_squares``, method "trf") in the unit cube
     u = (x - lower) / (upper - lower) on the residuals r = (loads.ravel() / sqrt(p),
     penalty * violation): the model's per-point load components (APR 20: Fx, Fy in N at the p
     points) and the total constraint violation weighted by ``penalty`` (N per unit of
     violation). ||r||^2 = mean |F|^2 + (penalty v)^2 >= fav^2, and fav = 0 with v = 0 is
     attainable. The Jacobian is a forward difference with step ``fd_step`` (backward at the
     upper bound): every residual request evaluates the design and its m shifted copies as one
     batch of m + 1 designs, which also serves the Jacobian when the step is accepted. When the
     end point is infeasible, a feasibility-restoring batch evaluates points on the segment from
     the polish's start (feasible, or the better end under Deb's rules) to its end,
     t = 1 - 2^-k, k = 1..m + 1.
   - ``"nelder_mead"`` (default for several objectives, i.e. PUMA-560 with its max-type,
     nonsmooth criteria): Nelder-Mead in the unit cube on the scalarised fitness with candidates
     clipped to the cube, ordered by Deb's rules. Each iteration evaluates the reflection,
     expansion and both contractions as one batch of 4; a shrink evaluates the m moved vertices
     as one batch. It ends when the simplex is smaller than ``tol`` (in u) and its values
     spread less than ``tol`` (relative); the same start is then polished once more from a
     fresh simplex (smaller by 10 each time) while that improves the best value.

Every evaluation of both phases goes through the same ``Problem`` (counted, best kept under
Deb's rules), and the budget is never exceeded: a batch the budget cannot cover is truncated to
what is left and the run ends. The result is the best design evaluated. One "generation" of the
callback is one TLBO generation, then one polish batch (numbering continues after TLBO's).

Budget B: ``max_evaluations``; without it, as many evaluations as TLBO would use over
``generations`` ((2 generations + 1) n). Deterministic: the seed drives TLBO only.
Extra result fields: global_nfev (evaluations of the global phase), polish_starts (number of
polishes run).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import least_squares

from balancing_ros.models.base import BalancingModel
from balancing_ros.optimizers import tlbo
from balancing_ros.optimizers.feasibility import deb_better, deb_order
from balancing_ros.optimizers.problem import Batch, Problem
from balancing_ros.optimizers.progress import Progress
from balancing_ros.optimizers.result import OptimizeResult, Status
from balancing_ros.optimizers.settings import (
    MethodSpec,
    RunSettings,
    as_choice,
    as_float,
)

POLISHES = ("auto", "least_squares", "nelder_mead")


class _Stop(Exception):
    """The budget is used up or the callback asked to stop."""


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

    def evaluate(self, U: np.ndarray, *, loads: bool = False) -> tuple[Batch, np.ndarray | None]:
        """Evaluate U (k, m) as one batch; raise _Stop if not all of it fits or on a stop.

        With ``loads`` also return the model's loads of the designs, (k, n_points * n_comp).
        """
        U = np.atleast_2d(U)
        if self.remaining <= 0:
            raise _Stop
        X = self.to_x(U[: self.remaining])
        batch = self.problem.evaluate(X)
        F = None
        if loads:
            # Problem.evaluate returns no loads: they are recomputed for the same designs,
            # which are counted once
            F = self.problem.model.evaluate(X, return_loads=True).loads.reshape(len(X), -1)
        self.generation += 1
        if self.progress.report(self.generation, batch.fitness) or len(batch) < len(U):
            raise _Stop
        return batch, F


_HUGE = 1e150


def _key(fitness: np.ndarray, violation: np.ndarray) -> np.ndarray:
    """Deb's rules as one sortable number: fitness if feasible, else 1e200 (1 + violation)."""
    return np.where(violation > 0.0, 1e200 * (1.0 + violation), fitness)


class _LeastSquares:
    """Residuals and their batched forward-difference Jacobian for ``least_squares``.

    Keeps the best base point it evaluated (Deb's rules): end_u, end_fitness, end_violation.
    """

    def __init__(self, ev: _Evaluator, penalty: float, step: float) -> None:
        self.ev = ev
        self.penalty = penalty
        self.step = step
        self.points = max(1, ev.problem.model.n_points)
        self._u: np.ndarray | None = None
        self._jac: np.ndarray | None = None
        self.end_u: np.ndarray | None = None
        self.end_fitness = np.inf
        self.end_violation = np.inf

    def fun(self, u: np.ndarray) -> np.ndarray:
        """Residuals at u (n_points * n_components + 1,); caches the Jacobian at u."""
        h = np.where(u + self.step <= 1.0, self.step, -self.step)
        batch, F = self.ev.evaluate(np.vstack([u, u + np.diag(h)]), loads=True)
        R = np.hstack([F / np.sqrt(self.points), self.penalty * batch.violation[:, None]])
        R = np.where(np.isfinite(R), R, _HUGE)
        J = (R[1:] - R[0]).T / h
        self._u, self._jac = u.copy(), np.where(np.abs(J) < _HUGE, J, 0.0)
        f, v = batch.fitness[0], batch.violation[0]
        if self.end_u is None or deb_better(f, v, self.end_fitness, self.end_violation):
            self.end_u, self.end_fitness, self.end_violation = u.copy(), f, v
        return R[0]

    def jac(self, u: np.ndarray, *_: Any) -> np.ndarray:
        if self._u is None or not np.array_equal(u, self._u):
            self.fun(u)
        return self._jac

    def polish(self, u0: np.ndarray, tol: float) -> None:
        least_squares(
            self.fun,
            u0,
            jac=self.jac,
            bounds=(0.0, 1.0),
            method="trf",
            ftol=tol,
            xtol=tol,
            gtol=tol,
            max_nfev=10**9,
        )


def _restore(ev: _Evaluator, u_start: np.ndarray, u_end: np.ndarray) -> None:
    """Evaluate points on the segment u_start -> u_end, t = 1 - 2^-k, k = 1..m + 1 (one batch)."""
    t = 1.0 - 0.5 ** np.arange(1, ev.problem.n_variables + 2)
    ev.evaluate(u_start + t[:, None] * (u_end - u_start))


class _NelderMead:
    """Batched Nelder-Mead in the unit cube (coefficients 1, 2, 1/2, 1/2), Deb's order."""

    def __init__(self, ev: _Evaluator, tol: float) -> None:
        self.ev = ev
        self.tol = tol

    def _values(self, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        U = np.clip(U, 0.0, 1.0)
        batch, _ = self.ev.evaluate(U)
        return U, _key(batch.fitness, batch.violation)

    def polish(self, u0: np.ndarray, size: float) -> tuple[np.ndarray, float]:
        """One simplex run from u0 with edge ``size``; returns its best vertex and value."""
        u0 = np.clip(u0, 0.0, 1.0)
        step = np.where(u0 + size <= 1.0, size, -size)
        S, f = self._values(np.vstack([u0, u0 + np.diag(step)]))
        while True:
            order = np.argsort(f, kind="stable")
            S, f = S[order], f[order]
            spread = abs(f[-1] - f[0]) <= self.tol * max(1.0, abs(f[0]))
            if spread and np.abs(S[1:] - S[0]).max() <= self.tol:
                return S[0], float(f[0])
            c = S[:-1].mean(axis=0)
            d = c - S[-1]
            C, fc = self._values(np.vstack([c + d, c + 2.0 * d, c + 0.5 * d, c - 0.5 * d]))
            fr, fe, foc, fic = fc
            new = None
            if fr < f[0]:
                new = 1 if fe < fr else 0
            elif fr < f[-2]:
                new = 0
            elif fr < f[-1]:
                new = 2 if foc <= fr else None
            else:
                new = 3 if fic < f[-1] else None
            if new is not None:
                S[-1], f[-1] = C[new], fc[new]
            else:
                S[1:], f[1:] = self._values(S[0] + 0.5 * (S[1:] - S[0]))


def run(problem: Problem, settings: RunSettings, progress: Progress) -> OptimizeResult:
    """Run the hybrid method (see the module docstring)."""
    o = settings.options
    n = settings.population_size
    budget = _budget(settings)
    generations = max(0, (int(o["global_fraction"] * budget) - n) // (2 * n))
    global_settings = RunSettings(
        method="tlbo",
        seed=settings.seed,
        generations=generations,
        population_size=n,
        max_evaluations=None,
        options=tlbo.check_options(dict(tlbo.SPEC.options), problem.model, n),
    )
    found = tlbo.run(problem, global_settings, progress)
    global_nfev = problem.nfev
    ev = _Evaluator(problem, progress, budget, progress.nit)
    X, f, v = found.population, found.population_fitness, found.population_violation
    U = np.clip((X - problem.lower) / ev.span, 0.0, 1.0)
    polish = o["polish"]
    if polish == "auto":
        polish = "least_squares" if problem.n_objectives == 1 else "nelder_mead"
    visited: list[np.ndarray] = []
    starts = 0
    status = Status.BUDGET
    try:
        for i in deb_order(f, v):
            if progress.stopped or ev.remaining <= 0:
                break
            if any(np.linalg.norm(U[i] - w) < o["restart_distance"] for w in visited):
                continue
            starts += 1
            visited.append(U[i])
            end = _polish(ev, polish, U[i], o)
            visited.append(end)
        else:
            status = Status.CONVERGED
    except _Stop:
        pass
    return progress.result(status, global_nfev=global_nfev, polish_starts=starts)


def _polish(ev: _Evaluator, polish: str, u0: np.ndarray, o: dict[str, Any]) -> np.ndarray:
    """Polish from u0 (unit cube); return the end point."""
    if polish == "nelder_mead":
        nm = _NelderMead(ev, o["tol"])
        u, value, size = u0, np.inf, 0.1
        while True:
            u_new, value_new = nm.polish(u, size)
            if value_new >= value:
                return u_new
            u, value, size = u_new, value_new, size * 0.1
    lsq = _LeastSquares(ev, o["penalty"], o["fd_step"])
    lsq.polish(u0, o["tol"])
    if lsq.end_violation > 0.0:
        _restore(ev, u0, lsq.end_u)
    return lsq.end_u


def _budget(settings: RunSettings) -> int:
    if settings.max_evaluations is not None:
        budget = settings.max_evaluations
        if settings.generations is not None:
            budget = min(budget, (2 * settings.generations + 1) * settings.population_size)
        return budget
    return (2 * settings.generations + 1) * settings.population_size


def check_options(
    options: dict[str, Any], model: BalancingModel, population_size: int
) -> dict[str, Any]:
    """Normalise the hybrid method's options or raise ValueError."""
    out = dict(options)
    out["global_fraction"] = as_float("global_fraction", out["global_fraction"], 0.0, 1.0)
    out["polish"] = as_choice("polish", out["polish"], POLISHES)
    out["penalty"] = as_float("penalty", out["penalty"], 0.0, np.inf)
    out["fd_step"] = as_float("fd_step", out["fd_step"], 0.0, 0.1, open_low=True)
    out["tol"] = as_float("tol", out["tol"], 0.0, 1.0, open_low=True)
    out["restart_distance"] = as_float("restart_distance", out["restart_distance"], 0.0, 2.0)
    return out


SPEC = MethodSpec(
    run=run,
    summary="TLBO global phase, then least-squares (loads) or Nelder-Mead polishes, restarts",
    options={
        "global_fraction": 0.3,
        "polish": "auto",
        "penalty": 1e3,
        "fd_step": 1e-7,
        "tol": 1e-12,
        "restart_distance": 1e-3,
    },
    min_population=2,
    default_population=lambda n_variables: 50,
    default_generations=100,
    check_options=check_options,
)
