"""The entry point ``minimize(model, method, seed=...)`` and its validation without running."""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np

from balancing_ros.models.base import BalancingModel
from balancing_ros.optimizers.problem import Problem
from balancing_ros.optimizers.progress import Callback, Progress
from balancing_ros.optimizers.registry import REGISTRY
from balancing_ros.optimizers.result import OptimizeResult
from balancing_ros.optimizers.scalarisation import (
    MODEL_IDEAL,
    Scalarisation,
    check_scalarisation,
    named_ideal,
)
from balancing_ros.optimizers.settings import RunSettings, as_int

SCALARISATION_OPTIONS = ("weights", "criterion", "ideal")

_IDEAL_CACHE: weakref.WeakKeyDictionary[BalancingModel, np.ndarray] = weakref.WeakKeyDictionary()
_OWN_IDEAL_CACHE: weakref.WeakKeyDictionary[BalancingModel, dict[str, np.ndarray]] = (
    weakref.WeakKeyDictionary()
)


def validate_options(
    model: BalancingModel,
    method: str,
    *,
    seed: int = 0,
    generations: int | None = None,
    population_size: int | None = None,
    max_evaluations: int | None = None,
    **options: Any,
) -> RunSettings:
    """Check a run request without running it; return the settings ``minimize`` would use.

    Raises ValueError with a message naming the problem for: an unknown method or option, a
    seed that is not an integer >= 0, generations or max_evaluations not an integer >= 1, a
    budget smaller than the population, a population below the method's minimum, bad weights,
    criterion or ideal (``check_scalarisation``), or a bad method option. Without any budget the
    method's default number of generations is used.
    """
    return _settings(
        model, method, seed, generations, population_size, max_evaluations, options, True
    )


def _settings(
    model: BalancingModel,
    method: str,
    seed: object,
    generations: object,
    population_size: object,
    max_evaluations: object,
    options: dict[str, Any],
    scalarised: bool,
) -> RunSettings:
    options = dict(options)
    if not isinstance(model, BalancingModel):
        raise ValueError(f"model must be a BalancingModel, got {type(model).__name__}")
    if method not in REGISTRY:
        raise ValueError(f"unknown method {method!r}; known methods: {', '.join(REGISTRY)}")
    spec = REGISTRY[method]
    seed = as_int("seed", seed, 0)
    if generations is not None:
        generations = as_int("generations", generations, 1)
    if max_evaluations is not None:
        max_evaluations = as_int("max_evaluations", max_evaluations, 1)
    if population_size is None:
        population_size = spec.default_population(model.n_variables)
    population_size = as_int(f"population_size for {method}", population_size, spec.min_population)
    if max_evaluations is not None and max_evaluations < population_size:
        raise ValueError(
            f"max_evaluations ({max_evaluations}) must be at least population_size "
            f"({population_size}): the first population has to be evaluated"
        )
    if generations is None and max_evaluations is None:
        generations = spec.default_generations
    scalarisation = {}
    if scalarised:
        given = {name: options.pop(name) for name in SCALARISATION_OPTIONS if name in options}
        scalarisation = check_scalarisation(model, **given)
    unknown = sorted(set(options) - set(spec.options))
    if unknown:
        known = sorted(set(spec.options) | (set(SCALARISATION_OPTIONS) if scalarised else set()))
        raise ValueError(
            f"unknown option(s) {', '.join(unknown)} for method {method!r}; known: "
            f"{', '.join(known)}"
        )
    method_options = {**spec.options, **options}
    if spec.check_options is not None:
        method_options = spec.check_options(method_options, model, population_size)
    if spec.check_problem is not None:
        spec.check_problem(model, scalarisation)
    return RunSettings(
        method=method,
        seed=seed,
        generations=generations,
        population_size=population_size,
        max_evaluations=max_evaluations,
        scalarisation=scalarisation,
        options=method_options,
    )


