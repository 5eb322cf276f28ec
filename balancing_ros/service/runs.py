"""One optimisation run: its configuration, its execution, its outcome (no ROS).

The optimiser node, ``balancing-run --in-process`` and the benchmarks all run optimisations
through ``execute_run``, so a run through ROS and a run in a script do the same work.
"""

from __future__ import annotations

import dataclasses
import re
import secrets
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from balancing_ros.models import BalancingModel, ModelInputError
from balancing_ros.models.registry import REGISTRY, model_spec
from balancing_ros.models.spec import Setting
from balancing_ros.optimizers import (
    METHODS,
    GenerationInfo,
    OptimizeResult,
    minimize,
    validate_options,
)
from balancing_ros.optimizers.minmax import CRITERIA, check_weights
from balancing_ros.service.model_service import ModelSettings, build_model

# The values of RunResult's status (balancing_interfaces/msg/RunResult: STATUS_* constants).
STATUS_SUCCEEDED = "succeeded"
STATUS_CANCELLED = "cancelled"
STATUS_FAILED = "failed"

MAX_SEED = 2**63 - 1
DEFAULT_MODEL = next(iter(REGISTRY))
_ALL_CASES = [c for spec in REGISTRY.values() for c in (*spec.cases, *spec.case_aliases)]


def _parameter(
    type_: str, description: str, low: float | None = None, high: float | None = None
) -> dict[str, object]:
    """A RunConfig field's metadata: the optimiser node declares it as a parameter."""
    return {"parameter": (type_, description, low, high)}


@dataclass(frozen=True)
class RunConfig:
    """What to optimise and how; each field but options is an optimiser node parameter.

    case_id: the model's case (a model with one case takes it whatever case_id says, reported as
    that case); generations 0 means "until max_evaluations"; max_evaluations 0 means no
    evaluation limit; seed < 0 draws a fresh seed (the outcome reports it); weights and
    criterion apply to models with several objectives only.
    """

    model: str = field(
        default=DEFAULT_MODEL,
        metadata=_parameter("string", f"model to optimise: one of {', '.join(REGISTRY)}"),
    )
    case_id: int = field(
        default=REGISTRY[DEFAULT_MODEL].cases[0],
        metadata=_parameter(
            "integer",
            "; ".join(spec.case_rule for spec in REGISTRY.values()),
            min(_ALL_CASES),
            max(_ALL_CASES),
        ),
    )
    algorithm: str = field(
        default="tlbo", metadata=_parameter("string", f"optimiser: one of {', '.join(METHODS)}")
    )
    population_size: int = field(
        default=50,
        metadata=_parameter("integer", "designs per generation (0: the algorithm's default)", 0,
                            10**6),
    )  # fmt: skip
    generations: int = field(
        default=100,
        metadata=_parameter("integer", "generations (0: until max_evaluations)", 0, 10**7),
    )
    max_evaluations: int = field(
        default=0,
        metadata=_parameter(
            "integer", "evaluation budget (0: no limit beyond generations)", 0, 10**10
        ),
    )
    seed: int = field(
        default=0, metadata=_parameter("integer", "random seed; negative draws one (reported)")
    )
    weights: tuple[float, ...] = field(
        default=(0.25, 0.25, 0.25, 0.25),
        metadata=_parameter(
            "double_array",
            "min-max weights of a model's objectives, non-negative, summing to 1 (one per "
            "objective; models with one objective ignore them)",
        ),
    )
    criterion: str = field(
        default="weighted_sum",
        metadata=_parameter(
            "string",
            "fitness of several objectives: 'weighted_sum' (eq. 13 as printed, Table 1) or "
            "'minmax' (eq. 12)",
        ),
    )
    options: dict[str, object] = field(default_factory=dict)

    @property
    def effective_case(self) -> int:
        """The case the run uses: case_id, or the one case of a model that has one."""
        spec = REGISTRY.get(self.model)
        if spec is None or len(spec.cases) > 1:
            return self.case_id
        return spec.cases[0]

    def minimize_kwargs(self, model: BalancingModel) -> dict[str, Any]:
        """Keyword arguments of ``minimize`` (all but model, method and seed)."""
        kwargs: dict[str, Any] = {
            "generations": self.generations or None,
            "max_evaluations": self.max_evaluations or None,
            "population_size": self.population_size or None,
            **self.options,
        }
        if model.n_objectives > 1:
            kwargs["weights"] = np.asarray(self.weights, dtype=np.float64)
            kwargs["criterion"] = self.criterion
        return kwargs


