"""A model plus a scalar fitness and an exact evaluation budget: what every optimiser works on."""

from __future__ import annotations

import weakref
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from balancing_ros.models.base import BalancingModel, parameters_as_dict
from balancing_ros.models.puma560 import PUMA560Params
from balancing_ros.optimizers import minmax
from balancing_ros.optimizers.archive import ParetoArchive
from balancing_ros.optimizers.feasibility import deb_best, deb_better

IDEAL_CHOICES = ("model", "table1")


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


@dataclass(frozen=True)
class Scalarisation:
    """How a model's objectives (n, k) become one fitness value per design (n,).

    One objective: fitness = that objective (``objective_index``). Several: the min-max
    ``criterion`` of ``balancing_ros.optimizers.minmax`` with ``weights`` (k,) and ``ideal``
    f0 (k,).
    """

    objective_index: int | None = None
    weights: np.ndarray | None = None
    criterion: str | None = None
    ideal: np.ndarray | None = None

    def __call__(self, objectives: np.ndarray) -> np.ndarray:
        if self.objective_index is not None:
            return objectives[:, self.objective_index]
        return minmax.criterion_values(objectives, self.weights, self.ideal, self.criterion)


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


_IDEAL_CACHE: weakref.WeakKeyDictionary[BalancingModel, np.ndarray] = weakref.WeakKeyDictionary()


def check_scalarisation(
    model: BalancingModel,
    weights: object = None,
    criterion: object = None,
    ideal: object = None,
) -> dict[str, object]:
    """Validate the scalarisation options for a model; return them normalised, or raise.

    One objective: weights, criterion and ideal must be left out. Several: weights default to
    equal weights, criterion to "weighted_sum", ideal to ``default_ideal(model)``; ideal may be
    "table1" (Table 1's printed f0, PUMA-560 only), "model" (``minmax.ideal_vector`` of the
    model, computed once per model object, its evaluations reported as ``ideal_nfev``, not
    charged to the run's budget) or k numbers.
    """
    k = model.n_objectives
    if k == 1:
        given = [name for name, v in (("weights", weights), ("criterion", criterion),
                                      ("ideal", ideal)) if v is not None]  # fmt: skip
        if given:
            raise ValueError(
                f"{', '.join(given)} apply to models with several objectives; model "
                f"{model.name!r} has one ({model.objective_names[0]})"
            )
        return {}
    w = np.full(k, 1.0 / k) if weights is None else minmax.check_weights(weights, k)
    criterion = "weighted_sum" if criterion is None else criterion
    if criterion not in minmax.CRITERIA:
        raise ValueError(f"unknown criterion {criterion!r}; known: {', '.join(minmax.CRITERIA)}")
    ideal = default_ideal(model) if ideal is None else ideal
    if isinstance(ideal, str):
        if ideal not in IDEAL_CHOICES:
            raise ValueError(f"ideal must be k numbers or one of {', '.join(IDEAL_CHOICES)}")
        if ideal == "table1" and model.name != "puma560":
            raise ValueError(f"ideal='table1' is Table 1's PUMA-560 f0, not for {model.name!r}")
    else:
        ideal = minmax.check_ideal(ideal, k)
    return {"weights": w, "criterion": criterion, "ideal": ideal}


def default_ideal(model: BalancingModel) -> str:
    """Default ideal: "table1" for the paper's PUMA-560 (its fixed parameters), else "model".

    Table 1's f0 is free and reproduces the paper's criterion, but it is the ideal of the
    authors' model: on the exact physics f2 goes below the printed f0_2 = 29.59 N m (the GA's
    f2-optimal design gives 25.7 N m), and since eqs. (12)-(14) take |f0_i - f_i|, designs beating
    f0_i are penalised. Pass ideal="model" when a weight vector favours f2 that strongly.
    """
    paper = parameters_as_dict(PUMA560Params())
    if model.name == "puma560" and model.fixed_parameters() == paper:
        return "table1"
    return "model"


def resolve_ideal(model: BalancingModel, ideal: str | np.ndarray) -> tuple[np.ndarray, int]:
    """The ideal vector for ``ideal`` ("model", "table1" or numbers) and the evaluations it cost.

    The cost is non-zero only the first time "model" is resolved for a model object.
    """
    if isinstance(ideal, np.ndarray):
        return ideal, 0
    if ideal == "table1":
        return minmax.TABLE1_IDEAL.copy(), 0
    if model in _IDEAL_CACHE:
        return _IDEAL_CACHE[model].copy(), 0
    values, cost = minmax.ideal_vector(model, return_nfev=True)
    _IDEAL_CACHE[model] = values
    return values.copy(), cost
