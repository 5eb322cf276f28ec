"""The common optimiser interface on small test models: budget, seeds, callback, validation."""

from __future__ import annotations

import numpy as np
import pytest

from balancing_dev.toy import constrained_sphere, two_objectives
from balancing_ros.models.base import BalancingModel
from balancing_ros.optimizers import (
    METHODS,
    REGISTRY,
    GenerationInfo,
    Status,
    minimize,
    validate_options,
)
from balancing_ros.optimizers.feasibility import deb_best, deb_better, deb_order
from balancing_ros.optimizers.nsga2 import pareto_front
from balancing_ros.optimizers.problem import BudgetExhausted, Problem
from balancing_ros.optimizers.scalarisation import Scalarisation

GENERAL_METHODS = [m for m in METHODS if REGISTRY[m].general]
"""The methods that run on every model (``exact`` takes static counterweight problems only)."""

POPULATION = {"tlbo": 10, "ga": 10, "nsga2": 10, "minmax_ga": 10, "de": 10, "nm": 3, "cg": 3}
EXACT_BUDGET = {"tlbo", "ga", "nsga2", "minmax_ga", "de", "nm"}


def run(method: str, model: BalancingModel | None = None, **kwargs: object) -> object:
    kwargs.setdefault("population_size", POPULATION.get(method, 10))
    return minimize(model or constrained_sphere(), method, **kwargs)


def test_methods_are_registered_in_one_place() -> None:
    assert tuple(REGISTRY) == METHODS
    assert set(METHODS) >= {"tlbo", "nm", "cg", "ga", "nsga2", "de", "minmax_ga"}


@pytest.mark.parametrize("method", GENERAL_METHODS)
def test_odd_budget_is_never_exceeded_and_counted_exactly(method: str) -> None:
    model = constrained_sphere()
    result = run(method, model, seed=3, max_evaluations=301)
    assert result.nfev == model.count
    assert result.nfev <= 301
    if method in EXACT_BUDGET:
        assert result.nfev == 301
    assert result.status == Status.BUDGET
    assert result.history.nfev[-1] == result.nfev


@pytest.mark.parametrize("method", GENERAL_METHODS)
def test_same_seed_same_result_bit_for_bit(method: str) -> None:
    a = run(method, seed=11, max_evaluations=400)
    b = run(method, seed=11, max_evaluations=400)
    c = run(method, seed=12, max_evaluations=400)
    assert np.array_equal(a.x, b.x)
    assert a.fun == b.fun
    assert a.nfev == b.nfev
    for field in ("nfev", "fun", "violation", "mean_fitness"):
        assert np.array_equal(getattr(a.history, field), getattr(b.history, field), equal_nan=True)
    assert not np.array_equal(a.x, c.x)


@pytest.mark.parametrize(
    ("method", "tolerance"),
    [("tlbo", 1e-3), ("de", 0.02), ("ga", 0.02), ("nsga2", 0.05), ("minmax_ga", 0.1),
     ("nm", 1e-3), ("cg", 0.1)],
)  # fmt: skip
def test_methods_find_the_constrained_optimum(method: str, tolerance: float) -> None:
    result = run(method, seed=0, max_evaluations=3000, population_size=20)
    assert result.success
    assert result.violation == 0.0
    assert result.x[0] + result.x[1] >= 1.0
    assert 0.5 <= result.fun <= 0.5 + tolerance


@pytest.mark.parametrize("method", GENERAL_METHODS)
def test_callback_sees_every_generation_and_can_stop_the_run(method: str) -> None:
    seen: list[GenerationInfo] = []

    def callback(info: GenerationInfo) -> bool:
        seen.append(info)
        return info.generation >= 2

    result = run(method, seed=1, max_evaluations=5000, callback=callback)
    first = 1 if method in ("nm", "cg") else 0
    assert [info.generation for info in seen] == list(range(first, 3))
    assert result.status == Status.CALLBACK
    assert result.nit == 2
    assert result.nfev == seen[-1].nfev
    assert result.history.generation.tolist() == list(range(first, 3))
    assert [info.fun for info in seen] == result.history.fun.tolist()
    assert np.all(np.diff([info.nfev for info in seen]) > 0)
    assert seen[-1].x.shape == (3,)
    assert seen[-1].objectives.shape == (1,)


@pytest.mark.parametrize("method", GENERAL_METHODS)
def test_best_fitness_history_never_gets_worse(method: str) -> None:
    result = run(method, seed=5, max_evaluations=800)
    feasible = result.history.violation == 0
    assert np.all(np.diff(result.history.fun[feasible]) <= 0)
    assert result.fun == result.history.fun[-1]