@dataclass
class RunOutcome:
    """The end of a run: status (succeeded, cancelled, failed), message, result when one exists."""

    run_id: str
    config: RunConfig
    seed: int
    status: str
    message: str
    result: OptimizeResult | None
    wall_time: float
    parameter_names: tuple[str, ...] = ()
    objective_names: tuple[str, ...] = ()

    def summary(self) -> dict[str, object]:
        """The outcome as the fields of a RunResult message (plain Python values)."""
        result = self.result
        return {
            "run_id": self.run_id,
            "model": self.config.model,
            "case_id": self.config.effective_case,
            "algorithm": self.config.algorithm,
            "seed": self.seed,
            "status": self.status,
            "message": self.message,
            "wall_time": float(self.wall_time),
            "parameter_names": list(self.parameter_names),
            "objective_names": list(self.objective_names),
            "best_fitness": float("nan") if result is None else float(result.fun),
            "best_violation": float("nan") if result is None else float(result.violation),
            "best_parameters": [] if result is None else [float(v) for v in result.x],
            "best_objectives": []
            if result is None
            else [float(v) for v in np.atleast_1d(result.objectives)],
            "evaluations": 0 if result is None else int(result.nfev),
            "generations": 0 if result is None else int(result.nit),
        }


def check_config(config: RunConfig, settings: ModelSettings) -> BalancingModel:
    """Build the run's model and validate the optimiser options; raise ValueError with a reason."""
    check_run(config)
    model = build_model(settings, config.model, config.effective_case)
    validate_options(model, config.algorithm, **config.minimize_kwargs(model))
    return model


def check_run(config: RunConfig) -> None:
    """Check what can be checked without the model: budget, seed, weights, criterion, case."""
    model_spec(config.model).canonical_case(config.effective_case)
    if config.algorithm not in METHODS:
        known = ", ".join(METHODS)
        raise ValueError(f"unknown method {config.algorithm!r}; known methods: {known}")
    if config.generations < 0 or config.max_evaluations < 0 or config.population_size < 0:
        raise ValueError("generations, max_evaluations and population_size must not be negative")
    if config.generations == 0 and config.max_evaluations == 0:
        raise ValueError("give generations > 0 or max_evaluations > 0: a run needs a budget")
    if config.seed > MAX_SEED:
        raise ValueError(f"seed must be at most {MAX_SEED}")
    # well-formed whatever the model; their number is the model's objectives' (validate_options)
    check_weights(config.weights, len(config.weights))
    if config.criterion not in CRITERIA:
        choices = ", ".join(CRITERIA)
        raise ValueError(f"criterion must be one of {choices}, got {config.criterion!r}")


def new_run_id(config: RunConfig, seed: int) -> str:
    """A unique, file-name-safe run id: model, case, algorithm, seed, UTC time, random suffix."""
    stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime())
    algorithm = re.sub(r"[^A-Za-z0-9_]+", "_", config.algorithm)
    suffix = secrets.token_hex(3)
    return f"{config.model}-c{config.effective_case}-{algorithm}-s{seed}-{stamp}-{suffix}"


def resolve_seed(seed: int) -> int:
    return secrets.randbelow(MAX_SEED) if seed < 0 else seed


def execute_run(
    config: RunConfig,
    model: BalancingModel,
    *,
    seed: int,
    run_id: str,
    on_generation: Callable[[GenerationInfo], None] | None = None,
    cancel: threading.Event | None = None,
) -> RunOutcome:
    """Run ``minimize`` on a checked config; never raises for a failing run (status failed)."""
    cancelled = cancel or threading.Event()

    def callback(info: GenerationInfo) -> bool:
        if on_generation is not None:
            on_generation(info)
        return cancelled.is_set()

    outcome = RunOutcome(
        run_id=run_id,
        config=config,
        seed=seed,
        status=STATUS_FAILED,
        message="",
        result=None,
        wall_time=0.0,
        parameter_names=tuple(model.variable_names),
        objective_names=tuple(model.objective_names),
    )
    start = time.perf_counter()
    try:
        result = minimize(
            model, config.algorithm, seed=seed, callback=callback, **config.minimize_kwargs(model)
        )
    except (ModelInputError, ValueError, RuntimeError, TimeoutError) as exc:
        outcome.wall_time = time.perf_counter() - start
        outcome.message = f"{type(exc).__name__}: {exc}"
        return outcome
    outcome.wall_time = time.perf_counter() - start
    outcome.result = result
    if cancelled.is_set():
        outcome.status = STATUS_CANCELLED
        outcome.message = "cancelled on request"
    else:
        outcome.status = STATUS_SUCCEEDED
        outcome.message = str(result.message)
    return outcome


RUN_PARAMETERS: tuple[Setting, ...] = tuple(
    Setting(f.name, f.metadata["parameter"][0], f.default, *f.metadata["parameter"][1:])
    for f in dataclasses.fields(RunConfig)
    if "parameter" in f.metadata
)
"""The optimiser node's run parameters: RunConfig's fields with their types and ranges."""


def config_from_values(values: Mapping[str, object]) -> RunConfig:
    """A RunConfig from parameter values by field name (missing ones: the defaults)."""
    known = {s.name for s in RUN_PARAMETERS}
    kwargs: dict[str, object] = {k: v for k, v in values.items() if k in known}
    if "weights" in kwargs:
        kwargs["weights"] = tuple(float(w) for w in kwargs["weights"])  # type: ignore[attr-defined]
    return RunConfig(**kwargs)  # type: ignore[arg-type]
