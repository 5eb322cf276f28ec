"""Validated run settings, the description of a method, and small option checkers."""

from __future__ import annotations

import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

    from balancing_ros.models.base import BalancingModel
    from balancing_ros.optimizers.problem import Problem
    from balancing_ros.optimizers.progress import Progress
    from balancing_ros.optimizers.result import OptimizeResult


@dataclass(frozen=True)
class RunSettings:
    """Everything a method needs besides the problem, checked by ``validate_options``.

    generations: None = until the evaluation budget is used; max_evaluations: None = no budget
    (then generations is set); scalarisation: weights / criterion / ideal for multi-objective
    models (empty for one objective); options: the method's own options, defaults filled in.
    """

    method: str
    seed: int
    generations: int | None
    population_size: int
    max_evaluations: int | None
    scalarisation: Mapping[str, Any] = field(default_factory=dict)
    options: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class RunShape:
    """What a run's memory depends on: designs per generation, variables, objectives, grid
    points and load components per point of the model, the budget (as ``RunSettings``) and
    the method's options (defaults filled in)."""

    population: int
    variables: int
    objectives: int
    points: int
    loads: int
    generations: int | None
    max_evaluations: int | None
    options: Mapping[str, Any] = field(default_factory=dict)

    def evaluations(self, per_generation: int | None = None) -> int:
        """Upper bound of the designs the run evaluates: max_evaluations, or the initial
        population plus ``per_generation`` (default: the population) per generation."""
        per = self.population if per_generation is None else per_generation
        budgets = [] if self.max_evaluations is None else [self.max_evaluations]
        if self.generations is not None:
            budgets.append(self.population + self.generations * per)
        return min(budgets) if budgets else self.population


@dataclass(frozen=True)
class MethodSpec:
    """A registered optimiser.

    run(problem, settings, progress) -> OptimizeResult; options: the method's option names and
    defaults; check_options(options, model, population_size) returns them normalised or raises
    ValueError;
    default_population(n_variables) and default_generations apply when not given;
    memory(shape) -> {part: bytes}: what the method allocates beyond the population arrays
    and the model's evaluation work that every run has (``memory.estimate_run_memory``);
    every registered method declares it (a test checks it is an upper bound);
    general: the method runs on every model (False: only on the problems ``check_problem``
    accepts); check_problem(model, scalarisation) raises ValueError for a problem the method
    cannot solve (scalarisation: weights, criterion, ideal; empty for one objective);
    ideal(model): the method's own "model" ideal vector (k,) (None: ``ideal_vector``'s runs).
    """

    run: Callable[[Problem, RunSettings, Progress], OptimizeResult]
    options: Mapping[str, Any]
    min_population: int
    default_population: Callable[[int], int]
    default_generations: int
    check_options: Callable[[dict[str, Any], BalancingModel, int], dict[str, Any]] | None = None
    memory: Callable[[RunShape], dict[str, int]] | None = None
    general: bool = True
    check_problem: Callable[[BalancingModel, Mapping[str, Any]], None] | None = None
    ideal: Callable[[BalancingModel], np.ndarray] | None = None


def as_int(name: str, value: object, minimum: int) -> int:
    """value as an int >= minimum (bool refused), or raise ValueError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if int(value) < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def as_float(name: str, value: object, low: float, high: float, *, open_low: bool = False) -> float:
    """value as a float in [low, high] (or (low, high] with open_low), or raise ValueError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not (low < v if open_low else low <= v) or not v <= high:
        bracket = "(" if open_low else "["
        raise ValueError(f"{name} must be in {bracket}{low}, {high}], got {value}")
    return v


def as_choice(name: str, value: object, choices: tuple[str, ...]) -> str:
    """value if it is one of choices, else raise ValueError."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(choices)}, got {value!r}")
    return str(value)


def as_bool(name: str, value: object) -> bool:
    """value if it is a bool, else raise ValueError."""
    if not isinstance(value, bool):
        raise ValueError(f"{name} must be true or false, got {value!r}")
    return value