def test_tlbo_generation_costs_two_batches_of_the_population() -> None:
    result = run("tlbo", seed=0, generations=3)
    assert result.history.nfev.tolist() == [10, 30, 50, 70]
    assert result.status == Status.GENERATIONS


def test_tlbo_truncates_the_last_phase_to_the_budget() -> None:
    result = run("tlbo", seed=0, max_evaluations=35)
    assert result.history.nfev.tolist() == [10, 30, 35]
    assert result.nit == 2


def test_tlbo_duplicate_removal_leaves_no_identical_learners() -> None:
    same = np.tile([1.0, 1.0, 1.0], (10, 1))
    kept = run("tlbo", seed=0, generations=1, initial_population=same, shared_random=True)
    redrawn = run(
        "tlbo", seed=0, generations=1, initial_population=same, shared_random=True,
        remove_duplicates=True,
    )  # fmt: skip
    assert len(np.unique(kept.population, axis=0)) < 10
    assert len(np.unique(redrawn.population, axis=0)) == 10
    assert redrawn.nfev > kept.nfev == 30


def test_tlbo_elitism_copies_the_generation_start_elite_over_the_worst() -> None:
    start = np.random.default_rng(4).uniform(-2, 2, size=(10, 3))
    result = run("tlbo", seed=0, generations=1, initial_population=start, elite_size=2)
    f = (start**2).sum(axis=1) + 1e3 * np.maximum(1 - start[:, 0] - start[:, 1], 0)
    elite = start[deb_order(f, np.maximum(1 - start[:, 0] - start[:, 1], 0))[:2]]
    for row in elite:
        assert (result.population == row).all(axis=1).any()


def test_de_generation_is_one_batch_of_the_population() -> None:
    model = constrained_sphere()
    result = run("de", model, seed=0, generations=4)
    assert result.history.nfev.tolist() == [10, 20, 30, 40, 50]
    assert model.count == 50


def test_minmax_ga_sweep_makes_81_runs_within_the_budget() -> None:
    full = run("minmax_ga", seed=0, generations=1, population_size=4, sweep=True)
    assert full.nfev == 81 * 8
    assert full.sweep.shape == (81, 3)
    assert not np.isnan(full.sweep[:, 2]).any()
    assert full.fun == full.sweep[:, 2].min()
    row = full.sweep[np.argmin(full.sweep[:, 2])]
    assert (full.crossover_probability, full.mutation_probability) == (row[0], row[1])
    cut = run("minmax_ga", seed=0, generations=1, population_size=4, sweep=True,
              max_evaluations=101)  # fmt: skip
    assert cut.nfev == 101
    assert np.isnan(cut.sweep[13:, 2]).all() and not np.isnan(cut.sweep[:13, 2]).any()


def test_no_feasible_design_means_no_success() -> None:
    result = run("tlbo", constrained_sphere(always_infeasible=True), seed=0, generations=2)
    assert not result.success
    assert result.violation >= 1.0
    assert "no feasible" in result.message


