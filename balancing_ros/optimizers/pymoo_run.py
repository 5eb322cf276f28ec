"""Running a pymoo algorithm on a ``Problem``: the vectorised adapter, the ask-and-tell loop,
and the boundary repair of ``pareto``. Imported by the methods when they run (pymoo is slow to
import).

Constraints are pymoo's feasibility-first handling of one inequality G = violation <= 0. The loop
evaluates each generation's offspring as one batch through the ``Problem`` (so every evaluation
is counted), truncating the last batch to the budget left, and reports every generation
(generation 0 = the initial population).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pymoo.core.algorithm import Algorithm
from pymoo.core.problem import Problem as PymooProblem
from pymoo.core.repair import Repair
from pymoo.core.termination import NoTermination

from balancing_ros.optimizers.problem import Problem
from balancing_ros.optimizers.progress import Progress

_BIG = 1e30


class PymooAdapter(PymooProblem):  # type: ignore[misc]
    """A ``Problem`` seen by pymoo: F = fitness (n, 1), or the k objectives (n, k) when
    ``multi_objective``; G = violation (n, 1). Non-finite values become 1e30."""

    def __init__(self, problem: Problem, multi_objective: bool = False) -> None:
        super().__init__(
            n_var=problem.n_variables,
            n_obj=problem.n_objectives if multi_objective else 1,
            n_ieq_constr=1,
            xl=problem.lower,
            xu=problem.upper,
        )
        self.problem = problem
        self.multi_objective = multi_objective

    def _evaluate(
        self, X: np.ndarray, out: dict[str, Any], *args: object, **kwargs: object
    ) -> None:
        batch = self.problem.evaluate(X)
        broken = ~np.isfinite(batch.fitness)
        F = batch.objectives.copy() if self.multi_objective else batch.fitness[:, None].copy()
        F[broken] = _BIG
        out["F"] = F
        out["G"] = np.where(broken, _BIG, batch.violation)[:, None]

    def population_fitness(self, F: np.ndarray) -> np.ndarray:
        """Fitness of a pymoo population's F, (n,)."""
        if not self.multi_objective:
            return F[:, 0]
        with np.errstate(invalid="ignore", over="ignore"):
            return np.asarray(self.problem.fitness_of(F), dtype=np.float64)


def run_pymoo(
    algorithm: Algorithm,
    adapter: PymooAdapter,
    *,
    seed: int,
    generations: int | None,
    progress: Progress,
    first_generation: int = 0,
) -> tuple[int, bool]:
    """Ask-and-tell loop; returns (last generation number reported, stop requested).

    Runs until ``generations`` after the initial population, the budget or a callback stop.
    """
    problem = adapter.problem
    algorithm.setup(adapter, termination=NoTermination(), seed=seed, verbose=False)
    done = -1
    generation = first_generation - 1
    while not problem.exhausted and (generations is None or done < generations):
        offspring = algorithm.ask()
        if offspring is None or len(offspring) == 0:
            break
        remaining = problem.remaining
        if remaining is not None and len(offspring) > remaining:
            offspring = offspring[:remaining]
        algorithm.evaluator.eval(adapter, offspring, algorithm=algorithm)
        algorithm.tell(infills=offspring)
        done += 1
        generation += 1
        fitness = adapter.population_fitness(algorithm.pop.get("F"))
        if progress.report(generation, fitness):
            return generation, True
    return generation, False


class BoundarySnap(Repair):  # type: ignore[misc]
    """Sets each variable of designs X (n, n_variables) that lies within ``distance`` of a bound
    (as a fraction of its range) to that bound with probability ``probability``."""

    def __init__(self, distance: float, probability: float) -> None:
        super().__init__()
        self.distance = distance
        self.probability = probability

    def _do(
        self,
        problem: PymooProblem,
        X: np.ndarray,
        random_state: np.random.Generator,
        **kwargs: object,
    ) -> np.ndarray:
        lower, upper = problem.xl, problem.xu
        unit = (X - lower) / np.where(upper > lower, upper - lower, 1.0)
        hit = random_state.random(X.shape) < self.probability
        X = np.where(hit & (unit < self.distance), lower, X)
        return np.where(hit & (unit > 1.0 - self.distance), upper, X)
