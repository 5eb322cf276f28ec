"""The Pareto archive and the ``pareto`` method (NSGA-II keeping every non-dominated design)."""

from __future__ import annotations

import numpy as np
import pytest
from pymoo.util.nds.non_dominated_sorting import find_non_dominated

from balancing_ros.models import get_model
from balancing_ros.optimizers import minimize
from balancing_ros.optimizers.archive import ParetoArchive
from balancing_ros.optimizers.nsga2 import REFERENCE_POINTS, hypervolume
from balancing_ros.optimizers.problem import Problem, Scalarisation


def brute_front(f: np.ndarray) -> np.ndarray:
    """Indices of the rows of f (n, k) no other row dominates, by comparing all pairs."""
    le = (f[:, None, :] <= f[None, :, :]).all(axis=2)
    lt = (f[:, None, :] < f[None, :, :]).any(axis=2)
    dominated = (le & lt).any(axis=0)
    return np.flatnonzero(~dominated)


def test_archive_merged_batch_by_batch_equals_the_front_of_all_designs() -> None:
    rng = np.random.default_rng(3)
    archive = ParetoArchive(2, 3)
    x = rng.uniform(0, 1, (600, 2))
    f = np.round(rng.uniform(0, 1, (600, 3)), 1)  # many ties and duplicates
    v = np.where(rng.uniform(size=600) < 0.2, 0.5, 0.0)
    f[5] = np.nan
    for start in range(0, 600, 37):
        archive.add(x[start : start + 37], f[start : start + 37], v[start : start + 37])
    ok = (v <= 0) & np.isfinite(f).all(axis=1)
    expected = {tuple(row) for row in f[ok][brute_front(f[ok])]}
    assert {tuple(row) for row in archive.objectives} == expected
    assert len(archive) == len(expected)  # one design per distinct objective vector
    for xi, fi in zip(archive.x, archive.objectives, strict=True):
        (i,) = np.flatnonzero((x == xi).all(axis=1))
        assert np.array_equal(f[i], fi) and v[i] == 0.0


def test_archive_ignores_infeasible_batches_and_keeps_its_state() -> None:
    archive = ParetoArchive(1, 2)
    archive.add(np.array([[0.0]]), np.array([[1.0, 1.0]]), np.array([0.0]))
    archive.add(np.array([[1.0]]), np.array([[0.0, 0.0]]), np.array([1.0]))
    assert archive.objectives.tolist() == [[1.0, 1.0]]


@pytest.fixture(scope="module")
def puma560() -> object:
    return get_model("puma560")


def test_pareto_front_is_every_nondominated_design_the_run_evaluated(puma560, monkeypatch) -> None:
    seen: list[np.ndarray] = []
    evaluate = Problem.evaluate

    def recording(self, designs, **kwargs):
        batch = evaluate(self, designs, **kwargs)
        seen.append(batch.objectives)
        return batch

    monkeypatch.setattr(Problem, "evaluate", recording)
    result = minimize(puma560, "pareto", seed=4, max_evaluations=1500)
    monkeypatch.undo()
    f = np.vstack(seen)
    assert len(f) == result.nfev == 1500
    front = result.front
    expected = {tuple(row) for row in f[find_non_dominated(f)]}
    assert {tuple(row) for row in front.objectives} == expected
    np.testing.assert_array_equal(puma560.evaluate(front.x).objectives, front.objectives)
    reference = REFERENCE_POINTS["puma560"]
    assert front.hypervolume == pytest.approx(hypervolume(front.objectives, reference))
    assert len(front.x) > 50  # more than one population
    again = minimize(puma560, "pareto", seed=4, max_evaluations=1500)
    assert np.array_equal(again.front.objectives, front.objectives)


def test_pareto_front_beats_the_nsga2_population_front_at_the_same_budget(puma560) -> None:
    nsga2 = minimize(puma560, "nsga2", seed=1, max_evaluations=3000, population_size=50)
    pareto = minimize(puma560, "pareto", seed=1, max_evaluations=3000)
    assert pareto.nfev == nsga2.nfev == 3000
    assert pareto.front.hypervolume > nsga2.front.hypervolume


def test_pareto_on_one_objective_is_nsga2_without_a_front() -> None:
    model = get_model("apr20", case=1)
    result = minimize(model, "pareto", seed=0, max_evaluations=300)
    assert result.front is None and result.nfev == 300 and np.isfinite(result.fun)


def test_problem_archive_is_off_unless_set(puma560) -> None:
    problem = Problem(puma560, Scalarisation(objective_index=0), max_evaluations=10)
    problem.evaluate(np.full((3, 4), 0.1))
    assert problem.archive is None
