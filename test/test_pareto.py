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
from balancing_ros.optimizers.pymoo_run import BoundarySnap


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
    assert len(front.x) > 100  # more than one population
    again = minimize(puma560, "pareto", seed=4, max_evaluations=1500)
    assert np.array_equal(again.front.objectives, front.objectives)


def test_pareto_front_beats_the_nsga2_population_front_at_the_same_budget(puma560) -> None:
    nsga2 = minimize(puma560, "nsga2", seed=1, max_evaluations=3000, population_size=50)
    pareto = minimize(puma560, "pareto", seed=1, max_evaluations=3000)
    assert pareto.nfev == nsga2.nfev == 3000
    assert pareto.front.hypervolume > nsga2.front.hypervolume


class _Box:
    xl = np.array([0.0, -2.0, 5.0])
    xu = np.array([1.0, 2.0, 5.0])  # a variable of zero range is left alone


def test_boundary_snap_moves_only_variables_near_a_bound_with_the_given_probability() -> None:
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(0, 1, 4000), rng.uniform(-2, 2, 4000), np.full(4000, 5.0)])
    Y = BoundarySnap(0.1, 0.25)._do(_Box, X.copy(), random_state=np.random.default_rng(1))
    moved = Y != X
    near = np.column_stack([(X[:, 0] < 0.1) | (X[:, 0] > 0.9),
                            (X[:, 1] < -1.6) | (X[:, 1] > 1.6), np.zeros(4000, bool)])  # fmt: skip
    assert not (moved & ~near).any()
    assert np.isin(Y[moved[:, 0], 0], [0.0, 1.0]).all()
    assert np.isin(Y[moved[:, 1], 1], [-2.0, 2.0]).all()
    lower = moved[:, 1] & (X[:, 1] < 0)
    assert (Y[lower, 1] == -2.0).all() and (Y[moved[:, 1] & ~lower, 1] == 2.0).all()
    assert moved[near].mean() == pytest.approx(0.25, abs=0.05)
    again = BoundarySnap(0.1, 0.25)._do(_Box, X.copy(), random_state=np.random.default_rng(1))
    assert np.array_equal(again, Y)
    assert np.array_equal(BoundarySnap(0.1, 0.0)._do(_Box, X, random_state=rng), X)


def test_pareto_front_reaches_the_bounds_the_repair_snaps_to(puma560) -> None:
    def share_on_a_bound(**options: float) -> float:
        x = minimize(puma560, "pareto", seed=2, max_evaluations=2000, **options).front.x
        return ((x == puma560.lower_bounds) | (x == puma560.upper_bounds)).any(axis=1).mean()

    assert share_on_a_bound() > 0.5
    assert share_on_a_bound(snap_probability=0.0) < 0.05


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"snap_distance": 0.6}, r"snap_distance must be in \[0.0, 0.5\]"),
        ({"snap_distance": "near"}, "snap_distance must be a number"),
        ({"snap_probability": -0.1}, r"snap_probability must be in \[0.0, 1.0\]"),
        ({"snap_probability": True}, "snap_probability must be a number"),
    ],
)
def test_pareto_refuses_bad_repair_options(puma560, options: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        minimize(puma560, "pareto", seed=0, max_evaluations=200, **options)


def test_pareto_on_one_objective_is_nsga2_without_a_front() -> None:
    model = get_model("apr20", case=1)
    result = minimize(model, "pareto", seed=0, max_evaluations=300)
    assert result.front is None and result.nfev == 300 and np.isfinite(result.fun)


def test_problem_archive_is_off_unless_set(puma560) -> None:
    problem = Problem(puma560, Scalarisation(objective_index=0), max_evaluations=10)
    problem.evaluate(np.full((3, 4), 0.1))
    assert problem.archive is None


@pytest.mark.parametrize("method", ["pareto", "nsga2"])
def test_the_front_of_torque_against_added_mass_of_a_ur5(method: str) -> None:
    from balancing_dev.urdf_models import ur5_model

    model = ur5_model(objectives=["torque", "added_mass"], step_deg=30.0)
    result = minimize(model, method, seed=0, max_evaluations=2000)
    assert result.ideal[2] == 0.0  # no counterweight: the added mass's own minimum
    front = result.front
    assert len(front.x) >= 20
    f = front.objectives
    assert np.all(np.isfinite(f))
    assert len(brute_front(f)) == len(f)  # no member dominates another
    again = model.evaluate(front.x)
    assert np.array_equal(again.objectives, f) and np.all(again.violations == 0)
    assert f[:, 2] == pytest.approx(front.x[:, 2:].sum(axis=1))  # the counterweights' masses
    low, high = f[:, 2].min(), f[:, 2].max()
    assert low < 1.0 and high > 30.0  # from almost nothing to most of the 40 kg allowed
    light, heavy = f[f[:, 2].argmin()], f[f[:, 2].argmax()]
    assert heavy[0] < 0.5 * light[0]  # the mass buys torque
    assert np.isfinite(result.fun) and len(front.picks) == 1
