"""One optimisation run: its configuration, its execution, its outcome (no ROS).

The optimiser node, ``balancing-run --in-process`` and the benchmarks all run optimisations
through ``execute_run``, so a run through ROS and a run in a script do the same work.
"""

from __future__ import annotations

import dataclasses
import math
import re
import secrets
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from balancing_ros.models import BalancingModel, ModelInputError
from balancing_ros.models.registry import REGISTRY
from balancing_ros.models.spec import Setting
from balancing_ros.optimizers import (
    METHODS,
    GenerationInfo,
    OptimizeResult,
    ParetoFront,
    minimize,
    minimize_objective,
    validate_options,
)
from balancing_ros.optimizers.memory import check_run_memory
from balancing_ros.optimizers.minmax import CRITERIA, check_weights
from balancing_ros.service.bounds import LowerBound, bound_fields
from balancing_ros.service.interruptible import InterruptibleModel, RunInterrupted
from balancing_ros.service.model_service import ModelSettings, build_model, canonical_case
from balancing_ros.service.refusals import ErrorCode, Refused

# The values of RunResult's status (balancing_interfaces/msg/RunResult: STATUS_* constants).
STATUS_SUCCEEDED = "succeeded"
STATUS_CANCELLED = "cancelled"
STATUS_FAILED = "failed"

MAX_SEED = 2**63 - 1
DEFAULT_MODEL = next(iter(REGISTRY))
_ALL_CASES = [c for spec in REGISTRY.values() for c in (*spec.cases, *spec.case_aliases)]
OBJECTIVE_OPTION = "objective"
#: Settings of a run (and arguments of minimize) that options must not repeat.
RESERVED_OPTIONS = frozenset(
    {"seed", "callback", "model", "method", "case_id", "algorithm", "population_size",
     "generations", "max_evaluations", "weights", "criterion", "wall_time_limit"}
)  # fmt: skip


def _parameter(
    type_: str, description: str, low: float | None = None, high: float | None = None
) -> dict[str, object]:
    """A RunConfig field's metadata: the optimiser node declares it as a parameter."""
    return {"parameter": (type_, description, low, high)}


@dataclass(frozen=True)
class RunConfig:
    """What to optimise and how; each field but options is an optimiser node parameter.

    case_id: see model_service.CASE_RULE (a model with one case reports it as that case);
    generations 0 means "until max_evaluations"; max_evaluations 0 means no evaluation limit;
    seed < 0 draws a fresh seed (the outcome reports it); weights and criterion apply to models
    with several objectives only (no weights: equal weights over its objectives);
    wall_time_limit in seconds, 0 for none (the run ends with the best design so far).
    options: further ``minimize`` options; ``objective`` (an index) minimises that objective
    alone with ``minimize_objective`` instead (the ideal vector's rows of Table 1).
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
        default=(),
        metadata=_parameter(
            "double_array",
            "min-max weights of a model's objectives, non-negative, summing to 1 (one per "
            "objective; empty: equal weights; models with one objective ignore them)",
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
    wall_time_limit: float = field(
        default=0.0,
        metadata=_parameter(
            "double",
            "seconds a run may take; it then ends with its best design (0: no limit)",
            0.0,
            1e7,
        ),
    )

    @property
    def effective_case(self) -> int:
        """The case the run uses: the case case_id names (an alias reported as its case)."""
        try:
            return canonical_case(self.model, self.case_id)
        except ModelInputError:
            return self.case_id

    def model_weights(self, model: BalancingModel) -> np.ndarray:
        """The weights (k,) of the model's k objectives: the given ones, or equal weights."""
        if not self.weights:
            return np.full(model.n_objectives, 1.0 / model.n_objectives)
        return np.asarray(self.weights, dtype=np.float64)

    def minimize_kwargs(self, model: BalancingModel) -> dict[str, Any]:
        """Keyword arguments of ``minimize`` (all but model, method and seed; no objective)."""
        kwargs: dict[str, Any] = {
            "generations": self.generations or None,
            "max_evaluations": self.max_evaluations or None,
            "population_size": self.population_size or None,
            **{k: v for k, v in self.options.items() if k != OBJECTIVE_OPTION},
        }
        if model.n_objectives > 1 and OBJECTIVE_OPTION not in self.options:
            kwargs["weights"] = self.model_weights(model)
            kwargs["criterion"] = self.criterion
        return kwargs


@dataclass
class RunOutcome:
    """The end of a run: status (succeeded, cancelled, failed), message, result when one exists.

    error_code: why it failed (``ErrorCode``); a failed run without one reports RUN_FAILED.
    """

    run_id: str
    config: RunConfig
    seed: int
    status: str
    message: str
    result: OptimizeResult | None
    wall_time: float
    parameter_names: tuple[str, ...] = ()
    objective_names: tuple[str, ...] = ()
    error_code: ErrorCode = ErrorCode.NONE

    @property
    def code(self) -> ErrorCode:
        """The error code the outcome reports."""
        if self.error_code == ErrorCode.NONE and self.status == STATUS_FAILED:
            return ErrorCode.RUN_FAILED
        return self.error_code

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
            "error_code": int(self.code),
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
            **front_fields(None if result is None else result.get("front")),
            **bound_fields(
                None if result is None else result.get("bound"),
                float("nan") if result is None else float(result.fun),
            ),
        }


