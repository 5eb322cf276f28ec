"""A model plus a scalar fitness and an exact evaluation budget: what every optimiser works on."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from balancing_ros.models.base import BalancingModel
from balancing_ros.optimizers.archive import ParetoArchive
from balancing_ros.optimizers.feasibility import deb_best, deb_better
from balancing_ros.optimizers.scalarisation import Scalarisation  # its old home, kept

__all__ = ["Batch", "BudgetExhausted", "Problem", "Scalarisation"]


class BudgetExhausted(Exception):
    """Raised by ``Problem.evaluate`` when the evaluation budget cannot cover a request."""


@dataclass(frozen=True)
class Batch:
    """Evaluated designs: designs (n, n_variables), fitness (n,), violation (n,), objectives (n, k),
    and loads (n, n_points, n_components) when they were asked for.

    A design whose objectives, fitness or violation is not finite gets fitness = violation = inf.
    """

    designs: np.ndarray
    fitness: np.ndarray
    violation: np.ndarray
    objectives: np.ndarray
    loads: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.fitness)


class Problem:
    """Bounds, a vectorised evaluation returning fitness and violations, and a budget.

    Every design passed to ``evaluate`` counts as one evaluation (``nfev``); with
    ``max_evaluations`` set the count never exceeds it. The best design evaluated so far (Deb's
    rules) is kept in ``best_x``, ``best_fitness``, ``best_violation``, ``best_objectives``. With an
    ``archive`` (a ``ParetoArchive``) every evaluated batch is also merged into it.
    """

    def __init__(
        self,
        model: BalancingModel,
        fitness: Callable[[np.ndarray], np.ndarray],
        *,
        max_evaluations: int | None = None,
    ) -> None:
        self.model = model
        self.fitness_of = fitness
        self.max_evaluations = max_evaluations
        self.lower = np.asarray(model.lower_bounds, dtype=np.float64).copy()
        self.upper = np.asarray(model.upper_bounds, dtype=np.float64).copy()
        self.n_variables = model.n_variables
        self.n_objectives = model.n_objectives
        self.nfev = 0
        self.best_x: np.ndarray | None = None
        self.best_fitness = np.inf
        self.best_violation = np.inf
        self.best_objectives = np.full(self.n_objectives, np.nan)
        self.archive: ParetoArchive | None = None

    @property
    def remaining(self) -> int | None:
        """Evaluations left, or None without a budget."""
        if self.max_evaluations is None:
            return None
        return self.max_evaluations - self.nfev

    @property
    def exhausted(self) -> bool:
        return self.remaining == 0

    def evaluate(
        self, designs: np.ndarray, *, partial: bool = False, return_loads: bool = False
    ) -> Batch:
        """Evaluate designs (n, n_variables) as one batch (with the model's loads if asked).

        If the budget left is smaller than n: with ``partial`` only the first ``remaining``
        designs are evaluated (the batch is shorter than the request); otherwise, or when no
        evaluation is left, BudgetExhausted is raised and nothing is evaluated.
        """
        designs = np.asarray(designs, dtype=np.float64)
        remaining = self.remaining
        if remaining is not None and remaining < len(designs):
            if not partial or remaining == 0:
                raise BudgetExhausted(
                    f"{len(designs)} evaluations requested, {remaining} left of "
                    f"{self.max_evaluations}"
                )
            designs = designs[:remaining]
        evaluation = self.model.evaluate(designs, return_loads=return_loads)
        self.nfev += len(designs)
        objectives = np.asarray(evaluation.objectives, dtype=np.float64)
        violation = np.asarray(evaluation.violations, dtype=np.float64).copy()
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            fitness = np.asarray(self.fitness_of(objectives), dtype=np.float64).copy()
        broken = ~(np.isfinite(fitness) & np.isfinite(violation) & np.isfinite(objectives).all(1))
        fitness[broken] = np.inf
        violation[broken] = np.inf
        batch = Batch(designs.copy(), fitness, violation, objectives, evaluation.loads)
        self._keep_best(batch)
        if self.archive is not None:
            self.archive.add(batch.designs, objectives, violation)
        return batch

    def _keep_best(self, batch: Batch) -> None:
        i = deb_best(batch.fitness, batch.violation) if len(batch) > 1 else 0
        f, v = float(batch.fitness[i]), float(batch.violation[i])
        if self.best_x is None or bool(deb_better(f, v, self.best_fitness, self.best_violation)):
            self.best_x = batch.designs[i].copy()
            self.best_fitness, self.best_violation = f, v
            self.best_objectives = batch.objectives[i].copy()
