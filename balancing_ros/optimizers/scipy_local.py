"""Nelder-Mead ("nm") and conjugate gradient ("cg") from ``scipy.optimize.minimize``, multi-start.

Search space: the unit cube u in [0, 1]^m, x = lower + u (upper - lower) (a model's variables
may span orders of magnitude). Penalised objective: F(u) = fitness(x) + penalty (violation(x) +
distance of u outside the cube), with the model evaluated at the clipped point x(clip(u)); a
non-finite value becomes 1e30.

One restart is one generation: draw ``population_size`` uniform random points (one batch), start
from the best of them (Deb's rules) and run the scipy method until its own termination (``tol``,
``maxiter``). Restarts follow each other until ``generations`` or the evaluation budget end.
CG's gradient is a forward difference in u with step ``gradient_step``: the base point and its m
shifted copies are evaluated as one batch of m + 1 designs (``jac=True``). A request the budget
cannot cover raises inside the objective; the run then ends with the best design so far (NM asks
for one design at a time and uses the budget exactly; a CG batch that does not fit is not
evaluated). mean_fitness in the callback is the mean fitness of the restarts' end points.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from balancing_ros.models.base import BalancingModel
from balancing_ros.optimizers.feasibility import deb_best
from balancing_ros.optimizers.problem import BudgetExhausted, Problem
from balancing_ros.optimizers.progress import Progress
from balancing_ros.optimizers.result import OptimizeResult, Status
from balancing_ros.optimizers.settings import (
    MethodSpec,
    RunSettings,
    RunShape,
    as_bool,
    as_float,
    as_int,
)

_BIG = 1e30


class _PenalisedObjective:
    """F(u) for scipy, keeping the best (lowest F) point of the current restart."""

    def __init__(self, problem: Problem, penalty: float, step: float) -> None:
        self.problem = problem
        self.penalty = penalty
        self.step = step
        self.span = problem.upper - problem.lower
        self.best_value = np.inf
        self.best_fitness = np.inf

    def _values(self, U: np.ndarray) -> np.ndarray:
        inside = np.clip(U, 0.0, 1.0)
        batch = self.problem.evaluate(self.problem.lower + inside * self.span)
        outside = np.abs(U - inside).sum(axis=1)
        values = batch.fitness + self.penalty * (batch.violation + outside)
        values = np.where(np.isfinite(values), values, _BIG)
        i = int(np.argmin(values))
        if values[i] < self.best_value:
            self.best_value, self.best_fitness = float(values[i]), float(batch.fitness[i])
        return values

    def value(self, u: np.ndarray) -> float:
        return float(self._values(u[None, :])[0])

    def value_and_gradient(self, u: np.ndarray) -> tuple[float, np.ndarray]:
        U = np.vstack([u, u + self.step * np.eye(len(u))])
        values = self._values(U)
        return float(values[0]), (values[1:] - values[0]) / self.step


def _run(
    problem: Problem, settings: RunSettings, progress: Progress, scipy_method: str
) -> OptimizeResult:
    from scipy.optimize import minimize as scipy_minimize  # imported when used

    o = settings.options
    rng = np.random.default_rng(settings.seed)
    objective = _PenalisedObjective(problem, o["penalty"], o.get("gradient_step", 0.0))
    scipy_options: dict[str, Any] = {}
    if o["maxiter"] is not None:
        scipy_options["maxiter"] = o["maxiter"]
    if "adaptive" in o:
        scipy_options["adaptive"] = o["adaptive"]
    end_fitness: list[float] = []
    restart = 0
    stop = False
    while not stop and not problem.exhausted:
        if settings.generations is not None and restart >= settings.generations:
            break
        restart += 1
        objective.best_value = objective.best_fitness = np.inf
        try:
            U = rng.random((settings.population_size, problem.n_variables))
            starts = problem.evaluate(problem.lower + U * objective.span, partial=True)
            u0 = U[deb_best(starts.fitness, starts.violation)]
            if scipy_method == "CG":
                scipy_minimize(
                    objective.value_and_gradient,
                    u0,
                    jac=True,
                    method="CG",
                    tol=o["tol"],
                    options=scipy_options,
                )
            else:
                scipy_minimize(
                    objective.value, u0, method=scipy_method, tol=o["tol"], options=scipy_options
                )
        except BudgetExhausted:
            pass
        if np.isfinite(objective.best_fitness):
            end_fitness.append(objective.best_fitness)
        stop = progress.report(restart, np.asarray(end_fitness))
    return progress.result(Status.GENERATIONS)


def run_nelder_mead(problem: Problem, settings: RunSettings, progress: Progress) -> OptimizeResult:
    """Multi-start Nelder-Mead (see the module docstring)."""
    return _run(problem, settings, progress, "Nelder-Mead")


def run_conjugate_gradient(
    problem: Problem, settings: RunSettings, progress: Progress
) -> OptimizeResult:
    """Multi-start conjugate gradient with a batched forward-difference gradient."""
    return _run(problem, settings, progress, "CG")


def check_options(
    options: dict[str, Any], model: BalancingModel, population_size: int
) -> dict[str, Any]:
    """Normalise the local methods' options or raise ValueError."""
    out = dict(options)
    out["penalty"] = as_float("penalty", out["penalty"], 0.0, np.inf, open_low=True)
    if out["tol"] is not None:
        out["tol"] = as_float("tol", out["tol"], 0.0, np.inf)
    if out["maxiter"] is not None:
        out["maxiter"] = as_int("maxiter", out["maxiter"], 1)
    if "gradient_step" in out:
        out["gradient_step"] = as_float(
            "gradient_step", out["gradient_step"], 0.0, 0.5, open_low=True
        )
    if "adaptive" in out:
        out["adaptive"] = as_bool("adaptive", out["adaptive"])
    return out


def memory(shape: RunShape) -> dict[str, int]:
    """The random starts (p designs) and scipy's simplex or gradient batch (m + 1 designs)."""
    p, m = shape.population, shape.variables
    return {"starts": p * m * 8 * 2, "simplex or gradient": (m + 1) * (m + 2) * 8 * 8}


_OPTIONS = {"penalty": 1e6, "tol": None, "maxiter": None}

NELDER_MEAD = MethodSpec(
    run=run_nelder_mead,
    options={**_OPTIONS, "adaptive": False},
    min_population=1,
    default_population=lambda n_variables: 1,
    default_generations=10,
    check_options=check_options,
    memory=memory,
)

CONJUGATE_GRADIENT = MethodSpec(
    run=run_conjugate_gradient,
    options={**_OPTIONS, "gradient_step": 1e-7},
    min_population=1,
    default_population=lambda n_variables: 1,
    default_generations=10,
    check_options=check_options,
    memory=memory,
)