def minimize(
    model: BalancingModel,
    method: str,
    *,
    seed: int,
    max_evaluations: int | None = None,
    generations: int | None = None,
    population_size: int | None = None,
    callback: Callback | None = None,
    **options: Any,
) -> OptimizeResult:
    """Minimise a model's fitness with a registered method (``METHODS``).

    Fitness: the objective of a one-objective model; for several objectives the criterion of
    options ``weights`` (k values >= 0 summing to 1, default equal), ``criterion``
    ("weighted_sum", eq. 13 as printed, default; "minmax", eq. 12) and ``ideal`` (default: the
    model's registry entry's choice, its own or a published one such as "table1"; or k numbers;
    see ``scalarisation.check_scalarisation``).
    The budget is ``generations`` and/or ``max_evaluations`` (whichever ends first; neither: the
    method's default generations); ``callback(GenerationInfo)`` runs after every generation and
    stops the run by returning True. The same seed gives the same result bit for bit.
    Raises ValueError for invalid requests (see ``validate_options``).
    """
    settings = validate_options(
        model,
        method,
        seed=seed,
        generations=generations,
        population_size=population_size,
        max_evaluations=max_evaluations,
        **options,
    )
    s = settings.scalarisation
    if not s:
        return _run(model, settings, Scalarisation(objective_index=0), callback, {})
    ideal, ideal_nfev = resolve_ideal(model, s["ideal"], method)
    scalarisation = Scalarisation(weights=s["weights"], criterion=s["criterion"], ideal=ideal)
    extra = {
        "weights": s["weights"],
        "criterion": s["criterion"],
        "ideal": ideal,
        "ideal_nfev": ideal_nfev,
    }
    return _run(model, settings, scalarisation, callback, extra)


def minimize_objective(
    model: BalancingModel,
    index: int,
    method: str,
    *,
    seed: int,
    max_evaluations: int | None = None,
    generations: int | None = None,
    population_size: int | None = None,
    callback: Callback | None = None,
    **options: Any,
) -> OptimizeResult:
    """Like ``minimize`` with fitness = objective ``index`` alone (used for the ideal vector)."""
    index = as_int("objective index", index, 0)
    if index >= model.n_objectives:
        raise ValueError(f"objective index must be below {model.n_objectives}, got {index}")
    if set(options) & set(SCALARISATION_OPTIONS):
        raise ValueError("weights, criterion and ideal do not apply to a single objective")
    settings = _settings(
        model, method, seed, generations, population_size, max_evaluations, options, False
    )
    return _run(model, settings, Scalarisation(objective_index=index), callback, {})


def _run(
    model: BalancingModel,
    settings: RunSettings,
    scalarisation: Scalarisation,
    callback: Callback | None,
    extra: dict[str, Any],
) -> OptimizeResult:
    problem = Problem(model, scalarisation, max_evaluations=settings.max_evaluations)
    progress = Progress(problem, callback, method=settings.method, seed=settings.seed)
    result = REGISTRY[settings.method].run(problem, settings, progress)
    result.update(extra)
    return result


def ideal_vector(
    model: BalancingModel,
    *,
    method: str = "tlbo",
    seed: int = 0,
    max_evaluations: int | None = 4000,
    return_nfev: bool = False,
    **options: Any,
) -> np.ndarray | tuple[np.ndarray, int]:
    """Ideal vector f0 of eq. (11) on a model: each objective minimised alone, shape (k,).

    Runs ``method`` once per objective through ``minimize_objective`` with the given seed and
    budget per objective (k x max_evaluations evaluations) and returns the best value of each
    objective found (with the evaluations used if ``return_nfev``).
    """
    runs = [
        minimize_objective(model, i, method, seed=seed, max_evaluations=max_evaluations, **options)
        for i in range(model.n_objectives)
    ]
    values = np.array([run.objectives[i] for i, run in enumerate(runs)], dtype=np.float64)
    if return_nfev:
        return values, sum(run.nfev for run in runs)
    return values


def resolve_ideal(
    model: BalancingModel, ideal: str | np.ndarray, method: str | None = None
) -> tuple[np.ndarray, int]:
    """The ideal vector for ``ideal`` ("model", a published name or numbers) and its cost.

    "model" is ``ideal_vector``'s, or the method's own (``MethodSpec.ideal``, e.g. exact
    minima) when it declares one. The cost (evaluations) is non-zero only the first time
    "model" is resolved for a model object.
    """
    if isinstance(ideal, np.ndarray):
        return ideal, 0
    if ideal != MODEL_IDEAL:
        return named_ideal(ideal), 0
    own = None if method is None else REGISTRY[method].ideal
    if own is not None:
        assert method is not None
        cached = _OWN_IDEAL_CACHE.setdefault(model, {})
        if method not in cached:
            cached[method] = np.asarray(own(model), dtype=np.float64)
        return cached[method].copy(), 0
    if model in _IDEAL_CACHE:
        return _IDEAL_CACHE[model].copy(), 0
    values, cost = ideal_vector(model, return_nfev=True)
    _IDEAL_CACHE[model] = values
    return values.copy(), cost
