"""Runs stopped between evaluation chunks, failures inside a run, the memory estimate (no ROS)."""

from __future__ import annotations

import re
import threading

import numpy as np
import pytest

from balancing_ros.models import get_model
from balancing_ros.optimizers import METHODS, REGISTRY, minimize
from balancing_ros.optimizers.memory import check_memory, estimate_run_memory, gib
from balancing_ros.service.interruptible import InterruptibleModel, RunInterrupted
from balancing_ros.service.model_service import ModelSettings
from balancing_ros.service.runs import RunConfig, check_config, execute_run

GENERAL_METHODS = [m for m in METHODS if REGISTRY[m].general]
"""The methods that run on every model (``exact`` takes static counterweight problems only)."""


@pytest.mark.parametrize("model", ["apr20", "puma560"])
@pytest.mark.parametrize("method", GENERAL_METHODS)
def test_cancel_ends_every_method_with_the_best_of_its_last_generation(model, method) -> None:
    config = RunConfig(model=model, algorithm=method, population_size=0, generations=1000, seed=1)
    built = check_config(config, ModelSettings())
    cancel = threading.Event()
    seen = []

    def on_generation(info) -> None:
        seen.append(info)
        if info.generation == 2:
            cancel.set()

    outcome = execute_run(
        config, built, seed=1, run_id="r", on_generation=on_generation, cancel=cancel
    )
    assert outcome.status == "cancelled", outcome.message
    assert outcome.result.nit == 2 and seen[-1].generation == 2
    assert outcome.result.fun == seen[-1].fun
    assert outcome.result.nfev == seen[-1].nfev


def record_batches(model) -> list[int]:
    """Make the model record the size of every batch it evaluates."""
    calls: list[int] = []
    inner = model.evaluate_validated

    def evaluate(designs, return_loads=False):
        calls.append(len(designs))
        return inner(designs, return_loads)

    model.evaluate_validated = evaluate
    return calls


def test_chunked_evaluation_equals_one_batch_bit_for_bit() -> None:
    for model in (get_model("apr20", case=2, grid=30), get_model("puma560", step_deg=10.0)):
        designs = np.random.default_rng(3).uniform(
            model.lower_bounds, model.upper_bounds, size=(301, model.n_variables)
        )
        whole = model.evaluate(designs, return_loads=True)
        calls = record_batches(model)
        guarded = InterruptibleModel(model, threading.Event(), chunk_point_evaluations=5000)
        parts = guarded.evaluate(designs, return_loads=True)
        assert calls == [61, 60, 60, 60, 60]
        assert guarded.evaluations == 301
        np.testing.assert_array_equal(parts.objectives, whole.objectives)
        np.testing.assert_array_equal(parts.violations, whole.violations)
        np.testing.assert_array_equal(parts.loads, whole.loads)


def test_a_chunked_population_is_validated_once() -> None:
    model = get_model("apr20", case=2, grid=30)
    validated = []
    inner_validate = model.validate

    def validate(designs):
        validated.append(len(designs))
        return inner_validate(designs)

    model.validate = validate
    guarded = InterruptibleModel(model, threading.Event(), chunk_point_evaluations=5000)
    designs = np.tile((model.lower_bounds + model.upper_bounds) / 2, (301, 1))
    guarded.evaluate(designs)
    assert validated == []  # the wrapper validated the population; its chunks are not checked again


def test_a_cancel_between_chunks_stops_the_evaluation() -> None:
    cancel = threading.Event()
    model = get_model("apr20", case=1, grid=50)
    guarded = InterruptibleModel(model, cancel, chunk_point_evaluations=2500)  # 64 designs

    calls = []
    inner_evaluate = model.evaluate_validated

    def evaluate(designs, return_loads=False):
        calls.append(len(designs))
        if len(calls) == 3:
            cancel.set()
        return inner_evaluate(designs, return_loads)

    model.evaluate_validated = evaluate
    designs = np.tile((model.lower_bounds + model.upper_bounds) / 2, (640, 1))
    with pytest.raises(RunInterrupted, match="cancelled"):
        guarded.evaluate(designs)
    assert calls == [64, 64, 64] and guarded.evaluations == 192


def test_the_same_seed_gives_the_same_result_through_the_wrapper() -> None:
    model = get_model("apr20", case=1)
    plain = minimize(model, "tlbo", seed=5, population_size=20, generations=30)
    guarded = InterruptibleModel(model, threading.Event())
    wrapped = minimize(guarded, "tlbo", seed=5, population_size=20, generations=30)
    assert wrapped.fun == plain.fun and wrapped.nfev == plain.nfev
    np.testing.assert_array_equal(wrapped.x, plain.x)


def test_a_wall_time_limit_of_almost_nothing_fails_before_the_first_population() -> None:
    config = RunConfig(population_size=20, generations=10, wall_time_limit=1e-9)
    outcome = execute_run(config, check_config(config, ModelSettings()), seed=1, run_id="t")
    assert outcome.status == "failed" and outcome.result is None
    assert "wall-time limit" in outcome.message and "before the first population" in outcome.message


def test_any_exception_inside_a_run_fails_it_with_the_reason() -> None:
    model = get_model("apr20", case=1)

    def broken(designs, return_loads=False):
        raise MemoryError("Unable to allocate 112 GiB")

    model.evaluate_validated = broken
    outcome = execute_run(RunConfig(), model, seed=1, run_id="m")
    assert outcome.status == "failed"
    assert outcome.message == "MemoryError: Unable to allocate 112 GiB"


def test_the_memory_estimate_grows_with_the_square_of_des_population() -> None:
    small = estimate_run_memory("de", 1000, 12, 1, 4)
    large = estimate_run_memory("de", 10_000, 12, 1, 4)
    assert large.parts["duplicate lookup"] == 100 * small.parts["duplicate lookup"]
    assert estimate_run_memory("tlbo", 10_000, 12, 1, 4).need < large.need / 100
    need = estimate_run_memory("de", 10**6, 12, 1, 4).need / 2**30
    assert need > 2.2e4  # 10^6 x 2 10^6 x 12 booleans at least
    pattern = f"would need about {re.escape(gib(need * 2**30))} .*duplicate lookup"
    with pytest.raises(ValueError, match=pattern):
        check_memory("de", 10**6, 12, 1, 4)
