"""``exact``: the linear programme of static counterweight balancing against brute force and the
heuristics, its refusals, mass caps, and the lower bounds of every run (no ROS)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from balancing_dev.urdf_models import puma_settings, ur5_model
from balancing_ros.models import get_model
from balancing_ros.models.urdf import Counterweight
from balancing_ros.optimizers import minimize, minimize_objective
from balancing_ros.optimizers import relaxation as conic
from balancing_ros.optimizers.counterweight_lp import Fitness, solve
from balancing_ros.optimizers.exact import NotExact
from balancing_ros.optimizers.minmax import weighted_minmax
from balancing_ros.service.model_service import ModelSettings
from balancing_ros.service.refusals import ErrorCode
from balancing_ros.service.run_bounds import run_bound
from balancing_ros.service.runs import RunConfig, check_config, execute_run

WEIGHTS = np.array([0.5, 0.5])


@pytest.fixture(scope="module")
def ur5():
    """UR5 at 15 degrees with a 5 kg payload: both torques stay above 0 at the optimum."""
    return ur5_model()


@pytest.fixture(scope="module")
def optimum(ur5):
    """The exact weighted min-max with the exact ideal (each torque's own minimum)."""
    return minimize(ur5, "exact", seed=0, weights=WEIGHTS, criterion="minmax")


def test_the_optimum_is_proven_by_the_programme(ur5, optimum) -> None:
    assert optimum.success and optimum.nfev == 1 and optimum.lp_optimal
    assert "Optimal" in optimum.lp_status
    assert optimum.bound.source == "lp"
    scale = ur5.evaluate(np.zeros(4)).objectives.max()
    # the design's fitness in the model equals the dual bound: nothing can be lower
    assert optimum.fun == pytest.approx(optimum.lp_dual_bound, abs=1e-9 * scale)
    assert optimum.bound.value <= optimum.fun + 1e-12
    assert optimum.fun > 0.05  # a problem where the two torques compete
    np.testing.assert_allclose(ur5.evaluate(optimum.x).objectives[0], optimum.objectives)
    for i in range(2):  # the exact ideal: each torque's own minimum, reached by a design
        alone = minimize_objective(ur5, i, "exact", seed=0)
        assert alone.fun == pytest.approx(optimum.ideal[i], rel=1e-12)
        assert alone.fun <= optimum.objectives[i] + 1e-9


def test_dense_brute_force_over_positions_and_masses_finds_nothing_better(ur5, optimum) -> None:
    lower, upper = ur5.lower_bounds, ur5.upper_bounds
    best, centre, span = np.inf, (lower + upper) / 2, upper - lower
    for _ in range(3):  # a 17^4 grid over the box, then twice over the best cell's neighbours
        axes = [np.linspace(max(lo, c - h / 2), min(hi, c + h / 2), 17)
                for lo, hi, c, h in zip(lower, upper, centre, span, strict=True)]  # fmt: skip
        designs = np.array(list(itertools.product(*axes)))
        values = weighted_minmax(ur5.evaluate(designs).objectives, WEIGHTS, optimum.ideal)
        if values.min() < best:
            best, centre = float(values.min()), designs[values.argmin()]
        span = span / 8
    tolerance = 1e-9 * ur5.evaluate(np.zeros(4)).objectives.max()
    assert best >= optimum.bound.value - tolerance
    assert best <= optimum.fun * 1.02  # the search comes close: the bound is not vacuous


def test_one_counterweight_brute_force_on_a_fine_grid(ur5) -> None:
    model = ur5_model(
        counterweights=[
            Counterweight("upper_arm_link", (0, 0, 0), (0, 0, -1), (0.0, 0.3), (0.0, 30.0), "ua")
        ]
    )
    ideal = np.array([1.0, 1.0])
    exact = minimize(model, "exact", seed=0, weights=WEIGHTS, criterion="minmax", ideal=ideal)
    s, m = np.meshgrid(np.linspace(0, 0.3, 301), np.linspace(0, 30, 301))
    designs = np.stack([s.ravel(), m.ravel()], axis=1)
    values = weighted_minmax(model.evaluate(designs).objectives, WEIGHTS, ideal)
    assert values.min() >= exact.bound.value - 1e-9
    assert values.min() <= exact.fun * 1.01
    assert exact.fun == pytest.approx(exact.bound.value, rel=1e-9)


@pytest.mark.parametrize(
    ("method", "budget"), [("hybrid", 100_000), ("tlbo", 100_000), ("pareto", 10_000)]
)
def test_heuristics_find_nothing_better(ur5, optimum, method, budget) -> None:
    """hybrid and tlbo at 100,000 evaluations; pareto, whose archive of every non-dominated
    design makes 100,000 evaluations take minutes, at 10,000 (its whole archive checked)."""
    result = minimize(
        ur5, method, seed=1, max_evaluations=budget, weights=WEIGHTS, criterion="minmax",
        ideal=optimum.ideal,
    )  # fmt: skip
    found = [result.fun]
    if result.get("front") is not None:
        found.append(float(weighted_minmax(result.front.objectives, WEIGHTS, optimum.ideal).min()))
    tolerance = 1e-9 * ur5.evaluate(np.zeros(4)).objectives.max()
    assert min(found) >= optimum.bound.value - tolerance
    assert result.nfev <= budget


def test_a_mass_cap_binds_and_raises_the_optimum(ur5, optimum) -> None:
    used = optimum.x[2:].sum()
    capped = minimize(
        ur5, "exact", seed=0, weights=WEIGHTS, criterion="minmax", ideal=optimum.ideal,
        max_added_mass=used / 2,
    )  # fmt: skip
    assert capped.x[2:].sum() <= used / 2 + 1e-9
    assert capped.fun > optimum.fun
    assert capped.fun == pytest.approx(capped.bound.value, rel=1e-9)
    loose = minimize(
        ur5, "exact", seed=0, weights=WEIGHTS, criterion="minmax", ideal=optimum.ideal,
        max_added_mass=1e3,
    )  # fmt: skip
    assert loose.fun == pytest.approx(optimum.fun, rel=1e-9)
    with pytest.raises(NotExact, match="no design"):
        minimize(ur5_model(counterweights=[
            Counterweight("upper_arm_link", (0, 0, 0), (0, 0, -1), (0.0, 0.3), (5.0, 30.0), "ua"),
        ]), "exact", seed=0, weights=WEIGHTS, criterion="minmax", ideal=[1.0, 1.0],
            max_added_mass=1.0)  # fmt: skip


@pytest.mark.parametrize(
    ("model", "options", "fragment"),
    [
        (lambda: ur5_model(max_speed=[1.0, 1.0], max_acceleration=[1.0, 1.0]), {}, "static"),
        (lambda: ur5_model(reaction_forces=True), {}, "reaction-force"),
        (lambda: ur5_model(), {"criterion": "weighted_sum"}, "minmax"),
        (lambda: ur5_model(), {"ideal": [100.0, 100.0]}, "above its exact minimum"),
        (lambda: get_model("puma560"), {}, "speed profile"),
        (lambda: get_model("apr20", case=1), {}, "counterweight basis"),
    ],
)
def test_problems_it_cannot_solve_exactly_are_refused_with_the_reason(
    model, options, fragment
) -> None:
    built = model()
    if built.n_objectives > 1:
        options = {"criterion": "minmax", **options}
    with pytest.raises(NotExact, match=fragment) as refusal:
        minimize(built, "exact", seed=0, **options)
    assert refusal.value.code == ErrorCode.INVALID_REQUEST
    assert isinstance(refusal.value, ValueError)


def test_a_model_with_springs_is_refused() -> None:
    model = ur5_model()
    model.springs = ("a spring",)  # type: ignore[attr-defined]
    with pytest.raises(NotExact, match="springs"):
        minimize(model, "exact", seed=0, criterion="minmax")


def test_a_dynamic_run_is_refused_before_it_starts() -> None:
    config = RunConfig(model="puma560", algorithm="exact", criterion="minmax", generations=1)
    with pytest.raises(NotExact, match="speed profile") as refusal:
        check_config(config, ModelSettings())
    assert refusal.value.code == ErrorCode.INVALID_REQUEST


# --- lower bounds of every run -----------------------------------------------------------------


def test_a_static_run_of_any_method_gets_the_programme_optimum_as_its_bound(ur5, optimum) -> None:
    config = RunConfig(
        model="urdf", algorithm="tlbo", max_evaluations=2000, weights=(0.5, 0.5),
        criterion="minmax", options={"ideal": optimum.ideal.tolist()},
    )  # fmt: skip
    bound = run_bound(ur5, config)
    assert bound is not None and bound.source == "lp"
    assert bound.value == pytest.approx(optimum.fun, rel=1e-9)
    outcome = execute_run(config, ur5, seed=1, run_id="r", bound=bound)
    summary = outcome.summary()
    assert summary["lower_bound_source"] == "lp"
    assert summary["lower_bound"] <= summary["best_fitness"] + 1e-12
    assert 0 <= summary["gap"] < 1


def test_apr20_runs_are_bounded_by_zero() -> None:
    config = RunConfig(model="apr20", algorithm="tlbo")
    bound = run_bound(check_config(config, ModelSettings()), config)
    assert bound is not None and (bound.value, bound.source) == (0.0, "zero")


@pytest.mark.parametrize("criterion", ["weighted_sum", "minmax"])
def test_the_relaxation_bounds_dynamic_runs_from_below(criterion) -> None:
    config = RunConfig(
        model="puma560", algorithm="hybrid", max_evaluations=3000, criterion=criterion,
        weights=(0.4, 0.4, 0.1, 0.1),
    )  # fmt: skip
    model = check_config(config, ModelSettings())
    bound = run_bound(model, config)
    assert bound is not None and bound.source == "relaxation"
    outcome = execute_run(config, model, seed=0, run_id="r", bound=bound)
    assert outcome.result.fun >= bound.value - 1e-9
    designs = np.random.default_rng(0).uniform(model.lower_bounds, model.upper_bounds, (500, 4))
    ideal = outcome.result.ideal
    weights = np.array(config.weights)
    fitness = np.abs(model.evaluate(designs).objectives - ideal) / ideal * weights
    values = fitness.max(axis=1) if criterion == "minmax" else fitness.sum(axis=1)
    assert values.min() >= bound.value - 1e-9


def test_on_a_static_problem_the_relaxation_is_the_programme(ur5, optimum) -> None:
    basis = ur5.counterweight_basis()
    fitness = Fitness(criterion="minmax", weights=WEIGHTS, ideal=optimum.ideal)
    relaxed, exact = conic.solve(basis, fitness).bound, solve(basis, fitness).value
    assert exact * (1 - 1e-5) <= relaxed <= exact  # its margin below the solver's objective


def test_the_urdf_and_the_builtin_arm_have_the_same_basis_loads() -> None:
    urdf = get_model("urdf", **puma_settings(20.0))
    builtin = get_model("puma560", step_deg=20.0)
    designs = np.random.default_rng(4).uniform(builtin.lower_bounds, builtin.upper_bounds, (6, 4))
    for model in (urdf, builtin):
        basis = model.counterweight_basis()
        assert basis.complete and not basis.static
        values = np.array([basis.objectives(z).max(axis=0) for z in basis.quantities(designs)])
        np.testing.assert_allclose(values, model.evaluate(designs).objectives, rtol=1e-12)


def test_a_dynamic_urdf_run_gets_the_relaxation_of_the_builtin_arm() -> None:
    urdf = get_model("urdf", **puma_settings(20.0))
    builtin = get_model("puma560", step_deg=20.0)
    config = RunConfig(model="urdf", algorithm="tlbo", weights=(0.25,) * 4, criterion="minmax",
                       options={"ideal": [92.03, 29.59, 374.8, 195.19]})  # fmt: skip
    same = RunConfig(model="puma560", algorithm="tlbo", weights=(0.25,) * 4, criterion="minmax",
                     options={"ideal": [92.03, 29.59, 374.8, 195.19]})  # fmt: skip
    ours, theirs = run_bound(urdf, config), run_bound(builtin, same)
    assert ours is not None and theirs is not None and ours.source == "relaxation"
    assert ours.value == pytest.approx(theirs.value, rel=1e-5)
    assert ours.value > 0


def test_the_memory_estimate_bounds_what_an_exact_run_allocates() -> None:
    import threading
    import tracemalloc

    from balancing_ros.optimizers import validate_options
    from balancing_ros.optimizers.memory import estimate_for
    from balancing_ros.service.interruptible import InterruptibleModel

    model = ur5_model(step_deg=5.0)
    options = {"weights": WEIGHTS, "criterion": "minmax", "ideal": [1e-3, 1e-3]}
    estimate = estimate_for(validate_options(model, "exact", **options), model)
    guarded = InterruptibleModel(model, threading.Event())
    tracemalloc.start()
    try:
        minimize(guarded, "exact", seed=0, **options)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak <= estimate.need, (peak, estimate.parts)