def front_fields(front: ParetoFront | None) -> dict[str, object]:
    """The RunResult's front_* fields of a run's ``ParetoFront`` (empty without one)."""
    if front is None:
        return {"front_size": 0, "front_parameters": [], "front_objectives": [],
                "front_hypervolume": float("nan"), "front_reference_point": []}  # fmt: skip
    reference = front.reference_point
    return {
        "front_size": len(front.x),
        "front_parameters": np.asarray(front.x, dtype=np.float64).ravel().tolist(),
        "front_objectives": np.asarray(front.objectives, dtype=np.float64).ravel().tolist(),
        "front_hypervolume": float("nan") if front.hypervolume is None else front.hypervolume,
        "front_reference_point": [] if reference is None else [float(v) for v in reference],
    }


def check_config(config: RunConfig, settings: ModelSettings) -> BalancingModel:
    """Build the run's model and validate the optimiser options; raise ValueError with a reason."""
    check_run(config)
    model = build_model(settings, config.model, config.effective_case)
    run = validate_options(model, config.algorithm, **config.minimize_kwargs(model))
    check_run_memory(run, model)
    if OBJECTIVE_OPTION in config.options:
        index = config.options[OBJECTIVE_OPTION]
        if isinstance(index, bool) or not isinstance(index, int):
            raise ValueError(f"option objective must be an objective index, got {index!r}")
        if not 0 <= index < model.n_objectives:
            raise ValueError(f"option objective must be 0..{model.n_objectives - 1}, got {index}")
    return model


def check_run(config: RunConfig) -> None:
    """Check what can be checked without the model: budget, seed, weights, criterion, case."""
    canonical_case(config.model, config.case_id)
    if config.algorithm not in METHODS:
        known = ", ".join(METHODS)
        raise ValueError(f"unknown method {config.algorithm!r}; known methods: {known}")
    if config.generations < 0 or config.max_evaluations < 0 or config.population_size < 0:
        raise ValueError("generations, max_evaluations and population_size must not be negative")
    if config.generations == 0 and config.max_evaluations == 0:
        raise ValueError("give generations > 0 or max_evaluations > 0: a run needs a budget")
    if config.seed > MAX_SEED:
        raise ValueError(f"seed must be at most {MAX_SEED}")
    if not (math.isfinite(config.wall_time_limit) and config.wall_time_limit >= 0):
        raise ValueError(f"wall_time_limit must be >= 0 seconds, got {config.wall_time_limit}")
    # well-formed whatever the model; their number is the model's objectives' (validate_options)
    if config.weights:
        check_weights(config.weights, len(config.weights))
    if config.criterion not in CRITERIA:
        choices = ", ".join(CRITERIA)
        raise ValueError(f"criterion must be one of {choices}, got {config.criterion!r}")
    reserved = sorted(set(config.options) & RESERVED_OPTIONS)
    if reserved:
        raise ValueError(f"{', '.join(reserved)} cannot be given as options (they are settings)")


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
    bound: LowerBound | None = None,
) -> RunOutcome:
    """Run ``minimize`` on a checked config; never raises (a failing run has status failed).

    ``bound``: a proven lower bound of the run's fitness (``run_bounds.run_bound``), reported
    in the result unless the method proves its own.

    ``cancel`` and the config's wall-time limit are checked between evaluation chunks, so
    either ends the run within one chunk; the run then reports the best design of its last
    complete generation and every evaluation it made.
    """
    cancelled = cancel or threading.Event()
    start = time.perf_counter()
    limit = config.wall_time_limit
    guarded = InterruptibleModel(model, cancelled, time.monotonic() + limit if limit else None)
    last: list[tuple[GenerationInfo, int]] = []

    def callback(info: GenerationInfo) -> bool:
        last[:] = [(info, guarded.evaluations)]
        if on_generation is not None:
            on_generation(info)
        guarded.check()
        return False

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
    try:
        objective: Any = config.options.get(OBJECTIVE_OPTION)  # an index (check_config)
        if objective is None:
            run = minimize
        else:
            run = lambda m, method, **kw: minimize_objective(m, objective, method, **kw)  # noqa: E731
        result = run(
            guarded, config.algorithm, seed=seed, callback=callback, **config.minimize_kwargs(model)
        )
    except RunInterrupted as stop:
        outcome.wall_time = time.perf_counter() - start
        _interrupted(outcome, stop.reason, last, guarded.evaluations)
        if bound is not None and outcome.result is not None:
            outcome.result.setdefault("bound", bound)
        return outcome
    except Exception as exc:  # any failure ends the run with its reason, never the process
        outcome.wall_time = time.perf_counter() - start
        outcome.message = f"{type(exc).__name__}: {exc}"
        outcome.error_code = exc.code if isinstance(exc, Refused) else ErrorCode.RUN_FAILED
        return outcome
    outcome.wall_time = time.perf_counter() - start
    if bound is not None:
        result.setdefault("bound", bound)
    outcome.result = result
    outcome.status = STATUS_SUCCEEDED
    outcome.message = str(result.message)
    return outcome


def _interrupted(
    outcome: RunOutcome, reason: str, last: list[tuple[GenerationInfo, int]], evaluated: int
) -> None:
    """Fill an outcome stopped by cancel ("cancelled") or the wall-time limit ("time")."""
    limit = outcome.config.wall_time_limit
    if reason == "cancelled":
        outcome.status, outcome.message = STATUS_CANCELLED, "cancelled on request"
    else:
        outcome.status = STATUS_SUCCEEDED if last else STATUS_FAILED
        outcome.message = f"wall-time limit of {limit:g} s reached"
    if not last:
        outcome.message += " before the first population was evaluated"
        return
    info, evaluated_then = last[0]
    outcome.result = OptimizeResult(
        x=info.x,
        fun=info.fun,
        violation=info.violation,
        objectives=info.objectives,
        nfev=info.nfev + evaluated - evaluated_then,
        nit=info.generation,
    )
    outcome.message += f" (the best design of generation {info.generation})"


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
