"""Per-generation bookkeeping shared by all optimisers: history, the callback, the result."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from balancing_ros.optimizers.problem import Problem
from balancing_ros.optimizers.result import (
    STATUS_MESSAGES,
    GenerationInfo,
    History,
    OptimizeResult,
    Status,
)

Callback = Callable[[GenerationInfo], object]


class Progress:
    """Records each generation of a run, calls the user's callback and builds the result.

    ``report`` returns True when the callback asked to stop (by returning a true value).
    """

    def __init__(
        self, problem: Problem, callback: Callback | None, *, method: str, seed: int
    ) -> None:
        self.problem = problem
        self.callback = callback
        self.method = method
        self.seed = seed
        self.nit = 0
        self.stopped = False
        self._rows: list[tuple[int, int, float, float, float]] = []

    def report(self, generation: int, population_fitness: np.ndarray | None = None) -> bool:
        """Record generation ``generation``; population_fitness (n,) gives the population mean."""
        p = self.problem
        mean = np.nan
        if population_fitness is not None:
            finite = np.asarray(population_fitness)[np.isfinite(population_fitness)]
            mean = float(finite.mean()) if finite.size else np.nan
        self.nit = generation
        self._rows.append((generation, p.nfev, p.best_fitness, p.best_violation, mean))
        if self.callback is None or p.best_x is None:
            return False
        info = GenerationInfo(
            generation=generation,
            nfev=p.nfev,
            x=p.best_x.copy(),
            fun=p.best_fitness,
            violation=p.best_violation,
            objectives=p.best_objectives.copy(),
            mean_fitness=mean,
        )
        if self.callback(info):
            self.stopped = True
        return self.stopped

    def history(self) -> History:
        columns = list(zip(*self._rows, strict=True)) if self._rows else [(), (), (), (), ()]
        generation, nfev, fun, violation, mean = columns
        return History(
            generation=np.asarray(generation, dtype=np.int64),
            nfev=np.asarray(nfev, dtype=np.int64),
            fun=np.asarray(fun, dtype=np.float64),
            violation=np.asarray(violation, dtype=np.float64),
            mean_fitness=np.asarray(mean, dtype=np.float64),
        )

    def result(self, status: Status, **extra: Any) -> OptimizeResult:
        """The run's result; a callback stop overrides ``status``. extra: method-specific fields."""
        p = self.problem
        if self.stopped:
            status = Status.CALLBACK
        elif p.exhausted:
            status = Status.BUDGET
        feasible = p.best_x is not None and p.best_violation <= 0.0
        message = STATUS_MESSAGES[status]
        if not feasible:
            message += "; no feasible design was found"
        fields: dict[str, Any] = {
            "x": None if p.best_x is None else p.best_x.copy(),
            "fun": p.best_fitness,
            "objectives": p.best_objectives.copy(),
            "violation": p.best_violation,
            "nfev": p.nfev,
            "nit": self.nit,
            "history": self.history(),
            "seed": self.seed,
            "method": self.method,
            "message": message,
            "status": status,
            "success": feasible,
            "front": None,
        }
        fields.update(extra)
        return OptimizeResult(fields)
