"""Every method's memory estimate: an upper bound of what its runs allocate, and a run above the
memory available refused before it starts (no ROS)."""

from __future__ import annotations

import threading
import tracemalloc

import pytest

from balancing_ros.models import get_model
from balancing_ros.optimizers import METHODS, REGISTRY, minimize, validate_options
from balancing_ros.optimizers.memory import (
    RunTooLarge,
    available_memory,
    estimate_for,
    estimate_run_memory,
)
from balancing_ros.service.interruptible import InterruptibleModel
from balancing_ros.service.model_service import ModelSettings
from balancing_ros.service.refusals import ErrorCode, Refused
from balancing_ros.service.runs import RunConfig, check_config

GENERAL_METHODS = [m for m in METHODS if REGISTRY[m].general]
"""The methods that run on every model (``exact`` takes static counterweight problems only)."""

MODEL_CASES = [("apr20", 1), ("puma560", 0)]
"""A one-objective model with 4 points and a four-objective one with 3360 points."""


@pytest.fixture(scope="module")
def models() -> dict[str, object]:
    return {"apr20": get_model("apr20", case=1), "puma560": get_model("puma560")}


def refused_population(method: str, model: object) -> int:
    """The smallest power of two whose estimate exceeds the memory available."""
    available = available_memory()
    assert available is not None, "this machine reports no available memory"
    population = 1024
    while True:
        estimate = estimate_run_memory(
            method,
            population,
            model.n_variables,  # type: ignore[attr-defined]
            model.n_objectives,  # type: ignore[attr-defined]
            model.n_points,  # type: ignore[attr-defined]
            n_loads=len(model.load_names),  # type: ignore[attr-defined]
            generations=1,
        )
        if estimate.need > available:
            return population
        population *= 2


def test_every_method_declares_what_it_allocates() -> None:
    assert [m for m in METHODS if REGISTRY[m].memory is None] == []


@pytest.mark.parametrize("method", GENERAL_METHODS)
@pytest.mark.parametrize("model_name", [name for name, _ in MODEL_CASES])
def test_a_run_above_the_memory_available_is_refused_before_it_allocates(
    method: str, model_name: str, models: dict[str, object]
) -> None:
    population = refused_population(method, models[model_name])
    config = RunConfig(
        model=model_name, case_id=dict(MODEL_CASES)[model_name], algorithm=method,
        population_size=population, generations=1,
    )  # fmt: skip
    tracemalloc.start()
    try:
        with pytest.raises(RunTooLarge) as refusal:
            check_config(config, ModelSettings())
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert isinstance(refusal.value, Refused) and isinstance(refusal.value, ValueError)
    assert refusal.value.code == ErrorCode.TOO_LARGE
    assert f"population {population}," in str(refusal.value)
    assert "GiB available" in str(refusal.value)
    assert peak < 64 * 2**20  # the model is built, the population is not


def test_pareto_at_a_million_designs_is_refused_with_its_front_and_distances() -> None:
    config = RunConfig(model="puma560", case_id=0, algorithm="pareto", population_size=10**6)
    with pytest.raises(RunTooLarge, match=r"population 1000000, .*pairwise distances") as refusal:
        check_config(config, ModelSettings())
    assert refusal.value.code == ErrorCode.TOO_LARGE
    model = get_model("puma560")
    parts = estimate_for(validate_options(model, "pareto", population_size=10**6), model).parts
    assert parts["archive"] > 0 and parts["front picks"] > 0


@pytest.mark.parametrize("method", GENERAL_METHODS)
@pytest.mark.parametrize(("model_name", "population"), [("apr20", 600), ("puma560", 150)])
def test_the_estimate_bounds_what_a_small_run_allocates(
    method: str, model_name: str, population: int, models: dict[str, object]
) -> None:
    model = models[model_name]
    options = {"ideal": "table1"} if model.n_objectives > 1 else {}  # type: ignore[attr-defined]
    budget = {"population_size": population, "max_evaluations": 3 * population, **options}
    settings = validate_options(model, method, seed=3, **budget)  # type: ignore[arg-type]
    estimate = estimate_for(settings, model)  # type: ignore[arg-type]
    guarded = InterruptibleModel(model, threading.Event())  # type: ignore[arg-type]
    # a first run loads what the method imports on first use (scipy's DE: scipy.stats), once
    # per process, whatever ran before: not the run's memory
    minimize(guarded, method, seed=3, **{**budget, "max_evaluations": 2 * population})
    tracemalloc.start()
    try:
        result = minimize(guarded, method, seed=3, **budget)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert result.nfev > population  # the run went past its first population
    assert peak <= estimate.need, (
        f"{method} allocated {peak} bytes, estimated {estimate.need}: {estimate.parts}"
    )
