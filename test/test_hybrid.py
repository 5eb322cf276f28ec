"""The hybrid method: budget, reproducibility, batched polishes, what it reaches on both models."""

from __future__ import annotations

import numpy as np
import pytest

from balancing_dev.wrapped import Wrapped
from balancing_ros.models import get_model
from balancing_ros.models.base import BalancingModel, Evaluation
from balancing_ros.optimizers import METHODS, GenerationInfo, Status, minimize, validate_options


class Counting(Wrapped):
    """Wraps a model and counts the designs it evaluates (with or without loads)."""

    def __init__(self, model: BalancingModel) -> None:
        super().__init__(model)
        self.count = 0
        self.calls = 0

    def _evaluate(self, designs: np.ndarray, return_loads: bool) -> Evaluation:
        self.count += len(designs)
        self.calls += 1
        return self.inner.evaluate(designs, return_loads=return_loads)


@pytest.fixture(scope="module")
def apr20() -> BalancingModel:
    return get_model("apr20", case=1)


@pytest.fixture(scope="module")
def puma560() -> BalancingModel:
    return get_model("puma560")


def test_hybrid_is_registered() -> None:
    assert "hybrid" in METHODS


@pytest.mark.parametrize("budget", [51, 333, 1001, 2999])
def test_odd_budgets_are_used_exactly_and_every_design_is_evaluated_once(apr20, budget) -> None:
    model = Counting(apr20)
    result = minimize(model, "hybrid", seed=3, max_evaluations=budget)
    assert result.nfev == budget == model.count
    assert result.history.nfev[-1] == budget
    assert np.all(np.diff(result.history.nfev) > 0)
    assert result.status == Status.BUDGET


def test_budget_from_generations_matches_tlbo(apr20) -> None:
    model = Counting(apr20)
    result = minimize(model, "hybrid", seed=0, generations=10, population_size=20)
    assert result.nfev == model.count == 21 * 20


def test_same_seed_same_result_bit_for_bit(apr20) -> None:
    a = minimize(apr20, "hybrid", seed=11, max_evaluations=1500)
    b = minimize(apr20, "hybrid", seed=11, max_evaluations=1500)
    c = minimize(apr20, "hybrid", seed=12, max_evaluations=1500)
    assert np.array_equal(a.x, b.x) and a.fun == b.fun and a.nfev == b.nfev
    assert np.array_equal(a.history.fun, b.history.fun)
    assert np.array_equal(a.history.nfev, b.history.nfev)
    assert not np.array_equal(a.x, c.x)


def test_trf_polish_evaluates_the_point_and_its_jacobian_as_one_batch(apr20) -> None:
    model = Counting(apr20)
    options = {"polish": "least_squares", "global_fraction": 0.3}
    result = minimize(model, "hybrid", seed=0, max_evaluations=2000, **options)
    polish = result.history.nfev[result.history.nfev > result.global_nfev]
    batches = np.diff(np.concatenate([[result.global_nfev], polish]))
    m = apr20.n_variables
    assert set(batches[:-1].tolist()) == {m + 1}
    assert 1 <= batches[-1] <= m + 1
    tlbo_calls = 1 + 2 * (result.global_nfev - 50) // 100
    assert model.calls - tlbo_calls == len(polish)


def test_marquardt_polish_batches_start_jacobians_and_three_candidates(apr20) -> None:
    model = Counting(apr20)
    result = minimize(model, "hybrid", seed=0, max_evaluations=2000)
    assert result.global_nfev == 50  # default: the first class only, no TLBO generation
    polish = result.history.nfev[result.history.nfev > result.global_nfev]
    batches = np.diff(np.concatenate([[result.global_nfev], polish]))
    m = apr20.n_variables
    assert set(batches[:-1].tolist()) <= {1, 3, m, m + 1}  # m + 1: a restoring segment
    assert batches[0] == 1 and batches[1] == m and batches[2] == 3
    assert model.calls - 1 == len(polish)


@pytest.mark.parametrize("case", [1, 2, 3])
def test_exact_balance_within_a_few_thousand_evaluations(case) -> None:
    """A feasible fav below 1e-6 N long before the budget (median about 400 evaluations)."""
    model = get_model("apr20", case=case)
    result = minimize(model, "hybrid", seed=case, max_evaluations=10_000)
    h = result.history
    reached = h.nfev[(h.violation <= 0.0) & (h.fun < 1e-6)]
    assert len(reached) and reached[0] <= 3000
    assert result.success and result.fun < 1e-11


@pytest.mark.parametrize("seed", [0, 1])
def test_apr20_case1_reaches_below_a_hundredth_of_a_newton(apr20, seed) -> None:
    result = minimize(apr20, "hybrid", seed=seed, max_evaluations=10_000)
    assert result.nfev <= 10_000
    assert result.violation == 0.0 and result.success
    assert result.fun < 0.01
    evaluation = apr20.evaluate(result.x)
    assert evaluation.objectives[0, 0] == result.fun and evaluation.violations[0] == 0.0


def test_callback_stops_the_polish(apr20) -> None:
    seen: list[GenerationInfo] = []

    def callback(info: GenerationInfo) -> bool:
        seen.append(info)
        return info.nfev > 1600

    result = minimize(apr20, "hybrid", seed=2, max_evaluations=5000, callback=callback)
    assert result.status == Status.CALLBACK
    assert result.nfev == seen[-1].nfev <= 1600 + apr20.n_variables + 1
    assert [info.generation for info in seen] == list(range(len(seen)))


def test_runs_on_puma560_and_polishes_the_global_phase(puma560) -> None:
    weights = (0.25, 0.25, 0.25, 0.25)
    result = minimize(puma560, "hybrid", seed=0, max_evaluations=1201, weights=weights)
    tlbo = minimize(puma560, "tlbo", seed=0, max_evaluations=1201, weights=weights)
    assert result.nfev <= 1201 and result.success
    assert result.x.shape == (4,) and result.objectives.shape == (4,)
    assert result.fun <= result.history.fun[result.history.nfev <= result.global_nfev][-1]
    assert result.fun < tlbo.fun


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"global_fraction": 1.5}, "global_fraction"),
        ({"polish": "bfgs"}, "polish"),
        ({"polish_iterations": 0}, "polish_iterations"),
        ({"fd_step": 0.0}, "fd_step"),
    ],
)
def test_bad_options_are_refused(apr20, options, message) -> None:
    with pytest.raises(ValueError, match=message):
        validate_options(apr20, "hybrid", **options)


def test_least_squares_polish_needs_one_objective_with_loads(puma560) -> None:
    with pytest.raises(ValueError, match="least_squares"):
        validate_options(puma560, "hybrid", polish="least_squares")
