"""What a run reports: per-generation info, history, the result object, a Pareto front."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np


class Status(IntEnum):
    """Why a run ended (``OptimizeResult.status``)."""

    GENERATIONS = 0
    BUDGET = 1
    CALLBACK = 2
    CONVERGED = 3


STATUS_MESSAGES = {
    Status.GENERATIONS: "generation limit reached",
    Status.BUDGET: "evaluation budget exhausted",
    Status.CALLBACK: "stopped by the callback",
    Status.CONVERGED: "converged",
}


@dataclass(frozen=True)
class GenerationInfo:
    """Passed to the callback after every generation.

    generation: 0 is the initial population (population methods) or the first restart is 1
    (nm, cg); nfev: evaluations so far; x (n_variables,), fun, violation, objectives
    (n_objectives,): the best design so far under Deb's rules; mean_fitness: mean fitness of the
    current population (nan when none is finite).
    """

    generation: int
    nfev: int
    x: np.ndarray
    fun: float
    violation: float
    objectives: np.ndarray
    mean_fitness: float


@dataclass(frozen=True)
class History:
    """Per-generation record, one entry per reported generation, each array shape (g,)."""

    generation: np.ndarray
    nfev: np.ndarray
    fun: np.ndarray
    violation: np.ndarray
    mean_fitness: np.ndarray


@dataclass(frozen=True)
class ParetoFront:
    """Non-dominated feasible designs of a multi-objective run.

    x (p, n_variables), objectives (p, n_objectives); hypervolume of objectives / reference_point
    against (1, ..., 1), i.e. the dominated fraction of the box [0, reference_point] (None when no
    reference point is known); weights (q, n_objectives) and, per weight vector, the index into
    the front of the member minimising ``criterion`` (picks, (q,)) and its value (pick_values).
    """

    x: np.ndarray
    objectives: np.ndarray
    hypervolume: float | None
    reference_point: np.ndarray | None
    weights: np.ndarray
    criterion: str
    picks: np.ndarray
    pick_values: np.ndarray


class OptimizeResult(dict[str, Any]):
    """Result of ``balancing_ros.optimizers.minimize``: a dict whose keys are also attributes,
    as scipy's ``OptimizeResult`` (defined here, since importing scipy.optimize costs a node's
    start-up more than all of its other modules).

    x (n_variables,): best design evaluated (Deb's rules on the run's fitness); fun: its fitness;
    objectives (n_objectives,); violation: its total constraint violation (0 = feasible); nfev:
    model evaluations used (never above the budget); nit: generations after the initial one
    (restarts for nm, cg); history: ``History``; seed, method, message, status (``Status``),
    success (a feasible design was found); front: ``ParetoFront`` for nsga2 on a
    multi-objective model, else None. Methods may add fields (documented in their module).
    """

    def __getattr__(self, name: str) -> Any:
        try:
            return self[name]
        except KeyError as exc:
            raise AttributeError(name) from exc

    def __setattr__(self, name: str, value: Any) -> None:
        self[name] = value

    def __delattr__(self, name: str) -> None:
        try:
            del self[name]
        except KeyError as exc:
            raise AttributeError(name) from exc

    def __dir__(self) -> list[str]:
        return list(self.keys())

    def __repr__(self) -> str:
        if not self:
            return f"{type(self).__name__}()"
        width = max(map(len, self)) + 1
        return "\n".join(f"{key.rjust(width)}: {value!r}" for key, value in self.items())
