"""Differential evolution: ``scipy.optimize.differential_evolution``, vectorised.

- The population is exactly ``population_size`` designs drawn from the seed (Latin hypercube by
  default, option ``init``) and passed to scipy as ``init``; scipy's own generator is seeded from
  the same seed. ``vectorized=True`` with ``updating="deferred"`` (required by scipy for it),
  ``polish=False`` (a polish would spend evaluations outside the generation loop), ``tol=0`` by
  default so the run uses its whole budget.
- Constraints go through scipy's own mechanism, a ``NonlinearConstraint`` violation <= 0 (a
  feasible trial beats an infeasible one; an infeasible trial replaces its target when its
  violation is not larger). Each design is evaluated once: the constraint call evaluates the
  batch (fitness and violation together) and the objective call that scipy makes for the feasible
  trials reads the stored fitness.
- Generation 0 is the initial population; the callback runs after every generation. When the
  budget cannot cover a whole generation only its first trials are evaluated (the others get an
  infinite violation and are rejected), and the run ends.
Options: strategy, mutation, recombination, tol, atol (scipy's), init ("latinhypercube", "random").
"""

from __future__ import annotations

from typing import Any

import numpy as np

from balancing_ros.models.base import BalancingModel
from balancing_ros.optimizers.problem import BudgetExhausted, Problem
from balancing_ros.optimizers.progress import Progress
from balancing_ros.optimizers.result import OptimizeResult, Status
from balancing_ros.optimizers.settings import (
    MethodSpec,
    RunSettings,
    RunShape,
    as_choice,
    as_float,
)

STRATEGIES = (
    "best1bin", "best1exp", "rand1bin", "rand1exp", "rand2bin", "rand2exp", "best2bin",
    "best2exp", "currenttobest1bin", "currenttobest1exp", "randtobest1bin", "randtobest1exp",
)  # fmt: skip
INITS = ("latinhypercube", "random")


class _StopRequested(Exception):
    """The callback asked to stop before scipy's first generation."""


