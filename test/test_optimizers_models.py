"""Every method through the common interface on both real models: budget, seeds, result shape."""

from __future__ import annotations

import numpy as np
import pytest

from balancing_ros.models import get_model
from balancing_ros.optimizers import METHODS, REGISTRY, minimize
from balancing_ros.optimizers.minmax import TABLE1_IDEAL, ga_criterion, weighted_minmax
from balancing_ros.optimizers.nsga2 import REFERENCE_POINTS, table1_weights

GENERAL_METHODS = [m for m in METHODS if REGISTRY[m].general]
"""The methods that run on every model (``exact`` takes static counterweight problems only)."""

BUDGET = 251
POPULATION = {"nm": 2, "cg": 2}


@pytest.fixture(scope="module")
def apr20() -> object:
    return get_model("apr20", case=1)


@pytest.fixture(scope="module")
def puma560() -> object:
    return get_model("puma560")


def run(model: object, method: str, seed: int, **kwargs: object) -> object:
    kwargs.setdefault("population_size", POPULATION.get(method, 20))
    return minimize(model, method, seed=seed, max_evaluations=BUDGET, **kwargs)


@pytest.mark.parametrize("method", GENERAL_METHODS)
def test_every_method_runs_on_apr20_within_budget_and_reproducibly(apr20, method: str) -> None:
    a = run(apr20, method, seed=7)
    b = run(apr20, method, seed=7)
    assert 0 < a.nfev <= BUDGET
    assert np.array_equal(a.x, b.x) and a.fun == b.fun and a.nfev == b.nfev
    assert a.x.shape == (12,) and a.objectives.shape == (1,)
    assert a.fun == a.objectives[0]
    evaluation = apr20.evaluate(a.x)
    assert evaluation.objectives[0, 0] == a.fun
    assert evaluation.violations[0] == a.violation
    assert np.all(a.x >= apr20.lower_bounds) and np.all(a.x <= apr20.upper_bounds)


@pytest.mark.parametrize("method", GENERAL_METHODS)
def test_every_method_runs_on_puma560_within_budget_and_reproducibly(puma560, method: str) -> None:
    weights = (0.1, 0.1, 0.4, 0.4)
    a = run(puma560, method, seed=7, weights=weights)
    b = run(puma560, method, seed=7, weights=weights)
    assert 0 < a.nfev <= BUDGET
    assert np.array_equal(a.x, b.x) and a.fun == b.fun
    assert a.x.shape == (4,) and a.objectives.shape == (4,)
    assert a.fun == pytest.approx(ga_criterion(a.objectives, np.array(weights), TABLE1_IDEAL))
    assert a.ideal.tolist() == TABLE1_IDEAL.tolist() and a.ideal_nfev == 0
    assert a.success


def test_true_minmax_criterion_is_selectable(puma560) -> None:
    weights = np.array([0.25, 0.25, 0.25, 0.25])
    result = run(puma560, "tlbo", seed=1, weights=weights, criterion="minmax")
    assert result.criterion == "minmax"
    assert result.fun == pytest.approx(weighted_minmax(result.objectives, weights, TABLE1_IDEAL))


def test_nsga2_on_puma560_returns_the_front_its_hypervolume_and_table1_picks(puma560) -> None:
    result = minimize(puma560, "nsga2", seed=0, generations=15, population_size=40)
    front = result.front
    assert front.x.shape[1] == 4 and front.objectives.shape == (len(front.x), 4)
    assert front.reference_point.tolist() == REFERENCE_POINTS["puma560"].tolist()
    assert 0.0 < front.hypervolume < 1.0
    assert front.weights.shape == (15, 4)
    assert front.weights.tolist() == table1_weights().tolist()
    values = np.array([ga_criterion(front.objectives, w, TABLE1_IDEAL) for w in front.weights])
    assert front.picks.tolist() == values.argmin(axis=1).tolist()
    assert front.pick_values == pytest.approx(values.min(axis=1))
    assert np.all(puma560.evaluate(front.x).objectives == front.objectives)


def test_ideal_computed_on_the_model_beats_table1_where_the_physics_allows(puma560) -> None:
    result = minimize(
        puma560, "tlbo", seed=0, max_evaluations=100, population_size=20, ideal="model"
    )
    assert result.ideal_nfev == 16000
    assert result.nfev == 100
    assert result.ideal[1] < TABLE1_IDEAL[1] - 2.0  # f2 below the printed 29.59 N m
    again = minimize(
        puma560, "tlbo", seed=0, max_evaluations=100, population_size=20, ideal="model"
    )
    assert again.ideal_nfev == 0 and again.ideal.tolist() == result.ideal.tolist()