def test_nsga2_on_two_objectives_returns_a_front_with_picks_and_hypervolume() -> None:
    result = minimize(
        two_objectives(), "nsga2", seed=0, generations=30, population_size=20,
        weights=(0.5, 0.5), ideal=(1.0, 1.0), reference_point=(6.0, 6.0),
        pick_weights=[(1.0, 0.0), (0.5, 0.5), (0.0, 1.0)],
    )  # fmt: skip
    front = result.front
    f = front.objectives
    dominated = (f[:, None, :] <= f[None, :, :]).all(-1) & (f[:, None, :] < f[None, :, :]).any(-1)
    assert not dominated.any()
    assert np.abs(front.x[:, 1]).max() < 0.15
    # exact: (integral over the front of f1 = 1 + x^2, f2 = 1 + (x - 2)^2, 0 <= x <= 2) / 36
    exact = (4 + 64 / 3 - 8 + 5) / 36
    assert 0.95 * exact < front.hypervolume <= exact
    assert front.picks.shape == (3,)
    assert front.x[front.picks[0], 0] == pytest.approx(0.0, abs=0.1)
    assert front.x[front.picks[2], 0] == pytest.approx(2.0, abs=0.1)
    again = pareto_front(front.x, f, front.weights, "weighted_sum", np.ones(2), None)
    assert again.picks.tolist() == front.picks.tolist()
    assert again.hypervolume is None


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"method": "newton"}, "unknown method"),
        ({"generations": 0}, "generations must be >= 1"),
        ({"max_evaluations": 5, "population_size": 10}, "at least population_size"),
        ({"population_size": 1}, "population_size for tlbo must be >= 2"),
        ({"method": "de", "population_size": 4}, "population_size for de must be >= 5"),
        ({"seed": -1}, "seed must be >= 0"),
        ({"seed": True}, "seed must be an integer"),
        ({"max_evaluations": 10.5}, "max_evaluations must be an integer"),
        ({"weights": (1.0,)}, "several objectives"),
        ({"colour": "red"}, "unknown option"),
        ({"bounds": "wrap"}, "bounds must be one of"),
        ({"elite_size": 50}, "elite_size must be below"),
        ({"method": "minmax_ga", "mutation_probability": 1.5}, r"in \[0.0, 1.0\]"),
        ({"method": "de", "strategy": "best3bin"}, "strategy must be one of"),
        ({"method": "nm", "penalty": 0}, "penalty"),
    ],
)
def test_invalid_requests_raise_value_error(kwargs: dict, match: str) -> None:
    kwargs = {"method": "tlbo", **kwargs}
    method = kwargs.pop("method")
    with pytest.raises(ValueError, match=match):
        validate_options(constrained_sphere(), method, **kwargs)
    model = constrained_sphere()
    with pytest.raises(ValueError, match=match):
        minimize(model, method, **{"seed": 0, **kwargs})
    assert model.count == 0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"weights": (0.5, 0.6)}, "sum to 1"),
        ({"weights": (0.5, 0.5, 0.0)}, "2 numbers"),
        ({"criterion": "sum"}, "unknown criterion"),
        ({"ideal": "table1"}, "published ideal of puma560"),
        ({"ideal": (1.0, -1.0)}, "> 0"),
        ({"method": "nsga2", "reference_point": (1.0,)}, "reference_point"),
    ],
)
def test_invalid_scalarisation_raises_value_error(kwargs: dict, match: str) -> None:
    kwargs = {"method": "tlbo", **kwargs}
    method = kwargs.pop("method")
    with pytest.raises(ValueError, match=match):
        validate_options(two_objectives(), method, **kwargs)


def test_validate_options_fills_the_defaults() -> None:
    settings = validate_options(constrained_sphere(), "tlbo")
    assert (settings.population_size, settings.generations, settings.max_evaluations) == (
        50, 100, None,
    )  # fmt: skip
    assert settings.options["bounds"] == "clip"
    assert validate_options(constrained_sphere(), "de").population_size == 45
    assert validate_options(constrained_sphere(), "tlbo", max_evaluations=500).generations is None


def test_problem_truncates_or_refuses_a_batch_beyond_the_budget() -> None:
    problem = Problem(constrained_sphere(), Scalarisation(objective_index=0), max_evaluations=5)
    X = np.zeros((3, 3))
    assert len(problem.evaluate(X)) == 3
    with pytest.raises(BudgetExhausted):
        problem.evaluate(X)
    assert len(problem.evaluate(X, partial=True)) == 2
    assert problem.exhausted
    with pytest.raises(BudgetExhausted):
        problem.evaluate(X[:1], partial=True)
    assert problem.nfev == 5


def test_problem_marks_non_finite_results_infeasible_and_keeps_the_best() -> None:
    problem = Problem(constrained_sphere(), lambda F: np.where(F[:, 0] > 3, np.nan, F[:, 0]))
    batch = problem.evaluate(np.array([[1.0, 1.0, 1.0], [2.0, 2.0, 2.0], [0.6, 0.6, 0.0]]))
    assert batch.fitness[1] == np.inf and batch.violation[1] == np.inf
    assert problem.best_fitness == pytest.approx(0.72)
    problem.evaluate(np.array([[0.5, 0.5, 0.0], [0.0, 0.0, 0.0]]))
    assert problem.best_fitness == pytest.approx(0.5)
    assert problem.best_x.tolist() == [0.5, 0.5, 0.0]


def test_debs_rules_by_hand() -> None:
    f = np.array([3.0, 1.0, 0.5, 0.1, 2.0])
    v = np.array([0.0, 0.0, 2.0, 1.0, 0.0])
    assert deb_order(f, v).tolist() == [1, 4, 0, 3, 2]
    assert deb_best(f, v) == 1
    assert deb_better(f, v, np.roll(f, 1), np.roll(v, 1)).tolist() == [
        False, True, False, True, True,
    ]  # fmt: skip
    assert not deb_better(1.0, 0.0, 1.0, 0.0)