class _Evaluations:
    """Designs evaluated for scipy, looked up by exact value so each is evaluated once.

    Holds the latest batch and the current population (pruned every generation).
    """

    def __init__(self, problem: Problem, progress: Progress) -> None:
        self.problem = problem
        self.progress = progress
        m = problem.n_variables
        self.X = np.empty((0, m))
        self.fitness = np.empty(0)
        self.violation = np.empty(0)
        self.population_calls = 0
        self.initial_reported = False

    def lookup(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Index into the store of each row of X (n, m), and whether it was found."""
        if len(self.X) == 0:
            return np.zeros(len(X), dtype=np.int64), np.zeros(len(X), dtype=bool)
        equal = (X[:, None, :] == self.X[None, :, :]).all(axis=2)
        return equal.argmax(axis=1), equal.any(axis=1)

    def evaluate(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(fitness, violation) of X (n, m): stored rows looked up, the others evaluated."""
        index, found = self.lookup(X)
        fitness = np.where(found, self.fitness[index] if len(self.X) else np.inf, np.inf)
        violation = np.where(found, self.violation[index] if len(self.X) else np.inf, np.inf)
        missing = np.flatnonzero(~found)
        if missing.size:
            batch = self.problem.evaluate(X[missing], partial=True)
            done = missing[: len(batch)]
            fitness[done], violation[done] = batch.fitness, batch.violation
            self.X = np.vstack([self.X, batch.designs])
            self.fitness = np.concatenate([self.fitness, batch.fitness])
            self.violation = np.concatenate([self.violation, batch.violation])
        return fitness, violation

    def keep(self, X: np.ndarray) -> np.ndarray:
        """Prune the store to the rows of X (the population); return their fitness."""
        index, found = self.lookup(X)
        index = index[found]
        self.X, self.fitness, self.violation = (
            self.X[index],
            self.fitness[index],
            self.violation[index],
        )
        return self.fitness.copy()

    def constraint(self, x: np.ndarray) -> np.ndarray:
        """scipy constraint: x (m, S) or (m,) -> violation (1, S) or (1,)."""
        rows = np.atleast_2d(np.asarray(x).T)
        if np.ndim(x) == 2:
            self.population_calls += 1
            if self.population_calls == 2:
                self.report_initial()
        _, violation = self.evaluate(rows)
        return violation[None, :] if np.ndim(x) == 2 else violation

    def objective(self, x: np.ndarray) -> np.ndarray:
        """scipy objective: x (m, S) -> fitness (S,)."""
        fitness, _ = self.evaluate(np.atleast_2d(np.asarray(x).T))
        return fitness

    def report_initial(self) -> None:
        """Report generation 0 (the initial population) once; raise if the callback stops."""
        if not self.initial_reported:
            self.initial_reported = True
            if self.progress.report(0, self.fitness):
                raise _StopRequested


def run(problem: Problem, settings: RunSettings, progress: Progress) -> OptimizeResult:
    """Run scipy's differential evolution (see the module docstring)."""
    from scipy.optimize import NonlinearConstraint, differential_evolution  # when used

    o = settings.options
    n, m = settings.population_size, problem.n_variables
    init_seed, de_seed = np.random.SeedSequence(settings.seed).spawn(2)
    init_rng = np.random.default_rng(init_seed)
    if o["init"] == "latinhypercube":
        from scipy.stats import qmc  # imported when used: scipy.stats costs seconds to import

        fractions = qmc.LatinHypercube(d=m, rng=init_rng).random(n)
    else:
        fractions = init_rng.random((n, m))
    init = problem.lower + fractions * (problem.upper - problem.lower)
    store = _Evaluations(problem, progress)

    def callback(intermediate_result: Any) -> bool:
        fitness = store.keep(np.atleast_2d(intermediate_result.population))
        return progress.report(int(intermediate_result.nit), fitness)

    status = Status.GENERATIONS
    try:
        scipy_result = differential_evolution(
            store.objective,
            list(zip(problem.lower, problem.upper, strict=True)),
            strategy=o["strategy"],
            maxiter=settings.generations if settings.generations is not None else 10**9,
            mutation=o["mutation"],
            recombination=o["recombination"],
            rng=np.random.default_rng(de_seed),
            callback=callback,
            polish=False,
            init=init,
            atol=o["atol"],
            tol=o["tol"],
            updating="deferred",
            vectorized=True,
            constraints=NonlinearConstraint(store.constraint, -np.inf, 0.0),
        )
        generations_done = settings.generations is not None and (
            scipy_result.nit >= settings.generations
        )
        if not generations_done and not progress.stopped:
            status = Status.CONVERGED
    except (BudgetExhausted, _StopRequested):
        pass
    if not store.initial_reported:
        store.initial_reported = True
        progress.report(0, store.fitness)
    return progress.result(status)


def check_options(
    options: dict[str, Any], model: BalancingModel, population_size: int
) -> dict[str, Any]:
    """Normalise DE's options or raise ValueError."""
    out = dict(options)
    out["strategy"] = as_choice("strategy", out["strategy"], STRATEGIES)
    out["init"] = as_choice("init", out["init"], INITS)
    mutation = out["mutation"]
    if isinstance(mutation, tuple | list):
        if len(mutation) != 2:
            raise ValueError(f"mutation must be a number or (min, max), got {mutation!r}")
        low, high = (as_float("mutation", v, 0.0, 2.0) for v in mutation)
        if low > high:
            raise ValueError(f"mutation (min, max) needs min <= max, got {mutation!r}")
        out["mutation"] = (low, high)
    else:
        out["mutation"] = as_float("mutation", mutation, 0.0, 2.0)
    out["recombination"] = as_float("recombination", out["recombination"], 0.0, 1.0)
    out["tol"] = as_float("tol", out["tol"], 0.0, np.inf)
    out["atol"] = as_float("atol", out["atol"], 0.0, np.inf)
    return out


def memory(shape: RunShape) -> dict[str, int]:
    """The duplicate lookup (a batch of p against a store of up to 2p designs: booleans per
    variable, then per pair) and scipy's population, energies and trials."""
    p, m = shape.population, shape.variables
    return {
        "duplicate lookup": p * 2 * p * (m + 2),
        "scipy population and trials": p * (m + 2) * 8 * 8,
    }


SPEC = MethodSpec(
    run=run,
    options={
        "strategy": "best1bin",
        "mutation": (0.5, 1.0),
        "recombination": 0.7,
        "tol": 0.0,
        "atol": 0.0,
        "init": "latinhypercube",
    },
    min_population=5,
    default_population=lambda n_variables: 15 * n_variables,
    default_generations=100,
    check_options=check_options,
    memory=memory,
)
